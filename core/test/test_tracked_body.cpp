// Tracker-input rules (tracked_body.h): what each driver message becomes, and the body's counters.
#include <gtest/gtest.h>

#include <cmath>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_graph.h"
#include "surgnav/core/tracked_body.h"

using namespace surgnav;

namespace {

const char* kScene = R"(
frames: [tracker]
tracked_bodies:
  - frame: pointer
    parent: tracker
    topic: /ndi/pointer
    max_age: 0.2
    error_model:
      type: markers
      markers: [[0, 0, 0], [0, 0, 0.05], [0, 0.025, 0.1], [0, -0.025, 0.135]]
      fle_rms: 0.00025
  - frame: probe
    parent: tracker
    topic: /probe
    message_type: PoseWithCovarianceStamped
    unit_scale: 0.001
    error_model: {type: message}
)";

struct Fixture {
  Fixture() : scene(parseSceneConfig(kScene, "scene")), graph(buildFrameGraph(scene, true)),
              pointer(*scene.findTrackedBody("pointer")), probe(*scene.findTrackedBody("probe")) {
    graph->setCurrentTime(100.0);
  }
  TrackerMessage message(double stamp, const Vec3& p = Vec3(0.1, 0.0, -1.2)) {
    TrackerMessage m;
    m.frame_id = &frame_id;
    m.stamp = stamp;
    m.receive_time = graph->now();
    m.position = p;
    m.q_xyzw = Eigen::Vector4d(0, 0, 0, 1);
    return m;
  }
  SceneConfig scene;
  std::unique_ptr<FrameGraph> graph;
  TrackedBody pointer, probe;
  std::string frame_id = "tracker";
};

}  // namespace

TEST(TrackedBody, AcceptedSampleCarriesTheMarkerModelCovariance) {
  Fixture f;
  RigidPose T;
  ASSERT_EQ(f.pointer.ingest(*f.graph, f.message(100.0), &T), SampleOutcome::Accepted);
  EXPECT_NEAR((T.t - Vec3(0.1, 0.0, -1.2)).norm(), 0.0, 1e-15);
  const LookupResult r = f.graph->lookup("tracker", "pointer");
  const BodyErrorModel model = markerBodyErrorModel(f.scene.tracked_bodies[0].error_model.markers, 0.00025);
  EXPECT_LT((r.T_target_source.covariance() - model.covariance).norm(), 1e-12 * model.covariance.norm());
  EXPECT_EQ(f.pointer.health().accepted, 1u);
}

TEST(TrackedBody, TheMarkerCovarianceTurnsWithTheBody) {
  // An isotropic FLE does not care how the tool is held: the same tool turned by R has, in the tracker frame, the
  // covariance of the unturned one turned by R, C(R) = B C(I) B^T with B = diag(R, R) (message convention
  // [dt; dtheta], parent frame). A model left in the body frame (not rotated) or rotated the wrong way fails this
  // at any R but the identity; the pointer's markers are anisotropic, so C(I) is not rotation invariant.
  Fixture f;
  ASSERT_EQ(f.pointer.ingest(*f.graph, f.message(100.0)), SampleOutcome::Accepted);
  const Mat6 C_identity = f.graph->lookup("tracker", "pointer").T_target_source.messageCovariance();
  const Eigen::Quaterniond q(matrixFromRpy(0.7, -0.4, 1.9));
  TrackerMessage m = f.message(100.01);
  m.q_xyzw = Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
  ASSERT_EQ(f.pointer.ingest(*f.graph, m), SampleOutcome::Accepted);
  const Mat6 C_turned = f.graph->lookup("tracker", "pointer").T_target_source.messageCovariance();
  Mat6 B = Mat6::Zero();
  B.topLeftCorner<3, 3>() = B.bottomRightCorner<3, 3>() = q.toRotationMatrix();
  const Mat6 expected = B * C_identity * B.transpose();
  EXPECT_LT((C_turned - expected).norm(), 1e-9 * expected.norm()) << "turned:\n" << C_turned << "\nexpected:\n" << expected;
  EXPECT_GT((C_turned - C_identity).norm(), 0.1 * C_identity.norm());  // the test can tell the two apart
}

