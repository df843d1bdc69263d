// Ultrasound probe calibration: exact recovery, Monte Carlo covariance and coverage (given targets and one fixed
// unknown point), outliers, degenerate and invalid input, and PLUS's fCal 2.0 freehand calibration (real data).
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "expect_invalid.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/us_calibration.h"

using namespace surgnav;

namespace {

using Vec2 = Eigen::Vector2d;
using Mat8 = Eigen::Matrix<double, 8, 8>;
using Vec8 = Eigen::Matrix<double, 8, 1>;

constexpr double kDeg = M_PI / 180.0;

// Ground truth: a probe with the image 1-5 cm from its marker, an arbitrary rotation, sx != sy (m/px).
struct Truth {
  RigidPose T_probe_image{rodrigues(Vec3(0.4, -1.0, 0.3), 2.3), Vec3(0.018, -0.032, 0.011)};
  Vec2 spacing{0.12e-3, 0.09e-3};
  Vec3 point{0.05, -0.02, 0.35};  // the cross-wire, reference frame
  RigidPose T_ref_probe0{rodrigues(Vec3(1.0, 1.0, 0.0), 0.7), Vec3(0.1, -0.05, 0.3)};
};

struct SimOptions {
  int n = 50;
  bool fixed_point = false;
  double sigma_px = 1.0;     // px per axis
  double sigma_el = 0.5e-3;  // m, the target's offset from the image plane
  double half_range = 30.0 * kDeg;
  Vec3 axis_mask = Vec3::Ones();  // which probe axes rotate
};

// n probe poses R_i = R0 Exp(w_i), w_i uniform in +-half_range per (masked) axis. Each sees the target at a true
// pixel uniform in a 640 x 480 image, a true elevation offset N(0, sigma_el); the reported pixel adds N(0, sigma_px).
// Given targets: the probe also translates +-5 cm and target_i is where the true pixel and offset are. Fixed point:
// the probe translation is chosen so that the cross-wire is at that pixel and offset.
UsCalibrationProblem simulate(std::mt19937& rng, const Truth& T, const SimOptions& o) {
  std::uniform_real_distribution<double> ang(-o.half_range, o.half_range), u(20.0, 620.0), v(20.0, 460.0),
      shift(-0.05, 0.05);
  std::normal_distribution<double> g(0.0, 1.0);
  UsCalibrationProblem pr;
  for (int i = 0; i < o.n; ++i) {
    RigidPose T_ref_probe;
    T_ref_probe.R = T.T_ref_probe0.R * expSO3(Vec3(ang(rng), ang(rng), ang(rng)).cwiseProduct(o.axis_mask));
    const Vec2 q(u(rng), v(rng));
    const Vec3 y_image(T.spacing(0) * q(0), T.spacing(1) * q(1), o.sigma_el * g(rng));
    const Vec3 y_probe = T.T_probe_image * y_image;
    if (o.fixed_point) {
      T_ref_probe.t = T.point - T_ref_probe.R * y_probe;
    } else {
      T_ref_probe.t = T.T_ref_probe0.t + Vec3(shift(rng), shift(rng), shift(rng));
      pr.targets.push_back(T_ref_probe * y_probe);
    }
    pr.probe_poses.push_back(T_ref_probe);
    pr.pixels.push_back(q + o.sigma_px * Vec2(g(rng), g(rng)));
  }
  pr.pixel_sigma = o.sigma_px > 0 ? o.sigma_px : 1.0;
  pr.elevation_sigma = o.sigma_el;
  return pr;
}

// Estimation error in the result's convention: truth = estimate + delta, [dt dtheta dsx dsy].
Vec8 errorOf(const UsCalibrationResult& r, const Truth& T) {
  Vec8 d;
  d.segment<3>(0) = T.T_probe_image.t - r.T_probe_image.t;
  d.segment<3>(3) = logSO3(T.T_probe_image.R * r.T_probe_image.R.transpose());
  d.segment<2>(6) = T.spacing - r.pixel_spacing;
  return d;
}

std::string fmtVecMm(const Vec3& v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "(%.3f, %.3f, %.3f)", v(0), v(1), v(2));
  return buf;
}

