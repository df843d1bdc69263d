// Frame graph: every lookup status path (OK, UNKNOWN_FRAME, NOT_CONNECTED, STALE, EXTRAPOLATION, GAP, MISSING,
// NO_DATA), invalid arguments, and typed, named errors for bad tracker input.
#include <gtest/gtest.h>

#include <cmath>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace {

// Status paths, each through both APIs.
class FrameGraphStatus : public ::testing::Test {
 protected:
  void SetUp() override {
    TrackedEdgeConfig cfg;
    cfg.rules.max_age = 0.2;
    g.setTracked("tracker", "pointer", cfg);
    g.setTracked("tracker", "patient_ref", cfg);
    g.addStatic(StaticEdge::measured("pointer", "pointer_tip", Mat3::Identity(), Vec3(0, 0, 0.15)));
    g.addStatic(StaticEdge::measured("patient_ref", "ct", Mat3::Identity(), Vec3(0.1, 0, 0)));
    g.addFrame("island");
    for (int k = 0; k <= 100; ++k) {
      const double t = 100.0 + 0.01 * k;
      g.addTrackedSample("pointer", t, Mat3::Identity(), Vec3(0.01 * k, 0, 0));
      g.addTrackedSample("patient_ref", t, Mat3::Identity(), Vec3(0, 0.01 * k, 0));
    }
  }
  template <class E>
  void expectThrows(const std::string& target, const std::string& source, double time, const std::string& needle) {
    try {
      g.lookup(target, source, time);
      ADD_FAILURE() << "no exception";
    } catch (const E& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  FrameGraph g;
};

TEST_F(FrameGraphStatus, OkHasEmptyMessage) {
  const LookupResult r = g.tryLookup("ct", "pointer_tip");
  EXPECT_EQ(r.status, LookupStatus::Ok);
  EXPECT_TRUE(r.message.empty());
  EXPECT_EQ(r.stamp, Stamp(101.0));
}

TEST_F(FrameGraphStatus, UnknownFrame) {
  const LookupResult r = g.tryLookup("ct", "nope");
  EXPECT_EQ(r.status, LookupStatus::UnknownFrame);
  EXPECT_NE(r.message.find("'nope'"), std::string::npos);
  expectThrows<UnknownFrameError>("nope", "ct", 0.0, "nope");
}

TEST_F(FrameGraphStatus, NotConnected) {
  const LookupResult r = g.tryLookup("island", "pointer_tip");
  EXPECT_EQ(r.status, LookupStatus::NotConnected);
  EXPECT_NE(r.message.find("island"), std::string::npos);
  expectThrows<NotConnectedError>("ct", "island", 0.0, "island");
}

TEST_F(FrameGraphStatus, StaleLatestAgainstGraphClock) {
  g.setCurrentTime(101.1);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip").status, LookupStatus::Ok);  // age 0.1 <= 0.2
  g.setCurrentTime(101.5);
  const LookupResult r = g.tryLookup("ct", "pointer_tip");
  ASSERT_EQ(r.status, LookupStatus::Stale);
  EXPECT_NEAR(r.age, 0.5, 1e-9);
  EXPECT_DOUBLE_EQ(r.max_age, 0.2);
  EXPECT_EQ(g.frameName(r.offending_parent), "tracker");
  EXPECT_NE(r.message.find("STALE"), std::string::npos);
  expectThrows<StaleDataError>("ct", "pointer_tip", 0.0, "max_age");
  // Fresh data for both bodies makes it valid again.
  g.addTrackedSample("pointer", 101.5, Mat3::Identity(), Vec3::Zero());
  g.addTrackedSample("patient_ref", 101.5, Mat3::Identity(), Vec3::Zero());
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip").status, LookupStatus::Ok);
  // listFrames agrees.
  for (const FrameInfo& f : g.listFrames()) {
    if (f.name == "pointer") {
      EXPECT_EQ(f.kind, EdgeKind::Tracked);
      EXPECT_EQ(f.parent, "tracker");
      EXPECT_TRUE(f.valid());
    }
  }
}

TEST_F(FrameGraphStatus, StaleOneBodyOnly) {
  // Only the patient reference keeps reporting: the pointer edge goes stale and is named.
  for (int k = 1; k <= 50; ++k) g.addTrackedSample("patient_ref", 101.0 + 0.01 * k, Mat3::Identity(), Vec3::Zero());
  const LookupResult r = g.tryLookup("ct", "pointer_tip");
  ASSERT_EQ(r.status, LookupStatus::Stale);
  EXPECT_EQ(g.frameName(r.offending_child), "pointer");
  EXPECT_NEAR(r.age, 0.5, 1e-9);
  bool seen = false;
  for (const FrameInfo& f : g.listFrames()) {
    if (f.name == "pointer") {
      seen = true;
      EXPECT_FALSE(f.valid());
      EXPECT_NEAR(f.age, 0.5, 1e-9);
    }
  }
  EXPECT_TRUE(seen);
}

TEST_F(FrameGraphStatus, StaleExplicitTimeFarAfterNewest) {
  const LookupResult r = g.tryLookup("ct", "pointer_tip", 102.0);
  ASSERT_EQ(r.status, LookupStatus::Stale);
  EXPECT_NEAR(r.age, 1.0, 1e-9);
}

TEST_F(FrameGraphStatus, Extrapolation) {
  LookupResult r = g.tryLookup("ct", "pointer_tip", 101.05);  // after newest, within max_age
  ASSERT_EQ(r.status, LookupStatus::Extrapolation);
  EXPECT_EQ(r.requested_time, Stamp(101.05));
  EXPECT_EQ(r.available_begin, Stamp(100.0));
  EXPECT_EQ(r.available_end, Stamp(101.0));
  r = g.tryLookup("ct", "pointer_tip", 99.0);  // before oldest
  ASSERT_EQ(r.status, LookupStatus::Extrapolation);
  EXPECT_NE(r.message.find("extrapolate"), std::string::npos);
  expectThrows<ExtrapolationError>("ct", "pointer_tip", 99.5, "outside the buffered range");
}

TEST_F(FrameGraphStatus, Gap) {
  TrackedEdgeConfig cfg;
  cfg.rules.max_interpolation_gap = 0.5;
  cfg.rules.max_age = 5.0;
  g.setTracked("tracker", "probe", cfg);
  g.addTrackedSample("probe", 100.0, Mat3::Identity(), Vec3::Zero());
  g.addTrackedSample("probe", 101.0, Mat3::Identity(), Vec3::Zero());
  const LookupResult r = g.tryLookup("tracker", "probe", 100.5);
  ASSERT_EQ(r.status, LookupStatus::Gap);
  EXPECT_EQ(r.available_begin, Stamp(100.0));
  EXPECT_EQ(r.available_end, Stamp(101.0));
  expectThrows<ExtrapolationError>("tracker", "probe", 100.5, "gap");
}

TEST_F(FrameGraphStatus, MissingAfterLostReportUntilFreshData) {
  g.markMissing("pointer", 101.01);
  LookupResult r = g.tryLookup("ct", "pointer_tip");
  ASSERT_EQ(r.status, LookupStatus::Missing);
  EXPECT_EQ(g.frameName(r.offending_child), "pointer");
  expectThrows<MissingDataError>("ct", "pointer_tip", 0.0, "pointer");
  // Earlier data is still usable.
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip", 100.5).status, LookupStatus::Ok);
  // Interpolating into the lost interval is refused.
  g.addTrackedSample("patient_ref", 101.02, Mat3::Identity(), Vec3::Zero());
  g.addTrackedSample("pointer", 101.02, Mat3::Identity(), Vec3::Zero());
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip", 101.015).status, LookupStatus::Missing);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip").status, LookupStatus::Ok);
}

