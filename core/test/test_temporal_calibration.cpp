// Tests of temporal_calibration.h: known offsets of synthetic streams (both signs, different rates, scales and
// polarities), offset_sigma against Monte Carlo, the error paths, and PLUS toolkit's own temporal-calibration
// test data against its baseline (TemporalCalibrationResultsBaseline.xml).
#include "surgnav/core/temporal_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "plus_data.h"
#include "surgnav/core/errors.h"

namespace {

using surgnav::DegenerateInputError;
using surgnav::InvalidInputError;
using surgnav::MovingStream;
using surgnav::TemporalCalibrationOptions;
using surgnav::TemporalCalibrationResult;
using surgnav::TimeSignal;
using surgnav::Vec3;

constexpr double kPi = 3.14159265358979323846;

/// A smooth, non-periodic hand motion (m): four sinusoids between 0.2 and 2 Hz.
double motion(double t) {
  return 0.020 * std::sin(2 * kPi * 0.23 * t + 0.3) + 0.008 * std::sin(2 * kPi * 0.61 * t + 1.1) +
         0.004 * std::sin(2 * kPi * 1.37 * t + 2.0) + 0.002 * std::sin(2 * kPi * 1.90 * t + 0.5);
}

/// One device's stream of the motion: samples at rate (Hz) with uniform jitter (+-jitter s) of the true sampling
/// instants, value = scale * motion + bias + Gaussian noise (value units), stamped on the device clock:
/// stamp = true time - clock_offset (so stamp + clock_offset = true time = the reference clock).
struct StreamSpec {
  double rate = 60.0;
  double jitter = 0.002;
  double start = 0.0;
  double duration = 30.0;
  double scale = 1.0;
  double bias = 0.0;
  double noise = 0.0;
  double clock_offset = 0.0;
  std::function<double(double)> shape = motion;
};

TimeSignal sample(const StreamSpec& s, std::mt19937& rng) {
  std::uniform_real_distribution<double> jitter(-s.jitter, s.jitter);
  std::normal_distribution<double> noise(0.0, 1.0);
  TimeSignal out;
  const int n = static_cast<int>(s.duration * s.rate);
  for (int i = 0; i < n; ++i) {
    const double t_true = s.start + i / s.rate + jitter(rng);
    out.t.push_back(t_true - s.clock_offset);
    out.value.push_back(s.scale * s.shape(t_true) + s.bias + s.noise * noise(rng));
  }
  return out;
}

template <typename E>
void expectThrowNaming(const std::function<void()>& f, const std::string& text) {
  try {
    f();
    ADD_FAILURE() << "no error, expected one naming '" << text << "'";
  } catch (const E& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong error type: " << e.what();
  }
}

// ---------------------------------------------------------------------------------------------------------------
// 1. Synthetic streams with known offsets

TEST(TemporalCalibration, RecoversPositiveOffsetWithInvertedScaledVideoLikeReference) {
  std::mt19937 rng(11);
  StreamSpec tracker;  // the device: 60 Hz positions in metres, its clock 37 ms behind the reference
  tracker.clock_offset = 0.037;
  tracker.noise = 2e-5;
  StreamSpec video;  // the reference: 12 Hz, pixels, inverted (image y grows downwards), offset by 300 px
  video.rate = 12.0;
  video.jitter = 0.008;
  video.scale = -2500.0;
  video.bias = 300.0;
  video.noise = 0.05;
  const TimeSignal signal = sample(tracker, rng), reference = sample(video, rng);
  const TemporalCalibrationResult r = surgnav::calibrateTemporalOffset(signal, reference);
  std::cout << "synthetic +37 ms: offset " << r.offset << " s, sigma " << r.offset_sigma << " s, correlation "
            << r.correlation << ", samples " << r.samples << "\n";
  EXPECT_NEAR(r.offset, 0.037, 1e-3);
  EXPECT_EQ(r.correlation_sign, -1.0);
  EXPECT_TRUE(r.signal_is_moving);  // the denser stream is interpolated
  EXPECT_DOUBLE_EQ(r.plus_lag, -r.offset);
  EXPECT_GT(r.correlation, 0.99);
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  // Swapping the arguments (the same stream interpolated) negates the offset.
  const TemporalCalibrationResult swapped = surgnav::calibrateTemporalOffset(reference, signal);
  EXPECT_FALSE(swapped.signal_is_moving);
  EXPECT_NEAR(swapped.offset, -r.offset, 1e-12);
  EXPECT_DOUBLE_EQ(swapped.plus_lag, r.plus_lag);
  // Any clock: both streams on Unix epoch seconds (stamps then carry 0.24 us of rounding).
  TimeSignal epoch_signal = signal, epoch_reference = reference;
  for (double& t : epoch_signal.t) t += 1.7e9;
  for (double& t : epoch_reference.t) t += 1.7e9;
  EXPECT_NEAR(surgnav::calibrateTemporalOffset(epoch_signal, epoch_reference).offset, r.offset, 1e-5);
}

TEST(TemporalCalibration, RecoversNegativeOffsetOfASparseDevice) {
  std::mt19937 rng(12);
  StreamSpec video;  // the device: 12 Hz in millimetres with a bias, stamps 64 ms ahead of the reference clock
  video.rate = 12.0;
  video.jitter = 0.008;
  video.scale = 1000.0;
  video.bias = 5.0;
  video.noise = 0.02;
  video.clock_offset = -0.064;
  StreamSpec tracker;  // the reference: 60 Hz in metres
  tracker.noise = 2e-5;
  const TimeSignal signal = sample(video, rng), reference = sample(tracker, rng);
  const TemporalCalibrationResult r = surgnav::calibrateTemporalOffset(signal, reference);
  std::cout << "synthetic -64 ms: offset " << r.offset << " s, sigma " << r.offset_sigma << " s\n";
  EXPECT_NEAR(r.offset, -0.064, 1e-3);
  EXPECT_EQ(r.correlation_sign, 1.0);
  EXPECT_FALSE(r.signal_is_moving);  // the reference is the denser stream
  EXPECT_DOUBLE_EQ(r.plus_lag, r.offset);

  // Interpolating the sparse stream instead (PLUS advises against it) still finds the offset.
  TemporalCalibrationOptions o;
  o.moving = MovingStream::kSignal;
  const TemporalCalibrationResult sparse = surgnav::calibrateTemporalOffset(signal, reference, o);
  std::cout << "synthetic -64 ms, sparse stream interpolated: offset " << sparse.offset << " s\n";
  EXPECT_TRUE(sparse.signal_is_moving);
  EXPECT_NEAR(sparse.offset, -0.064, 1e-3);

  // plus_compatible (PLUS's clamped windows, no sub-step refinement) lands within its grid step.
  o = TemporalCalibrationOptions{};
  o.plus_compatible = true;
  const TemporalCalibrationResult plus = surgnav::calibrateTemporalOffset(signal, reference, o);
  std::cout << "synthetic -64 ms, plus_compatible: offset " << plus.offset << " s\n";
  EXPECT_NEAR(plus.offset, -0.064, 1.5e-3);
}

TEST(TemporalCalibration, OffsetBeyondMaxLagIsRefusedAndFoundWithAWiderRange) {
  std::mt19937 rng(13);
  StreamSpec device;
  device.clock_offset = 0.7;
  StreamSpec ref;
  ref.rate = 20.0;
  const TimeSignal signal = sample(device, rng), reference = sample(ref, rng);
  expectThrowNaming<DegenerateInputError>([&] { surgnav::calibrateTemporalOffset(signal, reference); },
                                          "edge of the search range");
  TemporalCalibrationOptions wide;
  wide.max_lag = 1.0;
  const TemporalCalibrationResult r = surgnav::calibrateTemporalOffset(signal, reference, wide);
  EXPECT_NEAR(r.offset, 0.7, 1e-3);
}

// ---------------------------------------------------------------------------------------------------------------
// 2. offset_sigma against Monte Carlo

struct MonteCarlo {
  double mean_offset = 0.0, sd_offset = 0.0, mean_sigma = 0.0, mean_effective = 0.0, mean_samples = 0.0;
};

MonteCarlo runMonteCarlo(StreamSpec device, StreamSpec ref, const TemporalCalibrationOptions& options, int trials,
                         unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<double> offsets;
  MonteCarlo mc;
  for (int k = 0; k < trials; ++k) {
    const TimeSignal s = sample(device, rng), r = sample(ref, rng);
    const TemporalCalibrationResult res = surgnav::calibrateTemporalOffset(s, r, options);
    offsets.push_back(res.offset);
    mc.mean_sigma += res.offset_sigma / trials;
    mc.mean_effective += res.effective_samples / trials;
    mc.mean_samples += static_cast<double>(res.samples) / trials;
  }
  for (double x : offsets) mc.mean_offset += x / trials;
  for (double x : offsets) mc.sd_offset += (x - mc.mean_offset) * (x - mc.mean_offset);
  mc.sd_offset = std::sqrt(mc.sd_offset / (trials - 1));
  return mc;
}

TEST(TemporalCalibration, OffsetSigmaAgreesWithMonteCarlo) {
  // 5 % noise on both streams (1 mm on the 20 mm motion): sigma of a few ms, well above the 1 ms grid.
  StreamSpec device;
  device.duration = 20.0;
  device.noise = 1e-3;
  device.clock_offset = 0.021;
  StreamSpec ref = device;
  ref.rate = 12.0;
  ref.jitter = 0.008;
  ref.clock_offset = 0.0;
  const int trials = 200;
  const MonteCarlo mc = runMonteCarlo(device, ref, {}, trials, 21);
  const double ratio = mc.mean_sigma / mc.sd_offset;
  std::cout << "Monte Carlo (60 Hz interpolated at 12 Hz, " << trials << " trials): empirical sd "
            << mc.sd_offset * 1e3 << " ms, mean predicted sigma " << mc.mean_sigma * 1e3 << " ms, ratio " << ratio
            << ", mean offset error " << (mc.mean_offset - 0.021) * 1e3 << " ms, N_eff " << mc.mean_effective
            << "\n";
  EXPECT_GT(ratio, 0.8);
  EXPECT_LT(ratio, 1.25);
  EXPECT_LT(std::abs(mc.mean_offset - 0.021), 4.0 * mc.sd_offset / std::sqrt(trials));
}

TEST(TemporalCalibration, SmootherKeepsSigmaHonestForEqualRateNoisyStreams) {
  // Two 60 Hz streams with 1 mm noise per sample while the motion moves about 0.6 mm between samples: PLUS's
  // linear interpolation makes the cost rough (sigma far too small, the estimate scattered); the default
  // smoother (header, step 2) keeps sigma right and the estimate tighter.
  StreamSpec device;
  device.duration = 10.0;
  device.noise = 1e-3;
  device.clock_offset = 0.017;
  StreamSpec ref = device;
  ref.clock_offset = 0.0;
  const int trials = 120;
  const MonteCarlo smooth = runMonteCarlo(device, ref, {}, trials, 23);
  TemporalCalibrationOptions linear;
  linear.smoothing = 0.0;
  const MonteCarlo plus_like = runMonteCarlo(device, ref, linear, trials, 23);
  std::cout << "Monte Carlo (60 Hz against 60 Hz, 1 mm noise, " << trials << " trials): smoother sd "
            << smooth.sd_offset * 1e3 << " ms, predicted " << smooth.mean_sigma * 1e3 << " ms (ratio "
            << smooth.mean_sigma / smooth.sd_offset << "); linear interpolation sd " << plus_like.sd_offset * 1e3
            << " ms, predicted " << plus_like.mean_sigma * 1e3 << " ms (ratio "
            << plus_like.mean_sigma / plus_like.sd_offset << ")\n";
  EXPECT_GT(smooth.mean_sigma / smooth.sd_offset, 0.8);
  EXPECT_LT(smooth.mean_sigma / smooth.sd_offset, 1.25);
  EXPECT_LT(smooth.sd_offset, 0.5 * plus_like.sd_offset);
  EXPECT_LT(std::abs(smooth.mean_offset - 0.017), 4.0 * smooth.sd_offset / std::sqrt(trials));
}

TEST(TemporalCalibration, OffsetSigmaCountsAutocorrelatedResidualsOfAnInterpolatedSparseStream) {
  // The sparse stream interpolated at the dense stream's stamps: its noise is shared by about five consecutive
  // residuals, so the white-noise formula would be optimistic by about sqrt(5); kappa must restore it.
  StreamSpec device;
  device.duration = 20.0;
  device.rate = 12.0;
  device.jitter = 0.008;
  device.noise = 1e-3;
  device.clock_offset = -0.013;
  StreamSpec ref = device;
  ref.rate = 60.0;
  ref.jitter = 0.002;
  ref.noise = 2e-4;
  ref.clock_offset = 0.0;
  TemporalCalibrationOptions o;
  o.moving = MovingStream::kSignal;
  const int trials = 200;
  const MonteCarlo mc = runMonteCarlo(device, ref, o, trials, 22);
  const double ratio = mc.mean_sigma / mc.sd_offset;
  std::cout << "Monte Carlo (12 Hz interpolated at 60 Hz, " << trials << " trials): empirical sd "
            << mc.sd_offset * 1e3 << " ms, mean predicted sigma " << mc.mean_sigma * 1e3 << " ms, ratio " << ratio
            << ", N_eff " << mc.mean_effective << " of " << mc.mean_samples << " samples\n";
  EXPECT_GT(ratio, 0.8);
  EXPECT_LT(ratio, 1.25);
  EXPECT_LT(mc.mean_effective, 0.3 * mc.mean_samples);  // kappa did the work
  EXPECT_LT(std::abs(mc.mean_offset + 0.013), 4.0 * mc.sd_offset / std::sqrt(trials));
}

// ---------------------------------------------------------------------------------------------------------------
// 3. Error paths

TEST(TemporalCalibration, RefusesBadInputNamingTheProblem) {
  std::mt19937 rng(31);
  StreamSpec spec;
  spec.duration = 10.0;
  const TimeSignal good = sample(spec, rng);
  auto calibrate = [&](const TimeSignal& s) { surgnav::calibrateTemporalOffset(s, good); };

  TimeSignal bad = good;
  bad.value[5] = std::nan("");
  expectThrowNaming<InvalidInputError>([&] { calibrate(bad); }, "signal: value[5] is nan");
  bad = good;
  bad.t[3] = std::numeric_limits<double>::infinity();
  expectThrowNaming<InvalidInputError>([&] { surgnav::calibrateTemporalOffset(good, bad); }, "reference: t[3] is inf");
  bad = good;
  std::swap(bad.t[7], bad.t[8]);
  expectThrowNaming<InvalidInputError>([&] { calibrate(bad); }, "not strictly increasing at index 8");
  bad = good;
  bad.t[8] = bad.t[7];
  expectThrowNaming<InvalidInputError>([&] { calibrate(bad); }, "not strictly increasing at index 8");
  bad = good;
  bad.value.pop_back();
  expectThrowNaming<InvalidInputError>([&] { calibrate(bad); }, "but value has");
  bad = good;
  bad.t.resize(9);
  bad.value.resize(9);
  expectThrowNaming<InvalidInputError>([&] { calibrate(bad); }, "9 samples, need at least 10");

  auto withOptions = [&](const TemporalCalibrationOptions& o) { surgnav::calibrateTemporalOffset(good, good, o); };
  TemporalCalibrationOptions o;
  o.max_lag = 0.0;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "max_lag 0 s must be finite and > 0");
  o = {};
  o.max_lag = std::nan("");
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "max_lag nan");
  o = {};
  o.resolution = 0.0;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "resolution 0 s must lie in");
  o = {};
  o.resolution = 0.6;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "resolution 0.6 s must lie in");
  o = {};
  o.coarse_step = 0.0005;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "coarse_step 0.0005 s");
  o = {};
  o.fine_span = 0;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "fine_span 0");
  o = {};
  o.min_correlation = 1.0;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "min_correlation 1");
  o = {};
  o.smoothing = std::numeric_limits<double>::infinity();
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "smoothing inf s must be finite");
  o = {};
  o.uniqueness_sigmas = -1.0;
  expectThrowNaming<InvalidInputError>([&] { withOptions(o); }, "uniqueness_sigmas -1");
}