// P(d2 <= gate) for d2 = chi2_k / (chi2_nu / nu): the coverage of the chi-square gate when the covariance is
// scaled by sigma_hat^2 with nu degrees of freedom (8 F(8, nu)). Midpoint quadrature over the chi2_nu density.
double studentizedCoverage(double gate, int k, int nu) {
  const double h = 0.005 * nu, top = nu + 20.0 * std::sqrt(2.0 * nu);
  double p = 0.0;
  for (double x = 0.5 * h; x < top; x += h) {
    const double log_density =
        (0.5 * nu - 1.0) * std::log(x) - 0.5 * x - 0.5 * nu * std::log(2.0) - std::lgamma(0.5 * nu);
    p += std::exp(log_density) * chi2cdf(gate * x / nu, k) * h;
  }
  return p;
}

template <typename E>
void expectThrowsWith(const std::function<void()>& f, const std::vector<std::string>& words) {
  try {
    f();
    ADD_FAILURE() << "accepted; expected an error naming '" << words.front() << "'";
  } catch (const E& e) {
    for (const std::string& w : words) EXPECT_NE(std::string(e.what()).find(w), std::string::npos) << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong error type: " << e.what();
  }
}

}  // namespace

// Exact data (no noise, no elevation offset): the truth to rounding, in both modes, and the helpers agree.
TEST(UsCalibration, ExactDataRecoversTruth) {
  const Truth T;
  for (bool fixed : {false, true}) {
    std::mt19937 rng(11);
    SimOptions o;
    o.fixed_point = fixed;
    o.sigma_px = 0.0;
    o.sigma_el = 0.0;
    o.n = 20;
    const UsCalibrationProblem pr = simulate(rng, T, o);
    const UsCalibrationResult r = calibrateUsProbe(pr);
    EXPECT_LT((r.T_probe_image.t - T.T_probe_image.t).norm(), 1e-10) << fixed;
    EXPECT_LT(rotationAngleBetween(r.T_probe_image.R, T.T_probe_image.R), 1e-9) << fixed;
    EXPECT_LT((r.pixel_spacing - T.spacing).cwiseAbs().maxCoeff(), 1e-13) << fixed;
    EXPECT_LT(r.residual_rms, 1e-10);
    EXPECT_TRUE(r.outliers.empty());
    EXPECT_EQ(r.point.has_value(), fixed);
    if (fixed) {
      EXPECT_LT((*r.point - T.point).norm(), 1e-10);
    }
    for (int i = 0; i < o.n; ++i) {
      const Vec3 target = fixed ? T.point : pr.targets[i];
      EXPECT_LT((usPixelToReference(pr.probe_poses[i], r.T_probe_image, r.pixel_spacing, pr.pixels[i]) - target).norm(),
                1e-10);
    }
    const Eigen::Matrix4d M = usImageToProbeMatrix(r.T_probe_image, r.pixel_spacing);
    const Vec2 q(300.0, 200.0);
    EXPECT_LT(
        ((M * Eigen::Vector4d(q(0), q(1), 0.0, 1.0)).head<3>() - usPixelToProbe(r.T_probe_image, r.pixel_spacing, q))
            .norm(),
        1e-15);
    EXPECT_NEAR(M.col(0).head<3>().norm(), T.spacing(0), 1e-13);
    EXPECT_NEAR(M.col(1).head<3>().norm(), T.spacing(1), 1e-13);
    EXPECT_NEAR(M.col(2).head<3>().norm(), 0.5 * (T.spacing(0) + T.spacing(1)), 1e-13);  // PLUS's convention
    EXPECT_LT((M.col(2).head<3>().normalized() - r.T_probe_image.R.col(2)).norm(), 1e-12);
  }
}

