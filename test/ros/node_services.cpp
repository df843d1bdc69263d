// rostest node_services.test: every service of the surgnav node, success paths with known answers computed
// by the core inside the test, and every error path (after each the node still answers a good lookup).
#include <sys/stat.h>

#include <cstdio>
#include <map>
#include <random>

#include <std_srvs/Trigger.h>

#include "rostest_helpers.h"
#include "surgnav/CalibratePivot.h"
#include "surgnav/CollectPoint.h"
#include "surgnav/ListFrames.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/SetTransform.h"
#include "surgnav/core/calibration_file.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/registration.h"

using namespace surgnav_test;
using surgnav::UncertainTransform;

namespace {

const std::string kNs = "/surgnav/";

bool fileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

template <class Srv>
Srv call(const std::string& name, Srv srv) {
  EXPECT_TRUE(ros::service::call(kNs + name, srv)) << "service call " << name << " failed at the transport level";
  return srv;
}

surgnav::LookupPose::Response lookup(const std::string& target, const std::string& source,
                                     const Vec3& q = Vec3::Zero(), double confidence = 0.0) {
  surgnav::LookupPose srv;
  srv.request.target_frame = target;
  srv.request.source_frame = source;
  srv.request.point = surgnav::ros_conv::toPointMsg(q);
  srv.request.confidence = confidence;
  return call("lookup", srv).response;
}

/// The node still answers: a good static lookup succeeds and equals the scene's edge.
void expectAlive() {
  const surgnav::SceneConfig scene = loadTestScene();
  const surgnav::LookupPose::Response res = lookup("patient_ref", "ct");
  ASSERT_TRUE(res.success) << "the node no longer answers a good lookup: " << res.message;
  const UncertainTransform T = sceneEdge(scene, "ct");
  expectTransformNear(res.transform.transform, T.rotation(), T.translation(), 1e-9, "alive lookup");
}

surgnav::SetTransform::Request setTransformRequest(const std::string& parent, const std::string& child,
                                                   const Mat3& R, const Vec3& t, const Mat6& cov) {
  surgnav::SetTransform::Request req;
  req.parent_frame = parent;
  req.child_frame = child;
  req.transform = surgnav::ros_conv::toTransformMsg(R, t);
  req.covariance = surgnav::ros_conv::toArray36(cov);
  return req;
}

surgnav::SetTransform::Response setTransform(const surgnav::SetTransform::Request& req) {
  surgnav::SetTransform srv;
  srv.request = req;
  return call("set_transform", srv).response;
}

Mat6 diagCov(double st, double sr) {
  Mat6 C = Mat6::Zero();
  C.diagonal() << st * st, st * st, st * st, sr * sr, sr * sr, sr * sr;
  return C;
}

std::string calibrationPath() {
  std::string path;
  EXPECT_TRUE(ros::param::get("/surgnav/calibration_file", path));
  return path;
}

// Fiducials in the moving frame (non-collinear, spread ~10 cm).
std::vector<Vec3> fiducials() {
  return {Vec3(0.0, 0.0, 0.0), Vec3(0.1, 0.0, 0.01), Vec3(0.0, 0.08, -0.01), Vec3(0.05, 0.05, 0.06),
          Vec3(-0.04, 0.03, 0.02), Vec3(0.02, -0.06, 0.04)};
}

surgnav::RegisterPoints::Request registrationRequest(const std::string& fixed, const std::string& moving,
                                                     const Mat3& R, const Vec3& t, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.2e-3);
  surgnav::RegisterPoints::Request req;
  req.fixed_frame = fixed;
  req.moving_frame = moving;
  for (const Vec3& x : fiducials()) {
    req.moving_points.push_back(surgnav::ros_conv::toPointMsg(x));
    const Vec3 y = R * x + t + Vec3(noise(rng), noise(rng), noise(rng));
    req.fixed_points.push_back(surgnav::ros_conv::toPointMsg(y));
  }
  req.targets.push_back(surgnav::ros_conv::toPointMsg(Vec3(0.03, 0.02, 0.1)));
  return req;
}

surgnav::RegistrationProblem problemOf(const surgnav::RegisterPoints::Request& req) {
  surgnav::RegistrationProblem p;
  for (const auto& m : req.fixed_points) p.fixed_points.push_back(surgnav::ros_conv::toEigen(m));
  for (const auto& m : req.moving_points) p.moving_points.push_back(surgnav::ros_conv::toEigen(m));
  for (const auto& m : req.targets) p.targets.push_back(surgnav::ros_conv::toEigen(m));
  p.weights = req.weights;
  if (req.fle_rms > 0.0) p.fle_rms = req.fle_rms;
  return p;
}