TEST(TemporalCalibration, RefusesDegenerateInputNamingTheProblem) {
  std::mt19937 rng(32);
  StreamSpec spec;
  spec.duration = 10.0;
  const TimeSignal good = sample(spec, rng);

  TimeSignal flat = good;
  for (double& v : flat.value) v = 0.25;
  expectThrowNaming<DegenerateInputError>([&] { surgnav::calibrateTemporalOffset(flat, good); },
                                          "signal: no motion");
  expectThrowNaming<DegenerateInputError>([&] { surgnav::calibrateTemporalOffset(good, flat); },
                                          "reference: no motion");

  StreamSpec brief = spec;  // shares 0.9 s with `good`: less than 2 max_lag
  brief.start = 9.1;
  brief.duration = 2.0;
  const TimeSignal late = sample(brief, rng);
  expectThrowNaming<DegenerateInputError>([&] { surgnav::calibrateTemporalOffset(late, good); },
                                          "overlap too short for the lag range");

  // A motion periodic within the lag range (2.5 Hz, period 0.4 s < 2 max_lag): several minima fit equally.
  StreamSpec periodic = spec;
  periodic.shape = [](double t) { return 0.01 * std::sin(2 * kPi * 2.5 * t); };
  periodic.clock_offset = 0.05;
  StreamSpec periodic_ref = periodic;
  periodic_ref.clock_offset = 0.0;
  periodic_ref.rate = 15.0;
  const TimeSignal ps = sample(periodic, rng), pr = sample(periodic_ref, rng);
  expectThrowNaming<DegenerateInputError>([&] { surgnav::calibrateTemporalOffset(ps, pr); }, "minimum not unique");

  // Streams that did not see the same motion.
  StreamSpec noise = spec;
  noise.shape = [](double) { return 0.0; };
  noise.noise = 1e-3;
  const TimeSignal n1 = sample(noise, rng), n2 = sample(noise, rng);
  try {
    surgnav::calibrateTemporalOffset(n1, n2);
    ADD_FAILURE() << "unrelated streams accepted";
  } catch (const DegenerateInputError& e) {
    const std::string what = e.what();
    EXPECT_TRUE(what.find("do not match") != std::string::npos || what.find("not unique") != std::string::npos)
        << what;
  }
}