// One noisy calibration per mode: the truth within a few predicted sigmas (Mahalanobis, 8 dof), sigma_hat near 1.
TEST(UsCalibration, NoisyRecoveryWithinPredictedSigma) {
  const Truth T;
  for (bool fixed : {false, true}) {
    std::mt19937 rng(fixed ? 21 : 22);
    SimOptions o;
    o.fixed_point = fixed;
    o.n = 60;
    const UsCalibrationResult r = calibrateUsProbe(simulate(rng, T, o));
    const Vec8 d = errorOf(r, T);
    const double d2 = d.dot(r.covariance.ldlt().solve(d));
    EXPECT_LT(d2, chi2inv(0.999, 8)) << "fixed point " << fixed;
    for (int k = 0; k < 8; ++k) EXPECT_LT(std::abs(d(k)), 4.0 * std::sqrt(r.covariance(k, k))) << k;
    EXPECT_NEAR(r.sigma_hat, 1.0, 0.2);
    EXPECT_TRUE(r.outliers.empty());
    std::printf(
        "[ us ] %s: |dt| %.3f mm (sigma %.3f), drot %.3f deg, dsx %.2e, dsy %.2e m/px, d2 %.2f, cond %.3g, "
        "rms %.3f mm, %d iterations\n",
        fixed ? "fixed point" : "targets", 1e3 * d.head<3>().norm(),
        1e3 * std::sqrt(r.covariance.topLeftCorner<3, 3>().trace()), d.segment<3>(3).norm() / kDeg, d(6), d(7), d2,
        r.condition, 1e3 * r.residual_rms, r.iterations);
  }
}

// The solution minimises the documented cost, computed here independently from usPixelToReference and the image
// frame: isotropic (elevation_sigma = 0), the plain 3-D sum of squares in metres; anisotropic, the pixel
// reprojection errors over pixel_sigma plus the out-of-plane distance over elevation_sigma. Every +-h step of the 8
// parameters (and of the point) raises it.
TEST(UsCalibration, SolutionMinimisesTheDocumentedCost) {
  const Truth T;
  for (bool fixed : {false, true}) {
    for (bool aniso : {false, true}) {
      std::mt19937 rng(fixed ? 71 : 72);
      SimOptions o;
      o.fixed_point = fixed;
      o.sigma_px = 2.0;
      UsCalibrationProblem pr = simulate(rng, T, o);
      if (!aniso) pr.elevation_sigma = 0.0;
      const UsCalibrationResult r = calibrateUsProbe(pr);
      ASSERT_TRUE(r.outliers.empty());
      auto cost = [&](const RigidPose& X, const Vec2& s, const Vec3& P) {
        double c = 0.0;
        for (std::size_t i = 0; i < pr.pixels.size(); ++i) {
          const Vec3 target = fixed ? P : pr.targets[i];
          if (!aniso) {
            c += (usPixelToReference(pr.probe_poses[i], X, s, pr.pixels[i]) - target).squaredNorm();
          } else {
            const Vec3 y = (pr.probe_poses[i] * X).inverse() * target;  // the target in the image frame
            c += std::pow((y(0) / s(0) - pr.pixels[i](0)) / pr.pixel_sigma, 2) +
                 std::pow((y(1) / s(1) - pr.pixels[i](1)) / pr.pixel_sigma, 2) + std::pow(y(2) / pr.elevation_sigma, 2);
          }
        }
        return c;
      };
      const Vec3 P = fixed ? *r.point : Vec3::Zero();
      const double c0 = cost(r.T_probe_image, r.pixel_spacing, P);
      for (int j = 0; j < (fixed ? 11 : 8); ++j) {
        for (double sign : {-1.0, 1.0}) {
          RigidPose X = r.T_probe_image;
          Vec2 sp = r.pixel_spacing;
          Vec3 Pp = P;
          if (j < 3)
            X.t(j) += sign * 1e-6;
          else if (j < 6)
            X.R = expSO3(sign * 1e-5 * Vec3::Unit(j - 3)) * X.R;
          else if (j < 8)
            sp(j - 6) += sign * 1e-9;
          else
            Pp(j - 8) += sign * 1e-6;
          EXPECT_GT(cost(X, sp, Pp), c0) << "parameter " << j << " sign " << sign << " fixed " << fixed << " aniso "
                                         << aniso;
        }
      }
    }
  }
}

