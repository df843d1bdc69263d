// Time as an error source (CONVENTIONS.md section 9; doc/time.md): exact nanosecond stamps from a message to a
// watch's result, the device clock offset applied once at ingest, latency per body, the velocity estimate, the motion
// term's coverage by Monte Carlo at 50, 100 and 200 mm/s, joints in motion, and ~calibrate_time_offset through the
// session with a fake clock (recovered offset, stored, reloaded, buffers moved with the clock).
#include <gtest/gtest.h>

#include <random>

#include "session_test_helpers.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/motion.h"
#include "surgnav/core/scene_graph.h"

using namespace surgnav;
using namespace surgnav::session_test;

namespace {

/// tracker and tracker2 (registered: a static edge), pointer on tracker2 and pointer_b (rigid with it) on tracker,
/// patient_ref on tracker; the tip in CT composes the two devices.
std::string twoTrackerScene(double offset, double offset_sigma, double jitter) {
  return R"(
frames: [tracker]
devices:
  - {name: tracker2, clock_offset: )" + std::to_string(offset) + ", clock_offset_sigma: " + std::to_string(offset_sigma) +
         ", stamp_jitter: " + std::to_string(jitter) + R"(}
tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /ref, max_age: 0.2,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
  - {frame: pointer_b, parent: tracker, topic: /pb, max_age: 0.2,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
  - {frame: pointer, parent: tracker2, device: tracker2, topic: /p, max_age: 0.2,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
static_edges:
  - {parent: tracker, child: tracker2, translation: [0.3, 0, 0], rpy: [0, 0, 0.2]}
  - {parent: pointer, child: pointer_tip, translation: [0, 0, -0.16]}
  - {parent: patient_ref, child: ct, translation: [0.01, 0.02, 0.03]}
watches:
  - {name: tip_in_ct, target: ct, source: pointer_tip}
)";
}

const RigidPose kTrackerToTracker2{matrixFromRpy(0, 0, 0.2), Vec3(0.3, 0, 0)};

/// The pointer's true pose in the tracker at time t: a sweep along x at `speed` (m/s), sinusoidal when speed is 0.
RigidPose pointerAt(double t, double speed) {
  RigidPose p = pointerPose();
  p.t.x() += speed > 0.0 ? speed * t : 0.03 * std::sin(2.0 * M_PI * 0.7 * t) + 0.01 * std::sin(2.0 * M_PI * 1.9 * t);
  p.t.y() += speed > 0.0 ? 0.0 : 0.02 * std::cos(2.0 * M_PI * 0.45 * t);
  return p;
}

}  // namespace

TEST(TimeModel, StampsAreExactNanosecondsFromMessageToWatch) {
  Recorder rec;
  NavigationSession s(parseSceneConfig(kScene, "scene"), "", rec);
  s.start();
  const Stamp t = Stamp::fromNs(1700000000123456789LL);  // not representable in double seconds
  ASSERT_NE(Stamp(t.sec()), t);
  s.ingest(kRef, message("tracker", t, refPose()));
  s.ingest(kPointer, message("tracker", t, pointerPose()));
  const auto tip = rec.of("tip_in_ct");
  ASSERT_FALSE(tip.empty());
  EXPECT_TRUE(tip.back().valid);
  EXPECT_EQ(tip.back().stamp.ns(), 1700000000123456789LL);
  ASSERT_FALSE(rec.samples.empty());
  EXPECT_EQ(rec.samples.back().second.ns(), 1700000000123456789LL);  // /tf too
}

TEST(TimeModel, TheDeviceOffsetIsAppliedOnceAtIngest) {
  Recorder rec;
  NavigationSession s(parseSceneConfig(twoTrackerScene(0.015, 0.0, 0.0), "scene"), "", rec);
  s.start();
  ASSERT_EQ(s.deviceCount(), 2u);  // tracker2 declared, tracker implicit (the bodies' parent)
  EXPECT_EQ(s.bodyDevice(2).name(), "tracker2");
  EXPECT_EQ(s.bodyDevice(0).name(), "tracker");
  TrackerMessage m = message("tracker2", Stamp(100.0), kTrackerToTracker2.inverse() * pointerPose());
  m.receive_time = Stamp(100.020);
  ASSERT_EQ(s.ingest(2, m), SampleOutcome::Accepted);
  Stamp newest;
  const auto samples = s.graph().trackedSamples("pointer");
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_EQ(samples[0].stamp, Stamp(100.015));  // graph time = device stamp + clock_offset
  EXPECT_EQ(rec.samples.back().second, Stamp(100.015));
  const BodyHealth h = s.bodyHealth()[2];
  EXPECT_EQ(h.device, "tracker2");
  EXPECT_NEAR(h.latency_p50, 0.005, 1e-6);  // receive - corrected stamp
  // A stamp 0 ("not visible") stays a loss at the receive time, not at the offset.
  TrackerMessage lost = m;
  lost.stamp = Stamp();
  lost.receive_time = Stamp(100.05);
  EXPECT_EQ(s.ingest(2, lost), SampleOutcome::Lost);
}

TEST(TimeModel, VelocityOfAMotionIsItsSlopeWithACovarianceThatMatchesTheNoise) {
  // Exact line: v and omega recovered.
  const Vec3 v(0.1, -0.05, 0.02), w(0.3, 0.0, -0.2);
  std::vector<TrackedSample> s(8);
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double t = 1.0 + k / 60.0;
    s[k].stamp = t;
    s[k].valid = true;
    s[k].pose = RigidPose{expSO3(w * t), Vec3(0.1, 0.2, -1.0) + v * t};
  }
  VelocityEstimate e = estimateVelocity(s.data(), s.size());
  EXPECT_EQ(e.samples, 8u);
  EXPECT_LT((e.V.head<3>() - v).norm(), 1e-9);
  EXPECT_LT((e.V.tail<3>() - w).norm(), 1e-9);
  // One sample: the prior, no velocity.
  e = estimateVelocity(s.data(), 1);
  EXPECT_EQ(e.V, Vec6::Zero());
  EXPECT_DOUBLE_EQ(e.covariance(0, 0), kSpeedPrior * kSpeedPrior);
  // A lost sample ends the run; samples older than the window are left out.
  s[5].valid = false;
  EXPECT_EQ(estimateVelocity(s.data(), s.size()).samples, 2u);
  // Noise: the spread of v over seeds matches the predicted sigma (still body, 0.2 mm per axis at 60 Hz).
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 2e-4);
  double sum2 = 0.0, predicted = 0.0;
  const int trials = 4000;
  for (int i = 0; i < trials; ++i) {
    for (std::size_t k = 0; k < s.size(); ++k) {
      s[k].valid = true;
      s[k].pose = RigidPose{Mat3::Identity(), Vec3(n(rng), n(rng), n(rng))};
      s[k].noise = Vec6::Constant(4e-8);
    }
    e = estimateVelocity(s.data(), s.size());
    sum2 += e.V(0) * e.V(0);
    predicted += e.covariance(0, 0);
  }
  // The residual variance can only raise the floor of the sample noise: the prediction is the noise's or above.
  const double ratio = sum2 / predicted;
  EXPECT_GT(ratio, 0.80) << ratio;
  EXPECT_LT(ratio, 1.05) << ratio;
}

