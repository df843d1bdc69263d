// The navigation session's rules without ROS: which watches publish after an update and in what order, the
// change-only publishing of the clock tick, guarded watches, the time-jump reset, still windows through a fake
// clock (a body lost mid-window, timeouts, fatal statuses, the cap on waits), the fuse gate and capture.
#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "session_test_helpers.h"
#include "surgnav/core/calibration_file.h"
#include "surgnav/core/errors.h"

using namespace surgnav;
using namespace surgnav::session_test;

namespace {

struct Fixture {
  explicit Fixture(const std::string& calibration_path = "")
      : session(parseSceneConfig(kScene, "session scene"), calibration_path, rec) {
    session.start();
  }
  /// One sample of each of the given bodies at t (their nominal poses plus `shift` on the pointer).
  void sampleAll(Stamp t, const Vec3& pointer_shift = Vec3::Zero()) {
    session.ingest(kRef, message("tracker", t, refPose()));
    session.ingest(kRef2, message("tracker", t, ref2Pose()));
    RigidPose p = pointerPose();
    p.t += pointer_shift;
    session.ingest(kPointer, message("tracker", t, p));
  }
  Recorder rec;
  NavigationSession session;
};

void expectThrowsWith(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no exception";
  } catch (const Error& e) {
    const std::string m = e.what();
    for (const std::string& p : parts) EXPECT_NE(m.find(p), std::string::npos) << "'" << p << "' not in: " << m;
  }
}

}  // namespace

TEST(NavigationSession, WatchesFollowTheirChainInStampOrder) {
  Fixture f;
  f.sampleAll(10.0);
  // Before the first valid evaluation every update may matter: each sample re-evaluated tip_in_ct, but only the
  // complete chain at 10.0 is valid, and the invalid verdicts before it came first.
  auto tip = f.rec.of("tip_in_ct");
  ASSERT_FALSE(tip.empty());
  EXPECT_TRUE(tip.back().valid) << tip.back().status;
  EXPECT_EQ(tip.back().stamp, Stamp(10.0));
  for (std::size_t i = 1; i < tip.size(); ++i) EXPECT_GE(tip[i].stamp, tip[i - 1].stamp);
  // The probe's watch has walked no chain yet: every update re-evaluated and published it (NO_DATA each time).
  auto probe = f.rec.of("probe_in_tracker");
  ASSERT_EQ(probe.size(), 3u);
  for (const auto& m : probe) EXPECT_EQ(m.status, "NO_DATA");

  // A probe sample: probe_in_tracker publishes, tip_in_ct (its chain holds no us_probe) does not.
  f.rec.watches.clear();
  f.session.ingest(kProbe, message("tracker", 10.01, probePose()));
  ASSERT_EQ(f.rec.of("probe_in_tracker").size(), 1u);
  EXPECT_TRUE(f.rec.of("probe_in_tracker")[0].valid);
  EXPECT_TRUE(f.rec.of("tip_in_ct").empty());

  // Two bodies of the chain at one stamp: the first gives the chain's new common time only when both have it, so
  // exactly one valid message per stamp (the reference alone leaves the common time at the pointer's 10.0, which
  // was already published).
  f.rec.watches.clear();
  f.session.ingest(kRef, message("tracker", 10.02, refPose()));
  f.session.ingest(kRef2, message("tracker", 10.02, ref2Pose()));
  f.session.ingest(kPointer, message("tracker", 10.02, pointerPose()));
  tip = f.rec.of("tip_in_ct");
  ASSERT_EQ(tip.size(), 1u);
  EXPECT_TRUE(tip[0].valid);
  EXPECT_EQ(tip[0].stamp, Stamp(10.02));
}

TEST(NavigationSession, TickPublishesOnlyAChangeOfValidityOrStatus) {
  Fixture f;
  f.sampleAll(20.0);
  f.rec.watches.clear();
  f.session.tick(20.05);  // still fresh (max_age 0.1): nothing new to say
  EXPECT_TRUE(f.rec.of("tip_in_ct").empty());
  f.session.tick(20.2);  // the bodies stopped: STALE, once
  auto tip = f.rec.of("tip_in_ct");
  ASSERT_EQ(tip.size(), 1u);
  EXPECT_FALSE(tip[0].valid);
  EXPECT_EQ(tip[0].status, "STALE");
  EXPECT_EQ(tip[0].stamp, Stamp(20.2));  // an invalid verdict carries the time it was judged at
  f.session.tick(20.3);
  EXPECT_EQ(f.rec.of("tip_in_ct").size(), 1u);  // no change, no message
  // Fresh data again: valid, and later than the STALE verdict, so it is published.
  f.sampleAll(20.35);
  tip = f.rec.of("tip_in_ct");
  EXPECT_TRUE(tip.back().valid);
  EXPECT_EQ(tip.back().stamp, Stamp(20.35));
}