namespace {

// Monte Carlo: the spread of the estimate against the mean predicted 8x8 covariance (diagonal within 5 %), the
// coverage of the truth by the predicted 95 % ellipsoid, the fixed point's covariance and a corner pixel's.
// 8000 trials: the standard error of a variance ratio is sqrt(2 / 8000) = 1.6 %, so the 5 % tolerance is 3.2 of it.
// Sanitizer builds (GCC's __SANITIZE_ADDRESS__, as make sanitize compiles at -O1) run 1000 trials with every
// statistical tolerance widened by sqrt(8): there the run looks for memory errors, the statistics are the same.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr int kMonteCarloTrials = 1000;
#else
constexpr int kMonteCarloTrials = 8000;
#endif

void monteCarlo(bool fixed, unsigned seed) {
  const int trials = kMonteCarloTrials;
  const double widen = std::sqrt(8000.0 / trials);
  const Truth T;
  std::mt19937 rng(seed);
  SimOptions o;
  o.fixed_point = fixed;
  o.n = 50;
  Vec8 mean = Vec8::Zero();
  Mat8 scatter = Mat8::Zero(), predicted = Mat8::Zero();
  Mat3 p_scatter = Mat3::Zero(), p_predicted = Mat3::Zero();
  double corner_ss = 0.0, corner_pred = 0.0;
  int covered = 0, covered_known = 0, point_covered = 0, rejected = 0;
  const double gate8 = chi2inv(0.95, 8), gate3 = chi2inv(0.95, 3);
  const Vec2 corner(640.0, 480.0);
  const Vec3 corner_true = usPixelToProbe(T.T_probe_image, T.spacing, corner);
  for (int k = 0; k < trials; ++k) {
    const UsCalibrationResult r = calibrateUsProbe(simulate(rng, T, o));
    rejected += static_cast<int>(r.outliers.size());
    const Vec8 d = errorOf(r, T);
    mean += d;
    scatter += d * d.transpose();
    predicted += r.covariance;
    const double d2 = d.dot(r.covariance.ldlt().solve(d));
    covered += d2 <= gate8;
    covered_known += d2 * r.sigma_hat * r.sigma_hat <= gate8;  // with the noise level known (as simulated)
    const Vec3 dc = corner_true - usPixelToProbe(r.T_probe_image, r.pixel_spacing, corner);
    corner_ss += dc.squaredNorm();
    corner_pred += usPixelCovarianceInProbe(r, corner).trace();
    if (fixed) {
      const Vec3 dp = T.point - *r.point;
      p_scatter += dp * dp.transpose();
      p_predicted += r.point_covariance;
      point_covered += dp.dot(r.point_covariance.ldlt().solve(dp)) <= gate3;
    }
  }
  mean /= trials;
  const Mat8 mc = (scatter - trials * mean * mean.transpose()) / (trials - 1);
  predicted /= trials;
  const char* names[8] = {"dx", "dy", "dz", "drx", "dry", "drz", "dsx", "dsy"};
  std::printf("[ us ] %s, %d trials: MC / predicted variance:", fixed ? "fixed point" : "targets", trials);
  for (int j = 0; j < 8; ++j) {
    const double ratio = mc(j, j) / predicted(j, j);
    std::printf(" %s %.3f", names[j], ratio);
    EXPECT_NEAR(ratio, 1.0, 0.05 * widen) << names[j];
    // No bias beyond 0.04 sigma (3.6 standard errors of the mean, sigma / sqrt(trials)).
    EXPECT_LT(std::abs(mean(j)), 0.04 * widen * std::sqrt(predicted(j, j))) << names[j];
  }
  const double coverage = static_cast<double>(covered) / trials;
  const double coverage_known = static_cast<double>(covered_known) / trials;
  const double expected = studentizedCoverage(gate8, 8, 3 * o.n - (fixed ? 11 : 8));
  const double corner_ratio = corner_ss / corner_pred;
  std::printf(
      "; coverage %.4f (expected %.4f with sigma_hat), %.4f with sigma known; corner pixel MSE / predicted "
      "%.3f; false rejections %d of %d",
      coverage, expected, coverage_known, corner_ratio, rejected, trials * o.n);
  // Standard error of a coverage near 0.95 over 8000 trials: 0.0024 (1000: 0.0069).
  EXPECT_NEAR(coverage_known, 0.95, 0.012 * widen);
  EXPECT_NEAR(coverage, expected, 0.012 * widen);
  EXPECT_NEAR(corner_ratio, 1.0, 0.05 * widen);
  EXPECT_LE(rejected, trials * o.n / 1000);
  if (fixed) {
    p_predicted /= trials;
    const Mat3 p_mc = p_scatter / trials;
    const double point_coverage = static_cast<double>(point_covered) / trials;
    const double point_expected = studentizedCoverage(gate3, 3, 3 * o.n - 11);
    std::printf("; point MC / predicted %.3f %.3f %.3f, coverage %.4f (expected %.4f)", p_mc(0, 0) / p_predicted(0, 0),
                p_mc(1, 1) / p_predicted(1, 1), p_mc(2, 2) / p_predicted(2, 2), point_coverage, point_expected);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(p_mc(j, j) / p_predicted(j, j), 1.0, 0.05 * widen) << j;
    EXPECT_NEAR(point_coverage, point_expected, 0.012 * widen);
  }
  std::printf("\n");
}

}  // namespace

