// Shared helpers of the surgnav rostests (test/ros/*.cpp): the test scene, a reference frame graph built with
// the core exactly as the scene describes it, and comparisons of node answers with core results.
#pragma once

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <ros/ros.h>

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/Transform.h>

#include "surgnav/LookupPose.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/scene_graph.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/ros/conversions.h"

namespace surgnav_test {

using surgnav::Mat3;
using surgnav::Mat6;
using surgnav::Vec3;

inline std::string testSceneFile() { return std::string(SURGNAV_SOURCE_DIR) + "/test/ros/test_scene.yaml"; }

inline surgnav::SceneConfig loadTestScene() { return surgnav::loadSceneConfigFile(testSceneFile()); }

/// The frame graph of a scene with fixed error models, built with the core the way the node builds it (the scene
/// -> graph builder; the clock follows the samples here).
inline std::unique_ptr<surgnav::FrameGraph> referenceGraph(const surgnav::SceneConfig& scene) {
  return surgnav::buildFrameGraph(scene, /*external_clock=*/false);
}

/// A static edge of the scene as an UncertainTransform (message-convention covariance, bounds from 3 sigma).
inline surgnav::UncertainTransform sceneEdge(const surgnav::SceneConfig& scene, const std::string& child) {
  const surgnav::StaticEdge* e = scene.findStaticEdge(child);
  if (!e) throw std::runtime_error("no static edge to '" + child + "' in the test scene");
  return surgnav::UncertainTransform::fromMessage(e->rotation(), e->translation(), e->covariance(), e->bounds,
                                                  scene.bound_sigmas);
}

inline Mat3 rotationOf(const geometry_msgs::Quaternion& q) {
  return surgnav::ros_conv::toEigen(q).normalized().toRotationMatrix();
}

template <class Array, class Matrix>
void expectArrayNear(const Array& a, const Matrix& m, double tol, const std::string& what) {
  ASSERT_EQ(std::size_t(a.size()), std::size_t(m.size())) << what;
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = 0; c < m.cols(); ++c) {
      EXPECT_NEAR(a[r * m.cols() + c], m(r, c), tol) << what << "(" << r << ", " << c << ")";
    }
  }
}

inline void expectVecNear(double x, double y, double z, const Vec3& v, double tol, const std::string& what) {
  EXPECT_NEAR(x, v.x(), tol) << what << ".x";
  EXPECT_NEAR(y, v.y(), tol) << what << ".y";
  EXPECT_NEAR(z, v.z(), tol) << what << ".z";
}

inline void expectTransformNear(const geometry_msgs::Transform& tf, const Mat3& R, const Vec3& t, double tol,
                                const std::string& what) {
  expectVecNear(tf.translation.x, tf.translation.y, tf.translation.z, t, tol, what + " translation");
  EXPECT_NEAR((rotationOf(tf.rotation) - R).cwiseAbs().maxCoeff(), 0.0, tol) << what << " rotation";
}

/// A LookupPose answer against the core's transform and point report (1e-9 by default).
inline void expectLookupEquals(const surgnav::LookupPose::Response& res, const surgnav::UncertainTransform& T,
                               const Vec3& q, double confidence, double tol = 1e-9) {
  ASSERT_TRUE(res.success) << res.message;
  const surgnav::PointErrorReport rep = surgnav::pointErrorReport(T, q, confidence);
  expectTransformNear(res.transform.transform, T.rotation(), T.translation(), tol, "lookup transform");
  expectArrayNear(res.covariance, T.messageCovariance(), tol * 1e-3, "lookup covariance");
  expectVecNear(res.point_in_target.x, res.point_in_target.y, res.point_in_target.z, rep.point.position, tol,
                "point_in_target");
  expectArrayNear(res.point_covariance, rep.point.covariance, tol * 1e-3, "point_covariance");
  EXPECT_NEAR(res.rms, rep.position.rms, tol) << "rms";
  EXPECT_NEAR(res.bound, rep.position.bound, tol) << "bound";
  EXPECT_NEAR(res.worst_case, rep.position.worst_case, tol) << "worst_case";
  EXPECT_NEAR(res.rotation_rms, rep.orientation.rms, tol) << "rotation_rms";
  EXPECT_NEAR(res.rotation_bound, rep.orientation.bound, tol) << "rotation_bound";
  EXPECT_NEAR(res.rotation_worst_case, rep.orientation.worst_case, tol) << "rotation_worst_case";
  EXPECT_NEAR(res.confidence, confidence, 1e-12);
}

/// Rotation about a unit axis by an angle (rad).
inline Mat3 rot(const Vec3& axis, double angle) { return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix(); }

inline geometry_msgs::PoseStamped poseStamped(const std::string& frame_id, const ros::Time& stamp, const Mat3& R,
                                              const Vec3& t) {
  geometry_msgs::PoseStamped m;
  m.header.frame_id = frame_id;
  m.header.stamp = stamp;
  m.pose = surgnav::ros_conv::toPoseMsg(R, t);
  return m;
}

/// The rotation and translation the node reads from a pose message (quaternion normalised).
inline surgnav::RigidPose asNodeReadsIt(const geometry_msgs::Pose& p) {
  return surgnav::ros_conv::toRigid(p, "test pose");
}

inline bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

/// Calibration file path unique to this test process.
inline std::string uniqueCalibrationPath(const std::string& param = "/surgnav/calibration_file") {
  std::string path;
  ros::param::get(param, path);
  return path;
}

}  // namespace surgnav_test