TEST(NavigationSession, AResultOlderThanWhatWasPublishedIsNotPublished) {
  Fixture f;
  f.sampleAll(30.0);
  f.session.tick(30.2);  // STALE at 30.2
  f.rec.watches.clear();
  // A late sample of the pointer alone (stamp 30.15 < 30.2): the chain's common time lags the published verdict.
  RigidPose p = pointerPose();
  f.session.ingest(kPointer, message("tracker", 30.15, p));
  for (const auto& m : f.rec.of("tip_in_ct")) EXPECT_GE(m.stamp, Stamp(30.2)) << m.status;
}

TEST(NavigationSession, GuardedWatchIsInconsistentWhileItsCheckFails) {
  TempDir dir;
  Fixture f(dir.path + "/calibration.yaml");
  FakeClock clock;
  clock.t = 40.0;
  Stamp next = 40.0;
  Vec3 bump = Vec3::Zero();
  clock.feed = [&](Stamp t) {
    while (next <= t) {
      f.session.ingest(kRef, message("tracker", next, refPose()));
      RigidPose r2 = ref2Pose();
      r2.t += bump;
      f.session.ingest(kRef2, message("tracker", next, r2));
      f.session.ingest(kPointer, message("tracker", next, pointerPose()));
      next += 1.0 / 60.0;
    }
  };
  CaptureRequest req;
  req.name = "second_reference";
  req.duration = 0.5;
  const CaptureReply captured = f.session.captureRelation(req, "/test", clock);
  EXPECT_GE(captured.average.samples, 25u);
  EXPECT_LT((captured.average.mean.translation() - (refPose().inverse() * ref2Pose()).t).norm(), 1e-9);
  // A 5 mm bump of the second reference: the check fails, and the guarded watch with it.
  f.rec.watches.clear();
  f.rec.checks.clear();
  bump = Vec3(0.005, 0.0, 0.0);
  clock.sleep(0.05);
  ASSERT_FALSE(f.rec.checks.empty());
  EXPECT_EQ(f.rec.checks.back().status, "INCONSISTENT");
  auto tip = f.rec.of("tip_in_ct");
  ASSERT_FALSE(tip.empty());
  EXPECT_FALSE(tip.back().valid);
  EXPECT_EQ(tip.back().status, "INCONSISTENT");
  // Put back: consistent again, and the watch valid.
  bump = Vec3::Zero();
  clock.sleep(0.05);
  EXPECT_EQ(f.rec.checks.back().status, "OK");
  EXPECT_TRUE(f.rec.of("tip_in_ct").back().valid);
}

TEST(NavigationSession, ABackwardsTimeJumpClearsTheBuffersAndRestartsTheOrdering) {
  Fixture f;
  f.sampleAll(100.0);
  f.session.tick(100.01);
  f.rec.watches.clear();
  f.session.tick(50.0);  // the bag restarted
  EXPECT_EQ(f.session.graph().timeJumps(), 1u);
  bool warned = false;
  for (const std::string& l : f.rec.logs) warned = warned || l.find("time jumped backwards") != std::string::npos;
  EXPECT_TRUE(warned);
  f.sampleAll(50.01);
  auto tip = f.rec.of("tip_in_ct");
  ASSERT_FALSE(tip.empty());
  EXPECT_TRUE(tip.back().valid);
  EXPECT_EQ(tip.back().stamp, Stamp(50.01));  // older than what was published before the jump, and published
}