TEST(UsCalibration, MonteCarloCovarianceTargets) { monteCarlo(false, 101); }
TEST(UsCalibration, MonteCarloCovarianceFixedPoint) { monteCarlo(true, 202); }

// A few grossly wrong pixels (a mis-segmented reflection) are flagged, and the result stays within the clean sigma.
TEST(UsCalibration, GrossOutliersRejected) {
  const Truth T;
  for (bool fixed : {false, true}) {
    std::mt19937 rng(fixed ? 31 : 32);
    SimOptions o;
    o.fixed_point = fixed;
    o.n = 60;
    const UsCalibrationProblem clean = simulate(rng, T, o);
    const UsCalibrationResult r_clean = calibrateUsProbe(clean);
    UsCalibrationProblem bad = clean;
    const std::vector<std::size_t> corrupted = {4, 17, 42};
    bad.pixels[4] += Vec2(60.0, -45.0);
    bad.pixels[17] += Vec2(-30.0, 80.0);
    bad.pixels[42] += Vec2(50.0, 50.0);
    const UsCalibrationResult r = calibrateUsProbe(bad);
    EXPECT_EQ(r.outliers, corrupted) << "fixed point " << fixed;
    ASSERT_EQ(r.residuals.size(), clean.pixels.size());
    for (std::size_t i : corrupted) EXPECT_GT(r.residuals[i], 10.0 * r.residual_rms);
    const Vec8 d = errorOf(r, T), d_clean = errorOf(r_clean, T);
    for (int k = 0; k < 8; ++k) {
      EXPECT_LT(std::abs(d(k)), 4.0 * std::sqrt(r_clean.covariance(k, k))) << k;
      // Same inliers as the clean fit minus three: close to it.
      EXPECT_LT(std::abs(d(k) - d_clean(k)), 1.5 * std::sqrt(r_clean.covariance(k, k))) << k;
    }
    // Without the gate the three pixels pull the fit far outside the clean sigma.
    bad.reject_outliers = false;
    const UsCalibrationResult r_all = calibrateUsProbe(bad);
    const Vec8 d_all = errorOf(r_all, T);
    EXPECT_TRUE(r_all.outliers.empty());
    EXPECT_GT(d_all.dot(r_clean.covariance.ldlt().solve(d_all)), 100.0);
  }
}

