// Frame graph clock rules: a time jump is decided by the clock going backwards, never by one body's sample; a
// lagging body goes STALE without clearing the others; future stamps are refused against the clock; a lost
// report older than the newest sample still marks the body lost.
#include <gtest/gtest.h>

#include <cmath>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace {

TEST(FrameGraph, TimeJumpBackwardsClearsTrackedBuffersKeepsStatic) {
  // A time jump is the clock going back (setCurrentTime: ROS time under a restarting bag), never one body's
  // sample: a lagging or wrongly stamped body must not clear the others.
  FrameGraph g;
  g.setTracked("tracker", "a");
  g.setTracked("tracker", "b");
  g.addStatic(StaticEdge::measured("a", "tip", Mat3::Identity(), Vec3(0, 0, 0.1)));
  for (int k = 0; k < 100; ++k) {
    g.addTrackedSample("a", 50.0 + 0.01 * k, Mat3::Identity(), Vec3::Zero());
    g.addTrackedSample("b", 50.0 + 0.01 * k, Mat3::Identity(), Vec3::Zero());
  }
  EXPECT_EQ(g.timeJumps(), 0u);
  // One body's sample 40 s in the past: dropped as out of order, nothing cleared.
  EXPECT_EQ(g.addTrackedSample("a", 10.0, Mat3::Identity(), Vec3(1, 0, 0)), InsertResult::DroppedOutOfOrder);
  EXPECT_EQ(g.timeJumps(), 0u);
  EXPECT_EQ(g.trackedSamples("a").size(), 100u);
  EXPECT_EQ(g.trackedSamples("b").size(), 100u);
  // The clock restarts 40 s earlier (a bag restart): every tracked buffer is cleared.
  EXPECT_EQ(g.setCurrentTime(10.0), InsertResult::TimeJumpCleared);
  EXPECT_EQ(g.timeJumps(), 1u);
  EXPECT_EQ(g.now(), Stamp(10.0));
  EXPECT_EQ(g.trackedSamples("a").size(), 0u);
  EXPECT_EQ(g.trackedSamples("b").size(), 0u);
  EXPECT_EQ(g.tryLookup("b", "tip").status, LookupStatus::NoData);
  EXPECT_EQ(g.addTrackedSample("a", 10.0, Mat3::Identity(), Vec3(1, 0, 0)), InsertResult::Inserted);
  LookupResult r = g.tryLookup("a", "tip");
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_NEAR(r.T_target_source.translation().z(), 0.1, 1e-15);  // the static edge survived
  EXPECT_EQ(g.staticEdges().size(), 1u);
  // Normal operation continues; a second jump via the clock counts again.
  EXPECT_EQ(g.addTrackedSample("b", 10.0, Mat3::Identity(), Vec3::Zero()), InsertResult::Inserted);
  EXPECT_EQ(g.setCurrentTime(10.5), InsertResult::Inserted);
  EXPECT_EQ(g.setCurrentTime(2.0), InsertResult::TimeJumpCleared);
  EXPECT_EQ(g.timeJumps(), 2u);
  EXPECT_EQ(g.trackedSamples("a").size(), 0u);
}

TEST(FrameGraph, LaggingBodyDoesNotClearOthersAndGoesStale) {
  // With the clock driven from outside (the node: ROS time), a body whose stamps lag by seconds keeps its own
  // samples and is STALE; the others stay valid.
  FrameGraphConfig config;
  config.external_clock = true;
  FrameGraph g(config);
  TrackedEdgeConfig edge;
  edge.rules.max_age = 0.1;
  edge.default_covariance = Mat6::Identity() * 1e-8;
  g.setTracked("tracker", "a", edge);
  g.setTracked("tracker", "b", edge);
  g.setCurrentTime(100.0);
  g.addTrackedSample("a", 100.0, Mat3::Identity(), Vec3::Zero());
  EXPECT_EQ(g.addTrackedSample("b", 95.0, Mat3::Identity(), Vec3::Zero()), InsertResult::Inserted);
  EXPECT_EQ(g.timeJumps(), 0u);
  EXPECT_EQ(g.tryLookup("tracker", "a").status, LookupStatus::Ok);
  const LookupResult r = g.tryLookup("tracker", "b");
  EXPECT_EQ(r.status, LookupStatus::Stale);
  EXPECT_NEAR(r.age, 5.0, 1e-9);
  EXPECT_EQ(r.stamp, Stamp(100.0));  // a failure carries the time it was judged at
}

TEST(FrameGraph, FutureStampsAreRefusedAgainstAnExternalClock) {
  FrameGraphConfig config;
  config.external_clock = true;
  config.future_tolerance = 0.5;
  FrameGraph g(config);
  TrackedEdgeConfig edge;
  edge.default_covariance = Mat6::Identity() * 1e-8;
  g.setTracked("tracker", "a", edge);
  g.setTracked("tracker", "b", edge);
  // Before the clock runs (now 0, sim time before the first /clock) nothing can be judged: accepted.
  EXPECT_EQ(g.addTrackedSample("a", 1e6, Mat3::Identity(), Vec3::Zero()), InsertResult::Inserted);
  EXPECT_EQ(g.now(), Stamp(0.0));  // samples do not move an external clock
  g.setCurrentTime(2e6);
  g.addTrackedSample("a", 2e6, Mat3::Identity(), Vec3::Zero());
  EXPECT_EQ(g.addTrackedSample("b", 2e6 + 0.4, Mat3::Identity(), Vec3::Zero()), InsertResult::Inserted);
  EXPECT_EQ(g.addTrackedSample("b", 2e6 + 5.0, Mat3::Identity(), Vec3::Zero()), InsertResult::RejectedFuture);
  EXPECT_EQ(g.trackedEdges().back().rejected_future, 1u);
  EXPECT_EQ(g.trackedSamples("b").size(), 1u);
  // The wrongly stamped body moved nothing: the other body is still fresh.
  EXPECT_EQ(g.tryLookup("tracker", "a").status, LookupStatus::Ok);
  // A lost report is never refused: it is placed at the clock.
  EXPECT_EQ(g.markMissing("b", 2e6 + 50.0), InsertResult::Inserted);
  EXPECT_EQ(g.tryLookup("tracker", "b").status, LookupStatus::Missing);
}

TEST(FrameGraph, LostReportOlderThanTheNewestSampleStillMarksTheBodyLost) {
  // A receive-time stamp behind the driver's stamps (stamp 0 reports use the receive time): the body is lost.
  FrameGraph g;
  TrackedEdgeConfig edge;
  edge.default_covariance = Mat6::Identity() * 1e-8;
  g.setTracked("tracker", "a", edge);
  g.addTrackedSample("a", 10.0, Mat3::Identity(), Vec3::Zero());
  g.markMissing("a", 9.99);
  EXPECT_EQ(g.tryLookup("tracker", "a").status, LookupStatus::Missing);
  EXPECT_EQ(g.tryLookup("tracker", "a", 10.0).status, LookupStatus::Ok);  // the history before it is kept
}

}  // namespace
}  // namespace surgnav