// ---------------------------------------------------------------------------------------------------------------
// principalAxisSignal

TEST(TemporalCalibration, PrincipalAxisSignalProjectsOnTheMotionAxis) {
  std::mt19937 rng(41);
  std::normal_distribution<double> n(0.0, 2e-4);
  const Vec3 axis = Vec3(0.2, -0.3, 0.9).normalized();
  const Vec3 centre(0.1, -0.05, 0.7);
  std::vector<double> t;
  std::vector<Vec3> p;
  for (int i = 0; i < 600; ++i) {
    t.push_back(i / 60.0);
    p.push_back(centre + axis * motion(t.back()) + Vec3(n(rng), n(rng), n(rng)));
  }
  const TimeSignal s = surgnav::principalAxisSignal(t, p);
  ASSERT_EQ(s.t, t);
  double mean_motion = 0.0;
  for (double ti : t) mean_motion += motion(ti) / t.size();
  double worst = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    worst = std::max(worst, std::abs(s.value[i] - (motion(t[i]) - mean_motion)));
  }
  EXPECT_LT(worst, 1e-3);  // the axis's largest component (z, 0.9) is positive: same sign as `axis`

  std::vector<Vec3> still(t.size(), centre);
  expectThrowNaming<DegenerateInputError>([&] { surgnav::principalAxisSignal(t, still); },
                                          "the positions do not move: first principal spread");
  expectThrowNaming<DegenerateInputError>([&] { surgnav::principalAxisSignal(t, still); },
                                          "is below the minimum 0.0001 m");
  // The axis from a window only (PLUS's), every sample projected: a motion along x first, along `axis` later.
  std::vector<Vec3> two = p;
  for (std::size_t i = 0; i < 300; ++i) two[i] = centre + Vec3(0.05 * std::sin(i / 10.0), 0.0, 0.0);
  const TimeSignal late = surgnav::principalAxisSignal(t, two, 1e-4, t[300], t.back());
  ASSERT_EQ(late.value.size(), t.size());
  double late_mean = 0.0;
  for (std::size_t i = 300; i < t.size(); ++i) late_mean += motion(t[i]) / 300.0;
  EXPECT_NEAR(late.value[450], motion(t[450]) - late_mean, 1e-3);
  EXPECT_NEAR(late.value[0] - late.value[15], -(two[15] - two[0]).dot(axis), 1e-4);  // not along x (0.05 m)
  expectThrowNaming<DegenerateInputError>([&] { surgnav::principalAxisSignal(t, p, 1e-4, 100.0, 200.0); },
                                          "0 samples in the axis window");
  std::vector<Vec3> bad = p;
  bad[4].y() = std::nan("");
  expectThrowNaming<InvalidInputError>([&] { surgnav::principalAxisSignal(t, bad); }, "positions[4] is not finite");
  expectThrowNaming<InvalidInputError>([&] { surgnav::principalAxisSignal({0.0}, p); }, "t has 1 stamps");
}