// A majority of gross outliers: the median gate cannot tell them from the inliers in general (no estimator can
// without a trusted noise level), so each case is either refused because the gate rejects more than half, or
// returned with the warning that the residuals contradict the stated pixel noise (which the node's plausibility
// check refuses to store). Never a silent answer.
TEST(UsCalibration, MajorityOfOutliersNeverSilent) {
  const Truth T;
  int refused = 0;
  for (bool fixed : {false, true}) {
    for (unsigned seed = 41; seed < 51; ++seed) {
      std::mt19937 rng(seed);
      SimOptions o;
      o.n = 40;
      o.fixed_point = fixed;
      UsCalibrationProblem pr = simulate(rng, T, o);
      std::uniform_real_distribution<double> dir(0.0, 2.0 * M_PI), size(20.0, 100.0);
      for (int i = 0; i < 21; ++i) {
        const double a = dir(rng);
        pr.pixels[i] += size(rng) * Vec2(std::cos(a), std::sin(a));
      }
      try {
        const UsCalibrationResult r = calibrateUsProbe(pr);
        EXPECT_GT(r.sigma_hat, 3.0);
        bool warned = false;
        for (const std::string& w : r.warnings) warned |= w.find("times the stated noise") != std::string::npos;
        EXPECT_TRUE(warned) << "seed " << seed << " fixed point " << fixed;
      } catch (const DegenerateInputError& e) {
        EXPECT_NE(std::string(e.what()).find("more than half"), std::string::npos) << e.what();
        ++refused;
      }
    }
  }
  EXPECT_GT(refused, 0);  // the refusal itself is reached
  std::printf("[ us ] 21 of 40 outliers: %d of 20 sets refused as more than half, the others warned\n", refused);
}

// Degenerate sweeps are refused with a message naming what is missing.
TEST(UsCalibration, DegenerateInputRefused) {
  const Truth T;
  {  // pure translation with an unknown point
    std::mt19937 rng(51);
    SimOptions o;
    o.fixed_point = true;
    o.axis_mask = Vec3::Zero();
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(simulate(rng, T, o)); },
                                           {"rotation spread", "only translate"});
  }
  {  // an almost static sweep (+-1 deg) with an unknown point
    std::mt19937 rng(50);
    SimOptions o;
    o.fixed_point = true;
    o.half_range = 1.0 * kDeg;
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(simulate(rng, T, o)); },
                                           {"rotation spread", "below the minimum 5.00 deg"});
  }
  {  // rotation about a single axis with an unknown point
    std::mt19937 rng(52);
    SimOptions o;
    o.fixed_point = true;
    o.axis_mask = Vec3(0.0, 1.0, 0.0);
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(simulate(rng, T, o)); },
                                           {"rotation spread", "rotates only about (0.000, 1.000, 0.000)"});
  }
  for (bool fixed : {false, true}) {  // all pixels on one line
    std::mt19937 rng(53);
    SimOptions o;
    o.fixed_point = fixed;
    o.sigma_px = 0.0;
    UsCalibrationProblem pr = simulate(rng, T, o);
    for (Vec2& q : pr.pixels) q(1) = 0.75 * q(0) + 10.0;  // the data no longer matter: the layout is refused first
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(pr); }, {"collinear", "unobservable"});
  }
  {  // all pixels at one place
    std::mt19937 rng(54);
    SimOptions o;
    UsCalibrationProblem pr = simulate(rng, T, o);
    for (Vec2& q : pr.pixels) q = Vec2(320.0, 240.0);
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(pr); }, {"coincident"});
  }
  {  // too few observations
    std::mt19937 rng(55);
    SimOptions o;
    o.n = 5;
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(simulate(rng, T, o)); }, {"at least 6", "got 5"});
    o.n = 7;
    o.fixed_point = true;
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(simulate(rng, T, o)); }, {"at least 8", "got 7"});
  }
  {  // targets that do not move with the pixels
    std::mt19937 rng(56);
    SimOptions o;
    UsCalibrationProblem pr = simulate(rng, T, o);
    for (std::size_t i = 0; i < pr.targets.size(); ++i) pr.targets[i] = pr.probe_poses[i] * Vec3(0.01, 0.02, 0.03);
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(pr); }, {"no pixel scale", "do not move"});
  }
  {  // the condition gate itself: a sound set against a very strict limit names the weakest combination
    std::mt19937 rng(57);
    SimOptions o;
    o.fixed_point = true;
    UsCalibrationProblem pr = simulate(rng, T, o);
    pr.max_condition = 2.0;
    expectThrowsWith<DegenerateInputError>([&] { calibrateUsProbe(pr); },
                                           {"ill-conditioned", "condition number", "least determined"});
  }
}