TEST(TrackedBody, FrameIdRules) {
  Fixture f;
  f.frame_id = "";  // older bridges: empty frame_id
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.0)), SampleOutcome::Accepted);
  f.frame_id = "/tracker";  // polaris-style: a leading slash
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.01)), SampleOutcome::Accepted);
  EXPECT_EQ(f.pointer.health().frame_id_substituted, 2u);
  f.frame_id = "camera";
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.02)), SampleOutcome::RejectedFrameId);
  EXPECT_NE(f.pointer.health().last_rejection.find("'camera'"), std::string::npos);
  f.frame_id = "//tracker";
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.03)), SampleOutcome::RejectedFrameId);
}

TEST(TrackedBody, StampZeroAndNanAreLostNotRejected) {
  Fixture f;
  ASSERT_EQ(f.pointer.ingest(*f.graph, f.message(100.0)), SampleOutcome::Accepted);
  // cisst/CRTK: stamp 0 = not visible. MISSING from the receive time.
  f.graph->setCurrentTime(100.05);
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(0.0)), SampleOutcome::Lost);
  LookupResult r = f.graph->tryLookup("tracker", "pointer");
  EXPECT_EQ(r.status, LookupStatus::Missing) << r.message;
  // Recovery with a fresh sample.
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.06)), SampleOutcome::Accepted);
  EXPECT_TRUE(f.graph->tryLookup("tracker", "pointer").ok());
  // polaris-style: NaN pose.
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.07, Vec3(std::nan(""), 0, 0))), SampleOutcome::Lost);
  EXPECT_EQ(f.graph->tryLookup("tracker", "pointer").status, LookupStatus::Missing);
  const BodyHealth h = f.pointer.health();
  EXPECT_EQ(h.lost, 2u);
  EXPECT_EQ(h.rejected_other + h.rejected_frame_id + h.rejected_quaternion + h.rejected_covariance, 0u);
}

TEST(TrackedBody, MillimetresInAMetreSceneAreRefusedNamingMillimetres) {
  Fixture f;
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(100.0, Vec3(100.0, 20.0, -1200.0))), SampleOutcome::RejectedDistance);
  const BodyHealth h = f.pointer.health();
  EXPECT_EQ(h.rejected_distance, 1u);
  EXPECT_NE(h.last_rejection.find("millimetres"), std::string::npos) << h.last_rejection;
  EXPECT_NE(h.last_rejection.find("max_distance 10"), std::string::npos) << h.last_rejection;
  EXPECT_EQ(f.graph->tryLookup("tracker", "pointer").status, LookupStatus::NoData);
}

TEST(TrackedBody, BadQuaternionIsRejected) {
  Fixture f;
  TrackerMessage m = f.message(100.0);
  m.q_xyzw = Eigen::Vector4d(0, 0, 0, 0);
  EXPECT_EQ(f.pointer.ingest(*f.graph, m), SampleOutcome::RejectedQuaternion);
  m.q_xyzw = Eigen::Vector4d(0, 0, 0, 1.005);  // within 1e-2: normalised
  EXPECT_EQ(f.pointer.ingest(*f.graph, m), SampleOutcome::Accepted);
}