// The issue's Monte Carlo: a pointer sweeping at 50, 100, 200 mm/s, its device's stamps off by a random offset of sd
// sigma_t = 5 ms (drawn per trial: clock_offset_sigma), tracker noise 0.1 mm: the 95 % sphere bound of the newest
// sample covers the true error >= 95 % of the time with the motion term, and far less without it.
TEST(TimeModel, TheMotionTermCoversARandomOffsetAtEverySpeed) {
  const double sigma_t = 5e-3, sigma_p = 1e-4;
  std::mt19937 rng(11);
  std::normal_distribution<double> unit(0.0, 1.0);
  for (double speed : {0.05, 0.1, 0.2}) {
    int inside_with = 0, inside_without = 0;
    const int trials = 1500;
    for (int trial = 0; trial < trials; ++trial) {
      const double offset = sigma_t * unit(rng);  // the true clock error of this trial
      FrameGraph with_model, without_model;
      TrackedEdgeConfig cfg;
      cfg.rules.max_age = 1.0;
      cfg.default_covariance = Vec6(sigma_p * sigma_p, sigma_p * sigma_p, sigma_p * sigma_p, 1e-8, 1e-8, 1e-8).asDiagonal();
      with_model.setTracked("tracker", "pointer", cfg);
      without_model.setTracked("tracker", "pointer", cfg);
      RigidPose measured;
      for (int k = 0; k < 12; ++k) {
        const double t_true = k / 60.0;  // the pose at t_true, stamped t_true + offset
        measured = pointerAt(t_true, speed);
        measured.t += sigma_p * Vec3(unit(rng), unit(rng), unit(rng));
        TrackedSample s;
        s.stamp = Stamp(10.0 + t_true + offset);
        s.pose = measured;
        s.q = Quat(measured.R);
        with_model.addCheckedSample("pointer", s, false, true, sigma_t);
        TrackedSample s2 = s;
        without_model.addCheckedSample("pointer", s2, false, true, 0.0);
      }
      // The truth at the newest stamp's time: the pose the graph says is there.
      const Stamp stamp = Stamp(10.0 + 11.0 / 60.0 + offset);
      const Vec3 truth = pointerAt(stamp - Stamp(10.0), speed).t;
      const LookupResult a = with_model.lookup("tracker", "pointer", stamp);
      const LookupResult b = without_model.lookup("tracker", "pointer", stamp);
      inside_with += (a.point.point.position - truth).norm() <= a.point.position.bound ? 1 : 0;
      inside_without += (b.point.point.position - truth).norm() <= b.point.position.bound ? 1 : 0;
    }
    const double with = double(inside_with) / trials, without = double(inside_without) / trials;
    std::printf("[ time ] %.0f mm/s, sigma_t 5 ms: inside the 95 %% bound %.1f %% with the motion term, %.1f %% without\n",
                speed * 1e3, 100.0 * with, 100.0 * without);
    EXPECT_GE(with, 0.95) << speed;
    EXPECT_LT(without, 0.8) << speed;  // the term is what covers it
  }
}