void expectRegistrationEquals(const surgnav::RegisterPoints::Response& res, const surgnav::RegistrationResult& r) {
  ASSERT_TRUE(res.success) << res.message;
  const UncertainTransform& T = r.T_fixed_moving;
  expectTransformNear(res.transform, T.rotation(), T.translation(), 1e-9, "registration");
  expectArrayNear(res.covariance, T.messageCovariance(), 1e-12, "registration covariance");
  EXPECT_NEAR(res.fre_rms, r.fre_rms, 1e-12);
  EXPECT_NEAR(res.fle_rms_used, r.fle_rms_used, 1e-12);
  ASSERT_EQ(res.residuals.size(), r.residuals.size());
  for (std::size_t i = 0; i < r.residuals.size(); ++i) EXPECT_NEAR(res.residuals[i], r.residuals[i].norm(), 1e-12);
  ASSERT_EQ(res.tre_rms.size(), r.targets.size());
  ASSERT_EQ(res.targets_in_fixed.size(), r.targets.size());
}

// Pivot poses about a fixed tip: rotations within +-30 deg about x and y, small seeded noise.
std::vector<geometry_msgs::Pose> pivotPoses(const Vec3& tip, const Vec3& pivot, int n, unsigned seed, double noise_m) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(-30.0 * M_PI / 180.0, 30.0 * M_PI / 180.0);
  std::normal_distribution<double> noise(0.0, noise_m);
  std::vector<geometry_msgs::Pose> poses;
  for (int i = 0; i < n; ++i) {
    const Mat3 R = rot(Vec3::UnitX(), angle(rng)) * rot(Vec3::UnitY(), angle(rng)) * rot(Vec3::UnitZ(), 2.0 * angle(rng));
    const Vec3 t = pivot - R * tip + Vec3(noise(rng), noise(rng), noise(rng));
    poses.push_back(surgnav::ros_conv::toPoseMsg(R, t));
  }
  return poses;
}

class NodeServices : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    for (const char* s : {"lookup", "register_points", "calibrate_pivot", "collect_point", "set_transform",
                          "list_frames", "save_calibration"}) {
      ASSERT_TRUE(ros::service::waitForService(kNs + s, ros::Duration(30.0))) << "no service " << kNs << s;
    }
  }
  void TearDown() override { expectAlive(); }
};

// ----------------------------------------------------------------------------------------------------------
// Success paths with known answers.

TEST_F(NodeServices, LookupStaticChainEqualsCore) {
  const surgnav::SceneConfig scene = loadTestScene();
  const UncertainTransform T_pr_ct = sceneEdge(scene, "ct");
  const Vec3 q(0.01, 0.02, 0.03);

  // Direct edge, confidence 0 = 0.95.
  surgnav::LookupPose::Response res = lookup("patient_ref", "ct", q, 0.0);
  expectLookupEquals(res, T_pr_ct, q, 0.95);
  EXPECT_EQ(res.status, "OK");
  EXPECT_EQ(res.transform.header.frame_id, "patient_ref");
  EXPECT_EQ(res.transform.child_frame_id, "ct");
  EXPECT_EQ(res.path, (std::vector<std::string>{"patient_ref", "ct"}));

  // Inverse direction, another confidence.
  res = lookup("ct", "patient_ref", q, 0.9);
  expectLookupEquals(res, T_pr_ct.inverse(), q, 0.9);
  EXPECT_EQ(res.path, (std::vector<std::string>{"ct", "patient_ref"}));

  // The graph itself (same scene, built with the core) gives the same answer.
  const auto graph = referenceGraph(scene);
  const surgnav::LookupResult r = graph->tryLookup("ct", "patient_ref", 0.0, q, 0.9);
  ASSERT_TRUE(r.ok()) << r.message;
  expectLookupEquals(res, r.T_target_source, q, 0.9);
}