namespace {

/// A pointer tip held still near the reference, with a given jitter, fed at 60 Hz by the fake clock.
struct StillFeeder {
  Fixture& f;
  FakeClock& clock;
  Stamp next;
  std::function<RigidPose(Stamp)> pointer = [](Stamp) { return pointerPose(); };
  std::function<bool(Stamp)> lost = [](Stamp) { return false; };
  void install() {
    clock.feed = [this](Stamp t) {
      while (next <= t) {
        f.session.ingest(kRef, message("tracker", next, refPose()));
        f.session.ingest(kRef2, message("tracker", next, ref2Pose()));
        if (lost(next)) {
          TrackerMessage m = message("tracker", next, pointerPose());
          m.position = Vec3::Constant(std::nan(""));  // the driver's "not visible"
          f.session.ingest(kPointer, m);
        } else {
          f.session.ingest(kPointer, message("tracker", next, pointer(next)));
        }
        next += 1.0 / 60.0;
      }
    };
  }
};

}  // namespace

TEST(NavigationSession, CollectPointAveragesAStillWindow) {
  Fixture f;
  FakeClock clock;
  clock.t = 200.0;
  StillFeeder feed{f, clock, 200.0};
  feed.install();
  CollectRequest req;
  req.tip_frame = "pointer_tip";
  req.reference_frame = "patient_ref";
  req.duration = 0.5;
  const CollectReply r = f.session.collectPoint(req, clock);
  const Vec3 expected = refPose().inverse() * (pointerPose() * Vec3(0, 0, -0.16));
  EXPECT_LT((r.average.mean - expected).norm(), 1e-9);
  EXPECT_GE(r.average.last_stamp - r.average.first_stamp, 0.5);
  EXPECT_LE(r.average.last_stamp - r.average.first_stamp, 0.5 + 1.0 / 60.0 + 1e-9);
  EXPECT_EQ(r.average.samples, 31u);  // 0.5 s at 60 Hz, both ends
  EXPECT_NEAR(r.rms, std::sqrt(r.average.covariance.trace()), 1e-15);
  EXPECT_LT(clock.t - Stamp(200.0), 0.6);
}

TEST(NavigationSession, ABodyLostMidWindowRestartsTheWindow) {
  Fixture f;
  FakeClock clock;
  clock.t = 300.0;
  StillFeeder feed{f, clock, 300.0};
  // The pointer is lost for 0.1 s, 0.3 s into the wait.
  feed.lost = [](Stamp t) { return t > Stamp(300.3) && t < Stamp(300.4); };
  feed.install();
  CollectRequest req;
  req.tip_frame = "pointer_tip";
  req.reference_frame = "patient_ref";
  req.duration = 0.5;
  const CollectReply r = f.session.collectPoint(req, clock);
  // The window is entirely after the loss: no sample from before it was averaged in.
  EXPECT_GT(r.average.first_stamp, Stamp(300.4));
  EXPECT_GE(r.average.last_stamp - r.average.first_stamp, 0.5);
}

TEST(NavigationSession, CollectPointTimesOutNamingTheLastProblem) {
  Fixture f;
  FakeClock clock;
  clock.t = 400.0;
  StillFeeder feed{f, clock, 400.0};
  // The tip sweeps 10 mm/s: never still within 0.5 mm.
  feed.pointer = [](Stamp t) {
    RigidPose p = pointerPose();
    p.t.x() += 0.01 * (t - Stamp(400.0));
    return p;
  };
  feed.install();
  CollectRequest req;
  req.tip_frame = "pointer_tip";
  req.reference_frame = "patient_ref";
  req.duration = 0.5;
  req.timeout = 1.0;
  expectThrowsWith([&] { f.session.collectPoint(req, clock); },
                   {"collect_point", "no still window within 1 s", "'pointer_tip' in 'patient_ref'", "moving"});
  EXPECT_GE(clock.t - Stamp(400.0), 1.0);
  EXPECT_LT(clock.t - Stamp(400.0), 1.01);
  // A session clock that stops (a bag that ended): the wall clock ends the wait, and says why.
  FakeClock stopped;
  stopped.t = 410.0;
  stopped.stop_session_clock = true;
  expectThrowsWith([&] { f.session.collectPoint(req, stopped); }, {"the clock stopped advancing"});
  EXPECT_GT(stopped.wall, 3.0 - 0.01);
}

TEST(NavigationSession, AFatalStatusEndsTheWaitAtOnce) {
  Fixture f;
  FakeClock clock;
  clock.t = 500.0;
  CollectRequest req;
  req.tip_frame = "no_such_tip";
  req.reference_frame = "patient_ref";
  expectThrowsWith([&] { f.session.collectPoint(req, clock); }, {"collect_point", "unknown frame 'no_such_tip'"});
  EXPECT_EQ(clock.wall, 0.0);
  req.tip_frame = "pointer_tip";
  req.duration = 61.0;
  expectThrowsWith([&] { f.session.collectPoint(req, clock); }, {"field 'duration'", "(0, 60]"});
}