TEST(TimeModel, AStillToolKeepsItsBound) {
  FrameGraph g0, g1;
  TrackedEdgeConfig cfg;
  cfg.rules.max_age = 1.0;
  cfg.default_covariance = Vec6(1e-8, 1e-8, 1e-8, 1e-6, 1e-6, 1e-6).asDiagonal();
  g0.setTracked("tracker", "pointer", cfg);
  g1.setTracked("tracker", "pointer", cfg);
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1e-4);
  for (int k = 0; k < 20; ++k) {
    TrackedSample s;
    s.stamp = Stamp(5.0 + k / 60.0);
    s.pose = RigidPose{Mat3::Identity(), Vec3(n(rng), n(rng), -1.0 + n(rng))};
    TrackedSample s2 = s;
    g0.addCheckedSample("pointer", s, false, true, 0.0);
    g1.addCheckedSample("pointer", s2, false, true, 5e-3);
  }
  const double b0 = g0.lookup("tracker", "pointer").point.position.bound;
  const double b1 = g1.lookup("tracker", "pointer").point.position.bound;
  EXPECT_GE(b1, b0);
  EXPECT_LT(b1, 1.01 * b0) << b0 << " " << b1;  // noise-only velocity: under 1 % more
}

TEST(TimeModel, CalibrateTimeOffsetRecoversStoresAndReloadsTheOffset) {
  TempDir dir;
  const std::string path = dir.path + "/calibration.yaml";
  const double true_offset = 0.015;  // tracker2's stamps are 15 ms early: graph time = its stamp + 0.015
  Recorder rec;
  auto session = std::make_unique<NavigationSession>(parseSceneConfig(twoTrackerScene(0.0, 0.0, 5e-4), "scene"), path, rec);
  session->start();
  FakeClock clock;
  clock.t = 1000.0;
  Stamp next = 1000.0;
  std::mt19937 rng(5);
  std::normal_distribution<double> jitter(0.0, 5e-4), noise(0.0, 1e-4);
  clock.feed = [&](Stamp t) {
    while (next <= t) {
      const double tt = next - Stamp(1000.0);
      RigidPose p = pointerAt(tt, 0.0);
      p.t += noise(rng) * Vec3::Ones();
      session->ingest(kRef, message("tracker", next, refPose()));
      TrackerMessage mb = message("tracker", next, p);
      session->ingest(1, mb);
      TrackerMessage m = message("tracker2", next - true_offset + jitter(rng), kTrackerToTracker2.inverse() * p);
      m.receive_time = next;
      session->ingest(2, m);
      next += 1.0 / 60.0;
    }
  };
  TimeOffsetRequest req;
  req.device = "tracker2";
  req.reference_device = "tracker";
  req.frame = "pointer";
  req.reference_frame = "pointer_b";
  req.duration = 8.0;
  req.store = true;
  const TimeOffsetReply r = session->calibrateTimeOffset(req, "/test", clock);
  std::printf("[ time ] recovered offset %.3f ms (truth 15 ms), sigma %.3f ms, correlation %.4f\n", r.offset * 1e3,
              r.offset_sigma * 1e3, r.alignment.correlation);
  EXPECT_NEAR(r.offset, true_offset, 1e-3);
  EXPECT_GT(r.offset_sigma, 0.0);
  EXPECT_LT(r.offset_sigma, 2e-3);
  EXPECT_TRUE(r.stored);
  EXPECT_NEAR(session->bodyDevice(2).clock().offset, r.offset, 1e-9);
  // The buffer moved with the clock: the newest pointer sample is on the graph's time, and the chain is valid.
  clock.sleep(0.05);
  const LookupResult tip = session->graph().lookup("ct", "pointer_tip");
  EXPECT_TRUE(tip.ok()) << tip.message;
  // The stored offset is loaded by a new session on the same file.
  session.reset();
  Recorder rec2;
  NavigationSession again(parseSceneConfig(twoTrackerScene(0.0, 0.0, 5e-4), "scene"), path, rec2);
  again.start();
  EXPECT_NEAR(again.bodyDevice(2).clock().offset, r.offset, 1e-9);  // kept in nanoseconds
  EXPECT_NEAR(again.bodyDevice(2).clock().offset_sigma, r.offset_sigma, 1e-12);
  EXPECT_NEAR(again.bodyDevice(2).clock().jitter, 5e-4, 1e-12);  // the scene's
}

