// Eigen aliases shared by the core. Units: metres and radians everywhere (REP 103).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace surgnav {

using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat36 = Eigen::Matrix<double, 3, 6>;
using Quat = Eigen::Quaterniond;

/// An exact rigid transform T_a_b (p_a = R p_b + t): tracker poses, tool poses, simulated ground truth.
/// UncertainTransform (uncertain_transform.h) is the same with an error model.
struct RigidPose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();  ///< m

  Vec3 operator*(const Vec3& p_b) const { return R * p_b + t; }
  /// T_a_c = T_a_b * T_b_c
  RigidPose operator*(const RigidPose& T_b_c) const { return RigidPose{R * T_b_c.R, R * T_b_c.t + t}; }
  RigidPose inverse() const { return RigidPose{R.transpose(), -(R.transpose() * t)}; }
  /// The homogeneous 4x4 matrix [R t; 0 1].
  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = R;
    M.topRightCorner<3, 1>() = t;
    return M;
  }
  /// Eigen's isApprox of the two 4x4 matrices.
  bool isApprox(const RigidPose& other, double precision = 1e-12) const {
    return matrix().isApprox(other.matrix(), precision);
  }
};

}  // namespace surgnav