TEST(NavigationSession, AtMostFourWaitsRunAtOnce) {
  Fixture f;
  // A clock whose sleep blocks until released: four waits park inside the session.
  struct BlockingClock : Clock {
    std::mutex m;
    std::condition_variable cv;
    bool released = false;
    std::atomic<int> sleeping{0};
    Stamp now() override { return Stamp(600.0); }
    double wallSeconds() override { return 0.0; }
    bool sleep(double) override {
      ++sleeping;
      std::unique_lock<std::mutex> lock(m);
      cv.wait(lock, [&] { return released; });
      return false;  // shutting down: ends the wait
    }
  } clock;
  CollectRequest req;
  req.tip_frame = "pointer_tip";
  req.reference_frame = "patient_ref";
  std::vector<std::thread> waits;
  std::atomic<int> ended{0};
  for (int i = 0; i < NavigationSession::kMaxLongCalls; ++i) {
    waits.emplace_back([&] {
      try {
        f.session.collectPoint(req, clock);
      } catch (const Error&) {
      }
      ++ended;
    });
  }
  while (clock.sleeping < NavigationSession::kMaxLongCalls) std::this_thread::yield();
  expectThrowsWith([&] { f.session.collectPoint(req, clock); }, {"collect_point refused", "4 long calls"});
  {
    std::lock_guard<std::mutex> lock(clock.m);
    clock.released = true;
  }
  clock.cv.notify_all();
  for (auto& t : waits) t.join();
  EXPECT_EQ(ended, NavigationSession::kMaxLongCalls);
  // The slots were released on the way out: a new wait is admitted (and ends on the unknown frame at once).
  req.tip_frame = "nowhere";
  expectThrowsWith([&] { f.session.collectPoint(req, clock); }, {"unknown frame 'nowhere'"});
}

TEST(NavigationSession, CaptureRefusesARelationThatMoved) {
  TempDir dir;
  Fixture f(dir.path + "/calibration.yaml");
  FakeClock clock;
  clock.t = 700.0;
  Stamp next = 700.0;
  clock.feed = [&](Stamp t) {
    while (next <= t) {
      f.session.ingest(kRef, message("tracker", next, refPose()));
      RigidPose r2 = ref2Pose();
      r2.t.y() += 0.01 * (next - Stamp(700.0));  // the second reference drifts 10 mm/s
      f.session.ingest(kRef2, message("tracker", next, r2));
      next += 1.0 / 60.0;
    }
  };
  CaptureRequest req;
  req.name = "second_reference";
  req.duration = 1.0;
  expectThrowsWith([&] { f.session.captureRelation(req, "/test", clock); },
                   {"capture_relation 'second_reference'", "moved during the window", "hold still"});
  req.name = "no_such_check";
  expectThrowsWith([&] { f.session.captureRelation(req, "/test", clock); }, {"no consistency check named"});
}