TEST(TimeModel, CalibrateTimeOffsetRefusesByName) {
  Recorder rec;
  NavigationSession s(parseSceneConfig(twoTrackerScene(0.0, 0.0, 0.0), "scene"), "", rec);
  s.start();
  FakeClock clock;
  TimeOffsetRequest req;
  req.device = "tracker9";
  req.reference_device = "tracker";
  req.frame = "pointer";
  req.reference_frame = "pointer_b";
  auto refused = [&](const std::string& part) {
    try {
      s.calibrateTimeOffset(req, "", clock);
      ADD_FAILURE() << "accepted; expected: " << part;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  refused("no device named 'tracker9'");
  req.device = "tracker2";
  req.frame = "pointer_b";
  refused("'pointer_b' is not a tracked body of device 'tracker2'");
  req.frame = "pointer";
  req.duration = 61.0;
  refused("field 'duration'");
  req.duration = 0.0;
  refused("only 0 samples of 'pointer'");  // nothing buffered yet
}

TEST(TimeModel, DevicesInTheSceneAreCheckedByName) {
  auto refused = [](const std::string& devices, const std::string& part) {
    try {
      parseSceneConfig("frames: [tracker]\ndevices:\n" + devices, "scene");
      ADD_FAILURE() << "accepted: " << devices;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  refused("  - {name: t2, clock_offset: 20}\n", "clock_offset must be within +-10 s");
  refused("  - {name: t2, stamp_jitter: -1}\n", "stamp_jitter must be in [0, 1] s");
  refused("  - {name: t2}\n  - {name: t2}\n", "duplicate device");
  refused("  - {name: '2t'}\n", "invalid device name");
  refused("  - {name: t2, offset: 1}\n", "offset");
}
