// The fixture and helpers of rostest node_services (node_services.cpp: success paths,
// node_services_errors.cpp: error paths), one gtest binary.
#pragma once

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

namespace node_services_test {

const std::string kNs = "/surgnav/";

inline bool fileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

template <class Srv>
inline Srv call(const std::string& name, Srv srv) {
  EXPECT_TRUE(ros::service::call(kNs + name, srv)) << "service call " << name << " failed at the transport level";
  return srv;
}

inline surgnav::LookupPose::Response lookup(const std::string& target, const std::string& source,
                                     const Vec3& q = Vec3::Zero(), double confidence = 0.0) {
  surgnav::LookupPose srv;
  srv.request.target_frame = target;
  srv.request.source_frame = source;
  srv.request.point = surgnav::ros_conv::toPointMsg(q);
  srv.request.confidence = confidence;
  return call("lookup", srv).response;
}

/// The node still answers: a good static lookup succeeds and equals the scene's edge.
inline void expectAlive() {
  const surgnav::SceneConfig scene = loadTestScene();
  const surgnav::LookupPose::Response res = lookup("patient_ref", "ct");
  ASSERT_TRUE(res.success) << "the node no longer answers a good lookup: " << res.message;
  const UncertainTransform T = sceneEdge(scene, "ct");
  expectTransformNear(res.transform.transform, T.rotation(), T.translation(), 1e-9, "alive lookup");
}

inline surgnav::SetTransform::Request setTransformRequest(const std::string& parent, const std::string& child,
                                                   const Mat3& R, const Vec3& t, const Mat6& cov) {
  surgnav::SetTransform::Request req;
  req.parent_frame = parent;
  req.child_frame = child;
  req.transform = surgnav::ros_conv::toTransformMsg(R, t);
  req.covariance = surgnav::ros_conv::toArray36(cov);
  return req;
}

inline surgnav::SetTransform::Response setTransform(const surgnav::SetTransform::Request& req) {
  surgnav::SetTransform srv;
  srv.request = req;
  return call("set_transform", srv).response;
}

inline Mat6 diagCov(double st, double sr) {
  Mat6 C = Mat6::Zero();
  C.diagonal() << st * st, st * st, st * st, sr * sr, sr * sr, sr * sr;
  return C;
}

inline std::string calibrationPath() {
  std::string path;
  EXPECT_TRUE(ros::param::get("/surgnav/calibration_file", path));
  return path;
}

// Fiducials in the moving frame (non-collinear, spread ~10 cm).
inline std::vector<Vec3> fiducials() {
  return {Vec3(0.0, 0.0, 0.0), Vec3(0.1, 0.0, 0.01), Vec3(0.0, 0.08, -0.01), Vec3(0.05, 0.05, 0.06),
          Vec3(-0.04, 0.03, 0.02), Vec3(0.02, -0.06, 0.04)};
}

inline surgnav::RegisterPoints::Request registrationRequest(const std::string& fixed, const std::string& moving,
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

inline surgnav::RegistrationProblem problemOf(const surgnav::RegisterPoints::Request& req) {
  surgnav::RegistrationProblem p;
  for (const auto& m : req.fixed_points) p.fixed_points.push_back(surgnav::ros_conv::toEigen(m));
  for (const auto& m : req.moving_points) p.moving_points.push_back(surgnav::ros_conv::toEigen(m));
  for (const auto& m : req.targets) p.targets.push_back(surgnav::ros_conv::toEigen(m));
  p.weights = req.weights;
  if (req.fle_rms > 0.0) p.fle_rms = req.fle_rms;
  return p;
}

inline void expectRegistrationEquals(const surgnav::RegisterPoints::Response& res, const surgnav::RegistrationResult& r) {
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
inline std::vector<geometry_msgs::Pose> pivotPoses(const Vec3& tip, const Vec3& pivot, int n, unsigned seed, double noise_m) {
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

}  // namespace node_services_test