// ---------------------------------------------------------------------------------------------------------------
// 4. PLUS's water-tank recording (plus_temporal/, README section): tracker = moving, video line = fixed.

const std::string kPlusDir = std::string(SURGNAV_SHARED_DATA_DIR) + "/plus_temporal/";

struct PlusRecording {
  std::vector<double> tracker_t;
  std::vector<Vec3> probe_in_reference;  ///< m
  TimeSignal video;                      ///< pixels
  double lag = 0, error = 0, max_error = 0;  ///< PLUS's baseline (s, mm, mm)
};

/// ProbeToReference = inv(ReferenceToTracker) * ProbeToTracker (full 4x4 inverse, as PLUS's transform
/// repository), mm -> m. The video signal is PLUS's vtkPlusLineSegmentationAlgo metric: |y| of the segmented
/// line at the horizontal middle of the image region (the whole 820-pixel-wide frame: PLUS's temporal
/// calibration test sets no clip rectangle), frames whose line is near vertical (direction x < 0.01) skipped.
bool loadPlus(PlusRecording& rec) {
  const std::string tracker_path = kPlusDir + "WaterTankBottomTranslationTrackerBuffer-trimmed.igs.mha";
  const std::string video_path = kPlusDir + "WaterTankBottomTranslationVideoBuffer.header.txt";
  const std::string lines_path = kPlusDir + "LineSegmentationResultsBaseline.xml";
  const std::string baseline_path = kPlusDir + "TemporalCalibrationResultsBaseline.xml";
  try {
    for (const auto& f : plus_data::readSequenceFrames(tracker_path)) {
      if (plus_data::frameField(f, "ProbeToTrackerTransformStatus", tracker_path) != "OK" ||
          plus_data::frameField(f, "ReferenceToTrackerTransformStatus", tracker_path) != "OK") {
        continue;
      }
      const Eigen::Matrix4d probe =
          plus_data::parseMatrix4(plus_data::frameField(f, "ProbeToTrackerTransform", tracker_path));
      const Eigen::Matrix4d ref =
          plus_data::parseMatrix4(plus_data::frameField(f, "ReferenceToTrackerTransform", tracker_path));
      const Eigen::Matrix4d probe_to_ref = ref.inverse() * probe;
      rec.tracker_t.push_back(std::stod(plus_data::frameField(f, "Timestamp", tracker_path)));
      rec.probe_in_reference.push_back(probe_to_ref.block<3, 1>(0, 3) * 1e-3);
    }
    const auto video = plus_data::readSequenceFrames(video_path);
    const auto lines = plus_data::readXmlElements(lines_path, "Frame");
    std::ifstream header(video_path);
    std::string line;
    double width = 0.0;
    while (std::getline(header, line)) {
      if (line.compare(0, 7, "DimSize") == 0) width = plus_data::parseNumbers(line.substr(line.find('=') + 1))[0];
    }
    if (lines.size() != video.size() || width <= 0.0) {
      ADD_FAILURE() << lines_path << " has " << lines.size() << " frames for " << video.size() << " in " << video_path;
      return false;
    }
    for (std::size_t i = 0; i < lines.size(); ++i) {
      if (lines[i].at("SegmentationStatus") != "OK") continue;
      const std::vector<double> o = plus_data::parseNumbers(lines[i].at("LineOriginPointPx"));
      const std::vector<double> d = plus_data::parseNumbers(lines[i].at("LineDirectionVectorPx"));
      if (d[0] < 0.01) continue;
      const double s = (0.5 * width - o[0]) / d[0];
      rec.video.t.push_back(std::stod(plus_data::frameField(video[i], "Timestamp", video_path)));
      rec.video.value.push_back(std::abs(o[1] + s * d[1]));
    }
    const auto baseline = plus_data::readXmlElements(baseline_path, "TemporalCalibrationResults");
    if (baseline.size() != 1) {
      ADD_FAILURE() << baseline_path << ": no TemporalCalibrationResults element";
      return false;
    }
    rec.lag = std::stod(baseline[0].at("TrackerLagSec"));
    rec.error = std::stod(baseline[0].at("CalibrationError"));
    rec.max_error = std::stod(baseline[0].at("MaxCalibrationError"));
  } catch (const std::exception& e) {
    ADD_FAILURE() << "PLUS temporal data missing or unreadable (" << kPlusDir << "): " << e.what();
    return false;
  }
  return true;
}