TEST_F(FrameGraphStatus, NanPoseMarksMissingAndThrows) {
  const Vec3 nan_t(std::nan(""), 0, 0);
  try {
    g.addTrackedSample("pointer", 101.01, Mat3::Identity(), nan_t);
    ADD_FAILURE() << "no exception";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("pointer"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("translation"), std::string::npos);
  }
  g.addTrackedSample("patient_ref", 101.01, Mat3::Identity(), Vec3::Zero());
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip").status, LookupStatus::Missing);
}

TEST_F(FrameGraphStatus, NoSamplesIsNoData) {
  // NO_DATA (was MISSING "no sample yet"): one status vocabulary with the messages' STATUS_NO_DATA.
  g.setTracked("tracker", "us_probe");
  const LookupResult r = g.tryLookup("ct", "us_probe");
  ASSERT_EQ(r.status, LookupStatus::NoData);
  EXPECT_NE(r.message.find("no sample"), std::string::npos);
}

TEST_F(FrameGraphStatus, InvalidArguments) {
  EXPECT_EQ(g.tryLookup("", "ct").status, LookupStatus::InvalidArgument);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip", 0.0, Vec3(std::nan(""), 0, 0)).status, LookupStatus::InvalidArgument);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip", 0.0, Vec3::Zero(), 1.5).status, LookupStatus::InvalidArgument);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip", std::nan("")).status, LookupStatus::InvalidArgument);
  EXPECT_THROW(g.lookup("ct", "pointer_tip", 0.0, Vec3::Zero(), -0.5), InvalidInputError);
}

TEST_F(FrameGraphStatus, BadTrackerInputIsTypedAndNamed) {
  Mat3 bad = Mat3::Identity();
  bad(0, 0) = 2.0;
  EXPECT_THROW(g.addTrackedSample("pointer", 101.5, bad, Vec3::Zero()), InvalidInputError);
  Mat6 not_psd = Mat6::Identity();
  not_psd(0, 0) = -1.0;
  try {
    g.addTrackedSample("pointer", 101.5, Mat3::Identity(), Vec3::Zero(), not_psd);
    ADD_FAILURE();
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("pointer"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("covariance"), std::string::npos) << e.what();
  }
  EXPECT_THROW(g.addTrackedSample("nope", 101.5, Mat3::Identity(), Vec3::Zero()), UnknownFrameError);
  EXPECT_THROW(g.addTrackedSample("ct", 101.5, Mat3::Identity(), Vec3::Zero()), TreeStructureError);
  EXPECT_THROW(g.addTrackedSample("pointer", 101.5, Quat(0.5, 0.5, 0.5, 0.6), Vec3::Zero()), InvalidInputError);
  EXPECT_THROW(g.addStatic(StaticEdge::measured("a", "", Mat3::Identity(), Vec3::Zero())), InvalidInputError);
  // The edge is unchanged by refused samples.
  EXPECT_EQ(g.trackedSamples("pointer").size(), 101u);
}

}  // namespace
}  // namespace surgnav
