// rostest node_services.test, error paths: success = false with a message naming the frame / field / value, and
// after each the node still answers a good lookup (the fixture's TearDown).
#include "node_services_fixture.h"

using namespace node_services_test;

namespace {

// ----------------------------------------------------------------------------------------------------------
// Error paths: success = false with a message naming the frame / field / value; TearDown checks the node
// still answers.

TEST_F(NodeServices, LookupErrors) {
  surgnav::LookupPose::Response res = lookup("patient_ref", "no_such_frame");
  EXPECT_FALSE(res.success);
  EXPECT_EQ(res.status, "UNKNOWN_FRAME");
  EXPECT_TRUE(contains(res.message, "no_such_frame")) << res.message;

  res = lookup("", "ct");
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "target")) << res.message;

  res = lookup("patient_ref", "ct", Vec3(0.0, std::nan(""), 0.0));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "point")) << res.message;

  res = lookup("patient_ref", "ct", Vec3::Zero(), 1.5);
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "confidence")) << res.message;

  // A chain through a tracked body with no data.
  res = lookup("ct", "pointer_tip");
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "pointer")) << res.message;
}

TEST_F(NodeServices, RegisterPointsErrors) {
  surgnav::RegisterPoints srv;
  const auto good = registrationRequest("patient_ref", "mri_err", Mat3::Identity(), Vec3::Zero(), 5);

  srv.request = good;
  srv.request.fixed_points[1].y = std::nan("");
  auto res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "fixed_points[1]")) << res.message;

  srv.request = good;
  srv.request.moving_points.pop_back();
  res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "6 fixed") && contains(res.message, "5 moving")) << res.message;

  srv.request = good;
  for (std::size_t i = 0; i < srv.request.moving_points.size(); ++i) {
    srv.request.moving_points[i] = surgnav::ros_conv::toPointMsg(Vec3(0.01 * i, 0.02 * i, 0.0));
    srv.request.fixed_points[i] = srv.request.moving_points[i];
  }
  res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "collinear")) << res.message;

  srv.request = good;
  srv.request.fixed_frame = "";
  res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "fixed_frame")) << res.message;

  srv.request = good;
  srv.request.weights = {1.0, 1.0, -1.0, 1.0, 1.0, 1.0};
  res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "weights[2]")) << res.message;

  // Storing onto a tracked body is refused and names it.
  srv.request = good;
  srv.request.fixed_frame = "tracker";
  srv.request.moving_frame = "pointer";
  srv.request.store = true;
  res = call("register_points", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_FALSE(res.stored);
  EXPECT_TRUE(contains(res.message, "pointer")) << res.message;
}

TEST_F(NodeServices, SetTransformErrors) {
  const Mat6 cov = diagCov(0.001, 0.001);
  // A tracked body.
  auto res = setTransform(setTransformRequest("tracker", "pointer", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "pointer") && contains(res.message, "tracked")) << res.message;

  // Empty frame name.
  res = setTransform(setTransformRequest("ct", "", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "child_frame")) << res.message;

  // Unknown parent (SetTransform.srv: the parent must exist).
  res = setTransform(setTransformRequest("no_such_parent", "orphan", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "no_such_parent")) << res.message;
  // A loop: ct -> loop_a, then loop_a -> ct.
  ASSERT_TRUE(setTransform(setTransformRequest("ct", "loop_a", Mat3::Identity(), Vec3::Zero(), cov)).success);
  res = setTransform(setTransformRequest("loop_a", "ct", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "loop") || contains(res.message, "second parent")) << res.message;
  // A frame to itself.
  res = setTransform(setTransformRequest("ct", "ct", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "ct")) << res.message;
  // A second parent: ct already hangs from patient_ref.
  res = setTransform(setTransformRequest("pointer", "ct", Mat3::Identity(), Vec3::Zero(), cov));
  EXPECT_FALSE(res.success) << "ct was re-parented to pointer";
  EXPECT_TRUE(contains(res.message, "second parent") && contains(res.message, "patient_ref")) << res.message;
  // The failed calls left ct where it was (TearDown's lookup checks the value too).
  surgnav::LookupPose::Response lk = lookup("patient_ref", "ct");
  EXPECT_TRUE(lk.success) << lk.message;
  EXPECT_EQ(lk.path, (std::vector<std::string>{"patient_ref", "ct"}));

  // Asymmetric covariance.
  Mat6 asym = cov;
  asym(0, 1) = 1e-7;
  res = setTransform(setTransformRequest("ct", "bad_cov", Mat3::Identity(), Vec3::Zero(), asym));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "covariance") && contains(res.message, "symmetric")) << res.message;
  // Negative variance.
  Mat6 neg = cov;
  neg(2, 2) = -1e-6;
  res = setTransform(setTransformRequest("ct", "bad_cov", Mat3::Identity(), Vec3::Zero(), neg));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "covariance")) << res.message;
  // NaN covariance.
  Mat6 nan = cov;
  nan(4, 4) = std::nan("");
  res = setTransform(setTransformRequest("ct", "bad_cov", Mat3::Identity(), Vec3::Zero(), nan));
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "covariance")) << res.message;
  // Negative bound.
  surgnav::SetTransform::Request req = setTransformRequest("ct", "bad_bound", Mat3::Identity(), Vec3::Zero(), cov);
  req.bounds[3] = -0.1;
  res = setTransform(req);
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "bound")) << res.message;
  // Non-unit quaternion.
  req = setTransformRequest("ct", "bad_q", Mat3::Identity(), Vec3::Zero(), cov);
  req.transform.rotation.w = 2.0;
  res = setTransform(req);
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "quaternion") || contains(res.message, "rotation")) << res.message;
  // NaN translation.
  req = setTransformRequest("ct", "bad_t", Mat3::Identity(), Vec3::Zero(), cov);
  req.transform.translation.y = std::nan("");
  res = setTransform(req);
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "translation")) << res.message;
  // None of the refused frames became reachable from patient_ref.
  for (const char* f : {"bad_cov", "bad_bound", "bad_q", "bad_t"}) {
    EXPECT_FALSE(lookup("patient_ref", f).success) << f << " was created by a refused set_transform";
  }
}