TEST(TrackedBody, MessageCovarianceRulesAndUnitScale) {
  Fixture f;
  double cov[36] = {0};
  TrackerMessage m = f.message(100.0, Vec3(100.0, 20.0, -1200.0));  // mm: unit_scale 0.001
  m.covariance = cov;
  EXPECT_EQ(f.probe.ingest(*f.graph, m), SampleOutcome::RejectedCovariance);  // all zero: no uncertainty given
  EXPECT_NE(f.probe.health().last_rejection.find("all zero"), std::string::npos);
  cov[0] = -1.0;
  EXPECT_EQ(f.probe.ingest(*f.graph, m), SampleOutcome::RejectedCovariance);  // ROS "unknown"
  for (int i = 0; i < 6; ++i) cov[7 * i] = i < 3 ? 0.25 : 1e-6;  // mm^2 and rad^2
  cov[1] = std::nan("");
  EXPECT_EQ(f.probe.ingest(*f.graph, m), SampleOutcome::RejectedCovariance);
  EXPECT_NE(f.probe.health().last_rejection.find("non-finite"), std::string::npos);
  cov[1] = 0.0;
  cov[2] = 5.0;  // not symmetric
  EXPECT_EQ(f.probe.ingest(*f.graph, m), SampleOutcome::RejectedCovariance);
  cov[2] = 0.0;
  ASSERT_EQ(f.probe.ingest(*f.graph, m), SampleOutcome::Accepted);
  const LookupResult r = f.graph->lookup("tracker", "probe");
  EXPECT_NEAR(r.T_target_source.translation().z(), -1.2, 1e-12);  // metres
  EXPECT_NEAR(r.T_target_source.messageCovariance()(0, 0), 0.25e-6, 1e-18);  // mm^2 -> m^2
  EXPECT_NEAR(r.T_target_source.messageCovariance()(3, 3), 1e-6, 1e-18);     // rad^2 unchanged
  EXPECT_EQ(f.probe.health().rejected_covariance, 4u);
}

TEST(TrackedBody, OutOfOrderAndFutureStampsAreRejectedAndCounted) {
  Fixture f;
  ASSERT_EQ(f.pointer.ingest(*f.graph, f.message(100.0)), SampleOutcome::Accepted);
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(99.9)), SampleOutcome::RejectedOutOfOrder);
  EXPECT_EQ(f.pointer.ingest(*f.graph, f.message(107.0)), SampleOutcome::RejectedFuture);
  const BodyHealth h = f.pointer.health();
  EXPECT_EQ(h.rejected_out_of_order, 1u);
  EXPECT_EQ(h.rejected_future, 1u);
  EXPECT_NE(h.last_rejection.find("ahead of the clock"), std::string::npos) << h.last_rejection;
  EXPECT_EQ(h.received, 3u);
}

TEST(TrackedBody, FitErrorRaisesTheFle) {
  // FLE = max(fle_rms, sqrt(N/(N-2)) fit_error), N = 4 markers: the covariance scales with FLE^2.
  Fixture f;
  const Mat3 R = expSO3(Vec3(0.2, -0.1, 0.4));
  const Mat6 base = *f.pointer.modelCovariance(R);
  f.pointer.setFitError(0.0001);  // sqrt(2) * 0.1 mm < 0.25 mm: no change
  EXPECT_LT((*f.pointer.modelCovariance(R) - base).norm(), 1e-12 * base.norm());
  f.pointer.setFitError(0.0005);  // sqrt(2) * 0.5 mm = 0.707 mm
  const double fle = std::sqrt(2.0) * 0.0005;
  const double factor = (fle / 0.00025) * (fle / 0.00025);
  EXPECT_LT((*f.pointer.modelCovariance(R) - factor * base).norm(), 1e-12 * factor * base.norm());
  EXPECT_NEAR(f.pointer.health().fle_used, fle, 1e-15);
  f.pointer.setFitError(std::nan(""));  // ignored
  EXPECT_NEAR(f.pointer.health().fit_error, 0.0005, 0.0);
}

TEST(TrackedBody, RateFromAcceptedStamps) {
  Fixture f;
  for (int k = 0; k < 30; ++k) f.pointer.ingest(*f.graph, f.message(100.0 + 0.01 * k));
  EXPECT_NEAR(f.pointer.health().rate, 100.0, 1e-6);
}