/// PLUS's tracker signal for plus_compatible: the principal axis of the tracker samples in [A + L, B - L] only
/// (A, B the common span of the two streams), as vtkPlusPrincipalMotionDetectionAlgo is given them.
TimeSignal plusTrackerSignal(const PlusRecording& rec, const TimeSignal& video, double max_lag) {
  const double A = std::max(video.t.front(), rec.tracker_t.front());
  const double B = std::min(video.t.back(), rec.tracker_t.back());
  return surgnav::principalAxisSignal(rec.tracker_t, rec.probe_in_reference, 1e-4, A + max_lag, B - max_lag);
}

TEST(TemporalCalibrationPlusData, ReproducesPlusTrackerLag) {
  PlusRecording rec;
  if (!loadPlus(rec)) return;
  ASSERT_EQ(rec.tracker_t.size(), 801u);
  ASSERT_EQ(rec.video.t.size(), 201u);
  const TimeSignal tracker = surgnav::principalAxisSignal(rec.tracker_t, rec.probe_in_reference);
  // signal = tracker (PLUS's moving stream), reference = video (its fixed one): offset = -TrackerLagSec.
  const TemporalCalibrationResult r = surgnav::calibrateTemporalOffset(tracker, rec.video);
  std::cout << "PLUS data, default: offset " << r.offset << " s (TrackerLagSec " << r.plus_lag << " s, PLUS "
            << rec.lag << " s), sigma " << r.offset_sigma << " s, error " << r.error * 1e3 << " mm (PLUS "
            << rec.error << "), max_error " << r.max_error * 1e3 << " mm (PLUS " << rec.max_error << "), rms "
            << r.rms_error * 1e3 << " mm, correlation " << r.correlation << ", N_eff " << r.effective_samples
            << "\n";
  for (const std::string& w : r.warnings) std::cout << "  warning: " << w << "\n";
  EXPECT_TRUE(r.signal_is_moving);
  EXPECT_EQ(r.correlation_sign, -1.0);  // the line's |y| falls as the probe moves along +axis
  EXPECT_NEAR(r.plus_lag, rec.lag, 0.005);  // PLUS's own tolerance, MAX_ALLOWED_TIME_LAG_DIFF_SEC
  EXPECT_NEAR(r.offset, -rec.lag, 0.005);
  // PLUS's CalibrationError includes the residuals of its clamped ends (see the header): ours, without them,
  // must be below it; plus_compatible reproduces it (next test).
  EXPECT_LT(r.error * 1e3, rec.error - 1.0);
}