TEST(NavigationSession, FuseOnlyAgreeingEstimatesOfAStoredRegistration) {
  TempDir dir;
  Fixture f(dir.path + "/calibration.yaml");
  const std::vector<Vec3> model = {Vec3(0.05, 0, 0), Vec3(0, 0.06, 0), Vec3(0, 0, 0.07), Vec3(0.03, 0.03, -0.02),
                                   Vec3(-0.04, 0.01, 0.02)};
  const RigidPose T_ref_lesion{matrixFromRpy(0.2, 0.1, -0.3), Vec3(0.02, -0.01, 0.05)};
  auto request = [&](const Vec3& offset) {
    RegisterRequest r;
    r.fixed_frame = "patient_ref";
    r.moving_frame = "lesion";
    for (std::size_t i = 0; i < model.size(); ++i) {
      // Deterministic 0.2 mm perturbations, different per call through `offset`.
      const Vec3 e = 2e-4 * Vec3(std::sin(3.0 * i + offset.x() * 1e4), std::cos(5.0 * i), std::sin(7.0 * i + 1.0));
      r.moving_points.push_back(model[i]);
      r.fixed_points.push_back(T_ref_lesion * model[i] + e + offset);
    }
    r.fle_rms = 3.5e-4;
    r.store = true;
    return r;
  };
  RegisterRequest first = request(Vec3::Zero());
  first.fuse = true;
  expectThrowsWith([&] { f.session.registerPoints(first, "/test"); }, {"fuse", "no registration", "'lesion'"});
  first.fuse = false;
  first.store = false;
  RegisterRequest fuse_only = first;
  fuse_only.fuse = true;
  expectThrowsWith([&] { f.session.registerPoints(fuse_only, "/test"); }, {"fuse needs store"});
  first.store = true;
  const RegisterReply a = f.session.registerPoints(first, "/test");
  ASSERT_TRUE(a.stored);
  EXPECT_FALSE(a.fused);
  // A second, agreeing registration: fused, with a smaller covariance than either.
  RegisterRequest second = request(Vec3(1e-5, 0, 0));
  second.fuse = true;
  const RegisterReply b = f.session.registerPoints(second, "/test");
  ASSERT_TRUE(b.fused);
  EXPECT_LE(b.d2, b.d2_threshold);
  EXPECT_LT(b.stored_transform.messageCovariance().trace(), a.result.T_fixed_moving.messageCovariance().trace());
  EXPECT_LT(b.stored_transform.messageCovariance().trace(), b.result.T_fixed_moving.messageCovariance().trace());
  // One 5 mm off: refused with its d2, the stored edge unchanged.
  const UncertainTransform before = f.session.graph().lookup("patient_ref", "lesion").T_target_source;
  RegisterRequest third = request(Vec3(0.005, 0, 0));
  third.fuse = true;
  expectThrowsWith([&] { f.session.registerPoints(third, "/test"); }, {"fuse refused", "d2 = "});
  const UncertainTransform after = f.session.graph().lookup("patient_ref", "lesion").T_target_source;
  EXPECT_EQ((after.translation() - before.translation()).norm(), 0.0);
}

TEST(NavigationSession, RequestsAreCheckedByName) {
  Fixture f;
  RegisterRequest r;
  r.fixed_frame = "ct";
  r.moving_frame = "ct";
  expectThrowsWith([&] { f.session.registerPoints(r, ""); }, {"both 'ct'"});
  r.moving_frame = "model";
  r.fixed_points = {Vec3(0, 0, 0), Vec3(std::nan(""), 0, 0)};
  r.moving_points = {Vec3(0, 0, 0), Vec3(1, 0, 0)};
  expectThrowsWith([&] { f.session.registerPoints(r, ""); }, {"fixed_points[1]", "NaN"});
  r.fixed_points.assign(NavigationSession::kMaxRequestItems + 1, Vec3::Zero());
  expectThrowsWith([&] { f.session.registerPoints(r, ""); }, {"fixed_points", "cap of 100000"});
  PivotRequest p;
  p.tool_frame = "pointer";
  p.action = 7;
  expectThrowsWith([&] { f.session.calibratePivot(p, ""); }, {"unknown action 7"});
  p.action = static_cast<int>(PivotAction::Start);
  p.tool_frame = "ct";
  expectThrowsWith([&] { f.session.calibratePivot(p, ""); }, {"'ct' is not a tracked body"});
}

TEST(NavigationSession, CalibrationHealthNamesTheState) {
  Fixture f;
  const CalibrationHealth h = f.session.calibrationHealth();
  EXPECT_FALSE(h.error);
  EXPECT_EQ(h.message, "not persisting (no calibration file)");
  EXPECT_GE(f.rec.static_announcements, 1u);  // start() announced the static edges
}