TEST(UsCalibration, InvalidInputRefused) {
  const Truth T;
  std::mt19937 rng(61);
  SimOptions o;
  o.n = 12;
  const UsCalibrationProblem good = simulate(rng, T, o);
  auto with = [&](const std::function<void(UsCalibrationProblem&)>& change) {
    return [good, change] {
      UsCalibrationProblem pr = good;
      change(pr);
      calibrateUsProbe(pr);
    };
  };
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.pixels[3](0) = NAN; }), "pixels[3]");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.probe_poses.pop_back(); }), "probe_poses");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.targets.pop_back(); }), "targets");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.targets[1](2) = INFINITY; }), "targets[1]");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.probe_poses[2].t(0) = NAN; }), "probe_poses[2]");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.probe_poses[5].R(0, 0) += 0.1; }), "probe_poses[5]");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.probe_poses[6].R.col(2) *= -1.0; }), "probe_poses[6]");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.pixel_sigma = 0.0; }), "pixel_sigma");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.elevation_sigma = -1e-3; }), "elevation_sigma");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.outlier_sigmas = NAN; }), "outlier_sigmas");
  expectInvalidNaming(with([](UsCalibrationProblem& p) { p.max_iterations = 0; }), "max_iterations");
  // A rotation that is off by a tracker's rounding (5e-4) is accepted and gives the same answer.
  UsCalibrationProblem rounded = good;
  for (RigidPose& P : rounded.probe_poses) P.R *= 1.0 + 5e-4;
  const UsCalibrationResult a = calibrateUsProbe(good), b = calibrateUsProbe(rounded);
  EXPECT_LT((a.T_probe_image.t - b.T_probe_image.t).norm(), 1e-9);
}

namespace {

// The value of attribute `name` in the element text starting at `from` (before `limit`), or "" if absent.
std::string attribute(const std::string& xml, std::size_t from, std::size_t limit, const std::string& name) {
  const std::string key = name + "=\"";
  const std::size_t a = xml.find(key, from);
  if (a == std::string::npos || a >= limit) return "";
  const std::size_t b = xml.find('"', a + key.size());
  return xml.substr(a + key.size(), b - a - key.size());
}

std::vector<double> numbers(const std::string& text) {
  std::istringstream s(text);  // tabs, spaces and CRLF are all whitespace; "e-005" parses
  std::vector<double> v;
  double x;
  while (s >> x) v.push_back(x);
  return v;
}

}  // namespace