TEST_F(NodeServices, SetTransformThenLookupThroughIt) {
  const surgnav::SceneConfig scene = loadTestScene();
  const Mat3 R = rot(Vec3(1.0, 2.0, 3.0), 0.4);
  const Vec3 t(0.01, -0.02, 0.05);
  const Mat6 cov = diagCov(0.0005, 0.003);
  surgnav::SetTransform::Response st = setTransform(setTransformRequest("ct", "lesion", R, t, cov));
  ASSERT_TRUE(st.success) << st.message;
  EXPECT_TRUE(contains(st.message, "lesion")) << st.message;

  const Vec3 q(0.002, 0.0, -0.001);
  const UncertainTransform T_ct_lesion = UncertainTransform::fromMessage(R, t, cov);
  expectLookupEquals(lookup("patient_ref", "lesion", q, 0.95), sceneEdge(scene, "ct") * T_ct_lesion, q, 0.95);

  // Replace it, now with explicit worst-case bounds: the worst case follows the bounds.
  const Mat3 R2 = rot(Vec3(0.0, 1.0, 0.0), -0.2);
  const Vec3 t2(0.02, 0.0, 0.04);
  surgnav::SetTransform::Request req = setTransformRequest("ct", "lesion", R2, t2, cov);
  const surgnav::Vec6 bounds = (surgnav::Vec6() << 0.002, 0.002, 0.003, 0.01, 0.01, 0.02).finished();
  for (int i = 0; i < 6; ++i) req.bounds[i] = bounds[i];
  st = setTransform(req);
  ASSERT_TRUE(st.success) << st.message;
  EXPECT_TRUE(contains(st.message, "replaced")) << st.message;
  const UncertainTransform T2 = UncertainTransform::fromMessage(R2, t2, cov, bounds);
  expectLookupEquals(lookup("patient_ref", "lesion", q, 0.95), sceneEdge(scene, "ct") * T2, q, 0.95);

  // A near-unit quaternion (|q| - 1 = 5e-4 <= 1e-3, SetTransform.srv) is normalised, not refused.
  req = setTransformRequest("ct", "lesion2", R, t, cov);
  req.transform.rotation.x *= 1.0005;
  req.transform.rotation.y *= 1.0005;
  req.transform.rotation.z *= 1.0005;
  req.transform.rotation.w *= 1.0005;
  st = setTransform(req);
  ASSERT_TRUE(st.success) << st.message;
  expectLookupEquals(lookup("ct", "lesion2", q, 0.95), T_ct_lesion, q, 0.95);
}

TEST_F(NodeServices, RegisterPointsKnownAnswerAndStore) {
  const std::string path = calibrationPath();
  const Mat3 R = rot(Vec3(0.3, -1.0, 0.5), 0.7);
  const Vec3 t(0.12, -0.03, 0.25);

  // Without store: the answer equals the core's registration; nothing is created.
  surgnav::RegisterPoints srv;
  srv.request = registrationRequest("patient_ref", "mri", R, t, 7);
  srv.request.fle_rms = 0.0003;
  surgnav::RegistrationResult expected = surgnav::registerPoints(problemOf(srv.request));
  surgnav::RegisterPoints::Response res = call("register_points", srv).response;
  expectRegistrationEquals(res, expected);
  EXPECT_FALSE(res.stored);
  EXPECT_NEAR((expected.T_fixed_moving.translation() - t).norm(), 0.0, 1e-3);  // sanity: close to the truth
  EXPECT_FALSE(lookup("patient_ref", "mri").success) << "a registration without store created the edge";

  // FLE estimated from the FRE (fle_rms = 0).
  srv.request.fle_rms = 0.0;
  expected = surgnav::registerPoints(problemOf(srv.request));
  res = call("register_points", srv).response;
  expectRegistrationEquals(res, expected);

  // With store: edge created and persisted; lookup uses it.
  srv.request.store = true;
  res = call("register_points", srv).response;
  expectRegistrationEquals(res, expected);
  EXPECT_TRUE(res.stored) << res.message;
  EXPECT_TRUE(contains(res.message, "created")) << res.message;
  expectLookupEquals(lookup("patient_ref", "mri"), UncertainTransform::fromMessage(
      expected.T_fixed_moving.rotation(), expected.T_fixed_moving.translation(), expected.T_fixed_moving.messageCovariance()),
      Vec3::Zero(), 0.95);
  ASSERT_TRUE(fileExists(path)) << path;

  // A second registration replaces the edge (and the persisted entry).
  srv.request = registrationRequest("patient_ref", "mri", rot(Vec3::UnitZ(), 0.3), Vec3(0.0, 0.1, 0.2), 11);
  srv.request.fle_rms = 0.00025;
  srv.request.store = true;
  expected = surgnav::registerPoints(problemOf(srv.request));
  res = call("register_points", srv).response;
  expectRegistrationEquals(res, expected);
  EXPECT_TRUE(res.stored);
  EXPECT_TRUE(contains(res.message, "replaced")) << res.message;
  const UncertainTransform stored = UncertainTransform::fromMessage(
      expected.T_fixed_moving.rotation(), expected.T_fixed_moving.translation(), expected.T_fixed_moving.messageCovariance());
  const Vec3 q(0.01, 0.01, 0.01);
  expectLookupEquals(lookup("patient_ref", "mri", q, 0.95), stored, q, 0.95);

  const surgnav::CalibrationData file = surgnav::loadCalibrationFile(path);
  const surgnav::StaticEdge* e = file.find("mri");
  ASSERT_NE(e, nullptr) << "registration not in " << path;
  EXPECT_EQ(e->parent, "patient_ref");
  EXPECT_EQ(e->provenance.method, "paired_point");
  EXPECT_EQ(e->provenance.samples, 6);
  EXPECT_NEAR(e->provenance.residual, expected.fre_rms, 1e-12);
  EXPECT_NEAR((e->translation - expected.T_fixed_moving.translation()).norm(), 0.0, 1e-9);
  EXPECT_NEAR((e->rotation - expected.T_fixed_moving.rotation()).cwiseAbs().maxCoeff(), 0.0, 1e-9);
  EXPECT_NEAR((e->covariance - expected.T_fixed_moving.messageCovariance()).cwiseAbs().maxCoeff(), 0.0, 1e-15);
}