TEST(NavigationSession, ARegistrationItsResidualsContradictIsNotStoredUnlessForced) {
  // CONVENTIONS.md section 9: fiducials typed in mm against points in m give an FRE no 0.35 mm FLE explains.
  TempDir dir;
  const std::string path = dir.path + "/calibration.yaml";
  Fixture f(path);
  const std::vector<Vec3> model = {Vec3(0.05, 0, 0), Vec3(0, 0.06, 0), Vec3(0, 0, 0.07), Vec3(0.03, 0.03, -0.02),
                                   Vec3(-0.04, 0.01, 0.02)};
  const RigidPose T_ref_lesion{matrixFromRpy(0.2, 0.1, -0.3), Vec3(0.02, -0.01, 0.05)};
  RegisterRequest req;
  req.fixed_frame = "patient_ref";
  req.moving_frame = "lesion";
  for (std::size_t i = 0; i < model.size(); ++i) {
    const Vec3 e = 2e-4 * Vec3(std::sin(3.0 * i), std::cos(5.0 * i), std::sin(7.0 * i + 1.0));
    req.moving_points.push_back(1e3 * model[i]);  // the CT's fiducials in mm
    req.fixed_points.push_back(T_ref_lesion * model[i] + e);
  }
  req.fle_rms = 3.5e-4;
  req.store = true;
  expectThrowsWith([&] { f.session.registerPoints(req, "/test"); },
                   {"not stored", "FRE", "contradicts fle_rms 0.35 mm", "chi2inv(0.999, 9)", "units"});
  EXPECT_FALSE(f.session.graph().hasFrame("lesion"));  // nothing written
  // Without store the estimate is returned with the statistic (the caller sees the contradiction).
  req.store = false;
  const RegisterReply unstored = f.session.registerPoints(req, "/test");
  EXPECT_GT(unstored.plausibility, unstored.plausibility_limit);
  // Forced: stored, audited, and with the FLE the residuals show, not the one claimed.
  req.store = req.force = true;
  const RegisterReply forced = f.session.registerPoints(req, "/test");
  EXPECT_TRUE(forced.stored);
  EXPECT_GE(forced.result.fle_rms_used, forced.result.fle_rms_estimated);
  EXPECT_GT(forced.result.fle_rms_used, 100 * req.fle_rms);
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.find("lesion"), nullptr);
  EXPECT_NE(file.find("lesion")->provenance.note.find("force"), std::string::npos);
  // In metres the same fiducials are plausible and stored without force.
  req.force = false;
  for (std::size_t i = 0; i < model.size(); ++i) req.moving_points[i] = model[i];
  const RegisterReply good = f.session.registerPoints(req, "/test");
  EXPECT_TRUE(good.stored);
  EXPECT_GE(good.plausibility, 0.0);
  EXPECT_LT(good.plausibility, good.plausibility_limit);
}

TEST(NavigationSession, VerifyPointRefusesABadLandmarkRmsOrConfidenceBeforeCollecting) {
  // Checked before the still window: a refused request takes no time (the clock never advances).
  Fixture f;
  f.sampleAll(Stamp(100.0));
  FakeClock clock;
  clock.t = Stamp(100.0);
  VerifyRequest req;
  req.tip_frame = "pointer_tip";
  req.image_frame = "patient_ref";
  req.landmark_rms = 1e3;
  expectThrowsWith([&] { f.session.verifyPoint(req, clock); }, {"landmark_rms", "verifies nothing"});
  req.landmark_rms = 1e-3;
  req.confidence = 1.5;
  expectThrowsWith([&] { f.session.verifyPoint(req, clock); }, {"confidence"});
  EXPECT_EQ(clock.wall, 0.0);
}

TEST(NavigationSession, SetTransformRefusesAbsurdDistancesAndEndlessFrames) {
  Fixture f;
  StaticEdge e("ct", "lesion", UncertainTransform(Mat3::Identity(), Vec3(120.0, 0.0, 0.0)));  // 120 mm typed as m
  expectThrowsWith([&] { f.session.setTransform(e, false, "/test"); }, {"'lesion'", "120 m", "max_distance 10 m"});
  EXPECT_FALSE(f.session.graph().hasFrame("lesion"));
  // Frames created without store until the cap; then refused by name, while replacing an edge still works.
  const std::size_t start = f.session.graph().frameCount();
  for (std::size_t k = start; k < NavigationSession::kMaxFrames; ++k) {
    f.session.setTransform(StaticEdge("ct", "f" + std::to_string(k), UncertainTransform()), false, "/test");
  }
  EXPECT_EQ(f.session.graph().frameCount(), NavigationSession::kMaxFrames);
  expectThrowsWith([&] { f.session.setTransform(StaticEdge("ct", "one_more", UncertainTransform()), false, "/test"); },
                   {"'one_more'", "the most it takes (1000)"});
  const std::string last = "f" + std::to_string(NavigationSession::kMaxFrames - 1);
  EXPECT_NO_THROW(f.session.setTransform(StaticEdge("ct", last, UncertainTransform(Mat3::Identity(), Vec3(0.01, 0, 0))),
                                         false, "/test"));
}