TEST_F(NodeServices, CalibratePivotErrors) {
  surgnav::CalibratePivot srv;
  srv.request.tool_frame = "pointer";
  srv.request.tip_frame = "pointer_tip";

  // Static poses: degenerate.
  srv.request.action = surgnav::CalibratePivot::Request::SOLVE_GIVEN;
  srv.request.poses.assign(20, surgnav::ros_conv::toPoseMsg(rot(Vec3::UnitX(), 0.2), Vec3(0.1, 0.2, -1.0)));
  auto res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "static") || contains(res.message, "spread")) << res.message;

  // Too few poses.
  srv.request.poses = pivotPoses(Vec3(0, 0, -0.15), Vec3(0.1, 0.2, -1.0), 4, 1, 0.0);
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "poses")) << res.message;

  // NaN in a pose.
  srv.request.poses = pivotPoses(Vec3(0, 0, -0.15), Vec3(0.1, 0.2, -1.0), 20, 1, 0.0);
  srv.request.poses[3].position.x = std::nan("");
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "poses[3]")) << res.message;

  // Zero quaternion.
  srv.request.poses = pivotPoses(Vec3(0, 0, -0.15), Vec3(0.1, 0.2, -1.0), 20, 1, 0.0);
  srv.request.poses[5].orientation = geometry_msgs::Quaternion();
  srv.request.poses[5].orientation.w = 0.0;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "poses[5]")) << res.message;

  // store for a tool that is not tracked (the .srv: the tip edge hangs off a tracked tool): refused before any
  // edge changes, even with good poses.
  srv.request.poses = pivotPoses(Vec3(0, 0, -0.15), Vec3(0.1, 0.2, -1.0), 20, 3, 0.0);
  srv.request.tool_frame = "ct";
  srv.request.tip_frame = "ct_tip";
  srv.request.store = true;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_FALSE(res.stored);
  EXPECT_TRUE(contains(res.message, "'ct' is not a tracked body")) << res.message;
  srv.request.tool_frame = "pointer";
  srv.request.tip_frame = "pointer_tip";
  srv.request.store = false;

  // Unknown action.
  srv.request.poses.clear();
  srv.request.action = 7;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "unknown action 7")) << res.message;

  // STOP without START, CANCEL without START.
  srv.request.action = surgnav::CalibratePivot::Request::STOP_AND_SOLVE;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "START")) << res.message;
  srv.request.action = surgnav::CalibratePivot::Request::CANCEL;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);

  // START on an untracked frame, on an unknown frame, with an empty tool frame.
  srv.request.action = surgnav::CalibratePivot::Request::START;
  srv.request.tool_frame = "ct";
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "'ct'")) << res.message;
  srv.request.tool_frame = "no_such_tool";
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "no_such_tool")) << res.message;
  srv.request.tool_frame = "";
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "tool_frame")) << res.message;

  // START twice: the second is refused; STOP of another tool refused; CANCEL ends it.
  srv.request.tool_frame = "pointer";
  res = call("calibrate_pivot", srv).response;
  ASSERT_TRUE(res.success) << res.message;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "already running")) << res.message;
  srv.request.action = surgnav::CalibratePivot::Request::STOP_AND_SOLVE;
  srv.request.tool_frame = "patient_ref";
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "pointer")) << res.message;
  srv.request.tool_frame = "pointer";
  res = call("calibrate_pivot", srv).response;  // no poses collected (no tracker data): fails, ends collection
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "poses")) << res.message;
  srv.request.action = surgnav::CalibratePivot::Request::CANCEL;
  res = call("calibrate_pivot", srv).response;
  EXPECT_FALSE(res.success) << "collection should have ended with the failed STOP_AND_SOLVE";
}

TEST_F(NodeServices, CollectPointErrors) {
  surgnav::CollectPoint srv;
  srv.request.tip_frame = "no_such_tip";
  srv.request.reference_frame = "patient_ref";
  srv.request.duration = 0.2;
  auto res = call("collect_point", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "no_such_tip")) << res.message;

  srv.request.tip_frame = "";
  res = call("collect_point", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "tip_frame")) << res.message;

  srv.request.tip_frame = "pointer_tip";
  srv.request.duration = -1.0;
  res = call("collect_point", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "duration")) << res.message;

  // No tracker data: times out naming the frames and the problem.
  srv.request.duration = 0.2;
  srv.request.timeout = 0.5;
  res = call("collect_point", srv).response;
  EXPECT_FALSE(res.success);
  EXPECT_TRUE(contains(res.message, "pointer_tip") && contains(res.message, "patient_ref")) << res.message;
}

}  // namespace
