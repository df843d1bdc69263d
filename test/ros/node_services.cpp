// rostest node_services.test: every service of the surgnav node, success paths with known answers computed
// by the core inside the test (the error paths are in node_services_errors.cpp, the fixture in node_services_fixture.h).
#include "node_services_fixture.h"

using namespace node_services_test;

namespace {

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
  if (expected.fle_rms_estimated > srv.request.fle_rms) {
    // A store never assumes a smaller FLE than the residuals show (CONVENTIONS.md section 9, plausibility).
    surgnav::RegistrationProblem p = problemOf(srv.request);
    p.fle_rms = expected.fle_rms_estimated;
    expected = surgnav::registerPoints(p);
  }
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
  EXPECT_NEAR((e->translation() - expected.T_fixed_moving.translation()).norm(), 0.0, 1e-9);
  EXPECT_NEAR((e->rotation() - expected.T_fixed_moving.rotation()).cwiseAbs().maxCoeff(), 0.0, 1e-9);
  EXPECT_NEAR((e->covariance() - expected.T_fixed_moving.messageCovariance()).cwiseAbs().maxCoeff(), 0.0, 1e-15);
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
  EXPECT_NEAR((e->translation() - r.tip_offset).norm(), 0.0, 1e-12);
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