// PLUS's freehand calibration baseline (fCal 2.0 phantom, 3 N-wire layers): the 552 middle-wire
// (PositionInImageFrame px, PositionInProbeFrame mm) pairs of the 184 OK calibration frames, fitted as given
// targets with identity probe poses, against PLUS's ImageToProbe (read from the same file).
TEST(UsCalibration, RealDataPlusFreehandCalibration) {
  const std::string path =
      std::string(SURGNAV_SHARED_DATA_DIR) + "/plus_us_calibration/FreehandCalibration3NWires_fCal2.0.results.xml";
  std::ifstream f(path, std::ios::binary);
  if (!f.good()) FAIL() << "missing real-data file " << path;
  const std::string xml((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());

  // Upstream ImageToProbe (mm, pixel scale in the 3x3 block).
  const std::size_t tr = xml.find("<Transform From=\"Image\" To=\"Probe\"");
  ASSERT_NE(tr, std::string::npos) << path;
  const std::vector<double> m = numbers(attribute(xml, tr, xml.find("/>", tr), "Matrix"));
  ASSERT_EQ(m.size(), 16u) << path;
  Eigen::Matrix4d plus;
  for (int k = 0; k < 16; ++k) plus(k / 4, k % 4) = m[k];
  const double plus_sx = plus.block<3, 1>(0, 0).norm(), plus_sy = plus.block<3, 1>(0, 1).norm();  // mm/px
  const Vec3 plus_t = plus.block<3, 1>(0, 3);                                                     // mm

  const std::size_t begin = xml.find("<CalibrationData>"), end = xml.find("</CalibrationData>");
  ASSERT_TRUE(begin != std::string::npos && end != std::string::npos) << path;
  UsCalibrationProblem pr;
  std::vector<Vec3> probe_mm;
  int ok_frames = 0;
  for (std::size_t at = xml.find("<Frame ", begin); at < end; at = xml.find("<Frame ", at + 1)) {
    if (attribute(xml, at, xml.find('>', at), "SegmentationStatus") != "OK") continue;
    ++ok_frames;
    const std::size_t frame_end = xml.find("</Frame>", at);
    for (std::size_t w = xml.find("<MiddleWire ", at); w < frame_end; w = xml.find("<MiddleWire ", w + 1)) {
      const std::size_t close = xml.find("/>", w);
      const std::vector<double> img = numbers(attribute(xml, w, close, "PositionInImageFrame"));
      const std::vector<double> prb = numbers(attribute(xml, w, close, "PositionInProbeFrame"));
      ASSERT_EQ(img.size(), 4u);
      ASSERT_EQ(prb.size(), 4u);
      pr.pixels.emplace_back(img[0], img[1]);
      probe_mm.emplace_back(prb[0], prb[1], prb[2]);
      pr.targets.push_back(1e-3 * probe_mm.back());
      pr.probe_poses.push_back(RigidPose{});
    }
  }
  ASSERT_EQ(ok_frames, 184);
  ASSERT_EQ(pr.pixels.size(), 552u);

  // PLUS's own affine on these pairs (the README's 0.517 mm).
  double plus_mean = 0.0;
  for (std::size_t i = 0; i < pr.pixels.size(); ++i) {
    plus_mean += ((plus * Eigen::Vector4d(pr.pixels[i](0), pr.pixels[i](1), 0.0, 1.0)).head<3>() - probe_mm[i]).norm();
  }
  plus_mean /= pr.pixels.size();

  for (bool reject : {false, true}) {
    pr.reject_outliers = reject;
    const UsCalibrationResult r = calibrateUsProbe(pr);
    const double sx = 1e3 * r.pixel_spacing(0), sy = 1e3 * r.pixel_spacing(1);  // mm/px
    const Vec3 t = 1e3 * r.T_probe_image.t;
    double mean = 0.0;
    for (std::size_t i = 0; i < pr.pixels.size(); ++i) {
      if (std::find(r.outliers.begin(), r.outliers.end(), i) == r.outliers.end()) mean += r.residuals[i];
    }
    mean *= 1e3 / (pr.pixels.size() - r.outliers.size());
    double mean_all = 0.0;
    for (double e : r.residuals) mean_all += e;
    mean_all *= 1e3 / r.residuals.size();
    std::string dropped;
    for (std::size_t i : r.outliers) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%s%zu (%.2f mm)", dropped.empty() ? " (" : ", ", i, 1e3 * r.residuals[i]);
      dropped += buf;
    }
    if (!dropped.empty()) dropped += ")";
    std::printf(
        "[ us ] PLUS fCal2.0 (outlier rejection %s): sx %.5f (PLUS %.5f) sy %.5f (PLUS %.5f) mm/px, t %s "
        "(PLUS %s) mm, |dt| %.3f mm; mean 3-D error %.4f mm over the inliers, %.4f over all 552 (PLUS affine "
        "%.4f); rms %.4f mm; %zu outliers%s; sigma(sx) %.2e, sigma(t) %s mm; cond %.3g; %d iterations\n",
        reject ? "on" : "off", sx, plus_sx, sy, plus_sy, fmtVecMm(t).c_str(), fmtVecMm(plus_t).c_str(),
        (t - plus_t).norm(), mean, mean_all, plus_mean, 1e3 * r.residual_rms, r.outliers.size(), dropped.c_str(),
        1e3 * std::sqrt(r.covariance(6, 6)), fmtVecMm(1e3 * r.covariance.diagonal().head<3>().cwiseSqrt()).c_str(),
        r.condition, r.iterations);
    EXPECT_NEAR(sx, plus_sx, 0.01 * plus_sx);
    EXPECT_NEAR(sy, plus_sy, 0.01 * plus_sy);
    EXPECT_LT((t - plus_t).cwiseAbs().maxCoeff(), 0.5);
    EXPECT_LE(mean_all, 0.53);
  }
  // The reference figures as documented upstream (the parser read the right numbers).
  EXPECT_NEAR(plus_sx, 0.08033, 1e-5);
  EXPECT_NEAR(plus_sy, 0.07446, 1e-5);
  EXPECT_NEAR(plus_mean, 0.517, 1e-3);
}