TEST(TemporalCalibrationPlusData, PlusCompatibleReproducesPlusErrors) {
  PlusRecording rec;
  if (!loadPlus(rec)) return;
  TemporalCalibrationOptions o;
  o.plus_compatible = true;
  const TimeSignal tracker = plusTrackerSignal(rec, rec.video, o.max_lag);
  const TemporalCalibrationResult r = surgnav::calibrateTemporalOffset(tracker, rec.video, o);
  std::cout << "PLUS data, plus_compatible: TrackerLagSec " << r.plus_lag << " s (PLUS " << rec.lag
            << "), CalibrationError " << r.error * 1e3 << " mm (PLUS " << rec.error << "), MaxCalibrationError "
            << r.max_error * 1e3 << " mm (PLUS " << rec.max_error << "), sigma " << r.offset_sigma << " s\n";
  EXPECT_NEAR(r.plus_lag, rec.lag, 0.005);          // MAX_ALLOWED_TIME_LAG_DIFF_SEC
  EXPECT_NEAR(r.error * 1e3, rec.error, 1.0);       // MAX_ALLOWED_ERROR_DIFF
  EXPECT_NEAR(r.max_error * 1e3, rec.max_error, 1.0);
}

TEST(TemporalCalibrationPlusData, ShiftedVideoStampsMoveTheOffsetByTheShift) {
  PlusRecording rec;
  if (!loadPlus(rec)) return;
  const double shift = 0.020;  // the video clock 20 ms later: the tracker needs 20 ms more offset
  TimeSignal shifted = rec.video;
  for (double& t : shifted.t) t += shift;
  for (bool plus : {false, true}) {
    TemporalCalibrationOptions o;
    o.plus_compatible = plus;
    const TimeSignal tracker = plus ? plusTrackerSignal(rec, rec.video, o.max_lag)
                                    : surgnav::principalAxisSignal(rec.tracker_t, rec.probe_in_reference);
    const TimeSignal tracker_shifted = plus ? plusTrackerSignal(rec, shifted, o.max_lag) : tracker;
    const double before = surgnav::calibrateTemporalOffset(tracker, rec.video, o).offset;
    const double after = surgnav::calibrateTemporalOffset(tracker_shifted, shifted, o).offset;
    std::cout << "PLUS data, video stamps +20 ms (" << (plus ? "plus_compatible" : "default") << "): offset "
              << before << " -> " << after << " s, moved " << (after - before) * 1e3 << " ms\n";
    // plus_compatible keeps PLUS's lag grid (-max_lag + k coarse step + j resolution, no refinement): the shift
    // is recovered to within one grid step there.
    EXPECT_NEAR(after - before, shift, plus ? o.resolution + 1e-6 : 1e-3);
  }
}

}  // namespace