TEST_F(NodeServices, CalibratePivotGivenPosesKnownAnswerAndStore) {
  const Vec3 tip(0.003, -0.002, -0.15), pivot(0.1, 0.2, -1.0);
  surgnav::CalibratePivot srv;
  srv.request.tool_frame = "pointer";
  srv.request.tip_frame = "pointer_tip";
  srv.request.action = surgnav::CalibratePivot::Request::SOLVE_GIVEN;
  srv.request.poses = pivotPoses(tip, pivot, 40, 3, 0.1e-3);
  srv.request.reject_outliers = true;
  std::vector<surgnav::RigidPose> poses;
  for (const auto& p : srv.request.poses) {
    const auto T = asNodeReadsIt(p);
    poses.push_back(surgnav::RigidPose{T.R, T.t});
  }
  surgnav::PivotCalibrationOptions options;
  options.reject_outliers = true;
  const surgnav::PivotCalibrationResult r = surgnav::pivotCalibration(poses, options);

  surgnav::CalibratePivot::Response res = call("calibrate_pivot", srv).response;
  ASSERT_TRUE(res.success) << res.message;
  expectVecNear(res.tip_offset.x, res.tip_offset.y, res.tip_offset.z, r.tip_offset, 1e-9, "tip_offset");
  expectVecNear(res.pivot_point.x, res.pivot_point.y, res.pivot_point.z, r.pivot_point, 1e-9, "pivot_point");
  EXPECT_NEAR(res.residual_rms, r.residual_rms, 1e-12);
  expectArrayNear(res.tip_covariance, r.tip_covariance, 1e-15, "tip_covariance");
  EXPECT_EQ(int(res.poses_used), r.poses_used);
  EXPECT_EQ(int(res.poses_rejected), r.poses_rejected);
  EXPECT_NEAR(res.angular_spread, r.angular_spread, 1e-9);
  EXPECT_NEAR(res.condition_number, r.condition_number, 1e-9 * r.condition_number);
  EXPECT_FALSE(res.stored);
  EXPECT_NEAR((r.tip_offset - tip).norm(), 0.0, 0.5e-3);  // sanity: close to the truth

  // With store: pointer -> pointer_tip replaced by the calibration and persisted.
  srv.request.store = true;
  res = call("calibrate_pivot", srv).response;
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_TRUE(res.stored) << res.message;
  const UncertainTransform tipT = surgnav::tipTransform(r);
  const UncertainTransform expected =
      UncertainTransform::fromMessage(tipT.rotation(), tipT.translation(), tipT.messageCovariance());
  expectLookupEquals(lookup("pointer", "pointer_tip"), expected, Vec3::Zero(), 0.95);
  const surgnav::CalibrationData file = surgnav::loadCalibrationFile(calibrationPath());
  const surgnav::StaticEdge* e = file.find("pointer_tip");
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->parent, "pointer");
  EXPECT_EQ(e->provenance.method, "pivot");
  EXPECT_EQ(e->provenance.samples, r.poses_used);
  EXPECT_NEAR((e->translation - r.tip_offset).norm(), 0.0, 1e-12);
}

TEST_F(NodeServices, ListFramesContents) {
  surgnav::ListFrames srv;
  const surgnav::ListFrames::Response res = call("list_frames", srv).response;
  ASSERT_TRUE(res.success) << res.message;
  std::map<std::string, surgnav::FrameStatus> by_name;
  std::map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < res.frames.size(); ++i) {
    by_name[res.frames[i].name] = res.frames[i];
    index[res.frames[i].name] = i;
  }
  for (const char* f : {"tracker", "patient_ref", "pointer", "pointer_tip", "ct"}) {
    ASSERT_TRUE(by_name.count(f)) << "list_frames lacks " << f;
  }
  EXPECT_EQ(by_name["tracker"].kind, "root");
  EXPECT_EQ(by_name["tracker"].parent, "");
  EXPECT_EQ(by_name["patient_ref"].kind, "tracked");
  EXPECT_EQ(by_name["patient_ref"].parent, "tracker");
  EXPECT_EQ(by_name["patient_ref"].topic, "/test_tracker/patient_ref/pose");
  EXPECT_EQ(by_name["pointer"].topic, "/test_tracker/pointer/pose");
  // No tracker data in this test: tracked frames have no sample yet.
  EXPECT_EQ(by_name["pointer"].age, -1.0);
  EXPECT_FALSE(by_name["pointer"].valid);
  EXPECT_EQ(by_name["pointer"].status, "NO_DATA");
  EXPECT_EQ(by_name["ct"].kind, "static");
  EXPECT_EQ(by_name["ct"].parent, "patient_ref");
  EXPECT_TRUE(by_name["ct"].valid);
  EXPECT_EQ(by_name["pointer_tip"].parent, "pointer");
  // Tree order: every parent before its children.
  for (const auto& f : res.frames) {
    if (!f.parent.empty()) {
      ASSERT_TRUE(index.count(f.parent)) << f.name << ": parent " << f.parent << " not listed";
      EXPECT_LT(index[f.parent], index[f.name]) << f.name;
    }
  }
}

TEST_F(NodeServices, SaveCalibration) {
  // Store one edge so there is something to save, then save explicitly.
  ASSERT_TRUE(setTransform(setTransformRequest("ct", "saved_frame", Mat3::Identity(), Vec3(0.0, 0.0, 0.01),
                                               diagCov(0.001, 0.001))).success);
  std_srvs::Trigger srv;
  const std_srvs::Trigger::Response res = call("save_calibration", srv).response;
  ASSERT_TRUE(res.success) << res.message;
  const std::string path = calibrationPath();
  EXPECT_TRUE(contains(res.message, path)) << res.message;
  ASSERT_TRUE(fileExists(path));
  EXPECT_NO_THROW(surgnav::loadCalibrationFile(path));

  // set_transform with store persists it.
  surgnav::SetTransform::Request req = setTransformRequest("ct", "stored_frame", Mat3::Identity(),
                                                           Vec3(0.0, 0.01, 0.0), diagCov(0.001, 0.001));
  req.store = true;
  const surgnav::SetTransform::Response st = setTransform(req);
  ASSERT_TRUE(st.success) << st.message;
  const surgnav::CalibrationData file = surgnav::loadCalibrationFile(path);
  ASSERT_NE(file.find("stored_frame"), nullptr);
  EXPECT_EQ(file.find("stored_frame")->provenance.method, "set_transform");
  EXPECT_EQ(file.find("saved_frame"), nullptr) << "set_transform without store was persisted";
}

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

int main(int argc, char** argv) {
  ros::init(argc, argv, "node_services_test");
  testing::InitGoogleTest(&argc, argv);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int rc = RUN_ALL_TESTS();
  std::string path;
  if (ros::param::get("/surgnav/calibration_file", path) && !path.empty()) {
    std::remove(path.c_str());
    std::remove((path + ".bak").c_str());
  }
  return rc;
}
