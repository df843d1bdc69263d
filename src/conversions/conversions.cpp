// Message <-> core conversions (see include/surgnav/ros/conversions.h).
#include "surgnav/ros/conversions_geometry.h"

#include "surgnav/core/format.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/rotation.h"
#include "conversions_detail.h"

namespace surgnav::ros_conv {


using detail::stampOrZero;

namespace {

using RowMajor6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

void checkScale(double scale, const std::string& what) {
  if (!std::isfinite(scale) || !(scale > 0.0)) {
    throw InvalidInputError(what + ": unit scale must be finite and > 0, got " + fmt(scale));
  }
}

Vec3 checkedVector(double x, double y, double z, double scale, const std::string& what, const char* field) {
  const Vec3 v(x, y, z);
  if (!v.allFinite()) {
    throw InvalidInputError(what + ": " + field + " is not finite: (" + fmt(x) + ", " + fmt(y) + ", " + fmt(z) +
                            ")");
  }
  const Vec3 scaled = scale * v;
  if (!scaled.allFinite()) {
    throw InvalidInputError(what + ": " + field + " (" + fmt(x) + ", " + fmt(y) + ", " + fmt(z) +
                            ") times the unit scale " + fmt(scale) + " overflows");
  }
  return scaled;
}

geometry_msgs::Quaternion quaternionMsgFromMatrix(const Mat3& R) { return toQuaternionMsg(quaternionFromMatrix(R)); }

}  // namespace

namespace detail {

ros::Time stampOrZero(Stamp t) {
  if (!t.valid() || t.ns() < 0 || t.ns() / 1000000000 > std::numeric_limits<std::uint32_t>::max()) {
    return ros::Time(0, 0);
  }
  return toRosTime(t);
}

}  // namespace detail

// ----- vectors and quaternions -----

Vec3 toEigen(const geometry_msgs::Point& p) { return Vec3(p.x, p.y, p.z); }

geometry_msgs::Point toPointMsg(const Vec3& v) {
  geometry_msgs::Point p;
  p.x = v.x();
  p.y = v.y();
  p.z = v.z();
  return p;
}

Vec3 toEigen(const geometry_msgs::Vector3& v) { return Vec3(v.x, v.y, v.z); }

geometry_msgs::Vector3 toVector3Msg(const Vec3& v) {
  geometry_msgs::Vector3 m;
  m.x = v.x();
  m.y = v.y();
  m.z = v.z();
  return m;
}

Quat toEigen(const geometry_msgs::Quaternion& q) { return quaternionFromXyzw(q.x, q.y, q.z, q.w); }

geometry_msgs::Quaternion toQuaternionMsg(const Quat& q) {
  const Eigen::Vector4d xyzw = quaternionToXyzw(q);
  geometry_msgs::Quaternion m;
  m.x = xyzw[0];
  m.y = xyzw[1];
  m.z = xyzw[2];
  m.w = xyzw[3];
  return m;
}

// ----- rigid transforms -----

Quat toUnitQuaternion(const geometry_msgs::Quaternion& q, const std::string& what, const std::string& field,
                      double unit_tolerance) {
  if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) || !std::isfinite(q.w)) {
    throw InvalidInputError(what + ": " + field + " quaternion is not finite: (x, y, z, w) = (" + fmt(q.x) + ", " +
                            fmt(q.y) + ", " + fmt(q.z) + ", " + fmt(q.w) + ")");
  }
  // Below 1, so that an accepted norm is > 0: a tolerance of 1 or more would admit the zero quaternion (NaN).
  if (!(unit_tolerance >= 0.0 && unit_tolerance < 1.0)) {
    throw InvalidInputError(what + ": quaternion unit tolerance must be in [0, 1), got " + fmt(unit_tolerance));
  }
  Quat e = toEigen(q);
  const double norm = e.norm();
  if (!(std::abs(norm - 1.0) <= unit_tolerance)) {
    throw InvalidInputError(what + ": " + field + " quaternion norm " + fmt(norm) + " differs from 1 by more than " +
                            fmt(unit_tolerance) + " (x, y, z, w) = (" + fmt(q.x) + ", " + fmt(q.y) + ", " +
                            fmt(q.z) + ", " + fmt(q.w) + ")");
  }
  e.coeffs() /= norm;
  return e;
}

RigidPose toRigid(const geometry_msgs::Pose& pose, const std::string& what, double scale, double unit_tolerance) {
  checkScale(scale, what);
  RigidPose out;
  out.t = checkedVector(pose.position.x, pose.position.y, pose.position.z, scale, what, "position");
  out.R = matrixFromQuaternion(toUnitQuaternion(pose.orientation, what, "orientation", unit_tolerance));
  return out;
}

RigidPose toRigid(const geometry_msgs::Transform& tf, const std::string& what, double scale,
                  double unit_tolerance) {
  checkScale(scale, what);
  RigidPose out;
  out.t = checkedVector(tf.translation.x, tf.translation.y, tf.translation.z, scale, what, "translation");
  out.R = matrixFromQuaternion(toUnitQuaternion(tf.rotation, what, "rotation", unit_tolerance));
  return out;
}

geometry_msgs::Pose toPoseMsg(const Mat3& R, const Vec3& t) {
  geometry_msgs::Pose p;
  p.position = toPointMsg(t);
  p.orientation = quaternionMsgFromMatrix(R);
  return p;
}

geometry_msgs::Transform toTransformMsg(const Mat3& R, const Vec3& t) {
  geometry_msgs::Transform tf;
  tf.translation = toVector3Msg(t);
  tf.rotation = quaternionMsgFromMatrix(R);
  return tf;
}

geometry_msgs::Pose toPoseMsg(const geometry_msgs::Transform& tf) {
  geometry_msgs::Pose p;
  p.position.x = tf.translation.x;
  p.position.y = tf.translation.y;
  p.position.z = tf.translation.z;
  p.orientation = tf.rotation;
  return p;
}

bool allFinite(const geometry_msgs::Pose& p) {
  return std::isfinite(p.position.x) && std::isfinite(p.position.y) && std::isfinite(p.position.z) &&
         std::isfinite(p.orientation.x) && std::isfinite(p.orientation.y) && std::isfinite(p.orientation.z) &&
         std::isfinite(p.orientation.w);
}

// ----- covariances -----

Mat6 toMat6(const boost::array<double, 36>& a) { return Eigen::Map<const RowMajor6>(a.data()); }

boost::array<double, 36> toArray36(const Mat6& m) {
  boost::array<double, 36> a;
  Eigen::Map<RowMajor6>(a.data()) = m;
  return a;
}

Mat3 toMat3(const boost::array<double, 9>& a) { return Eigen::Map<const RowMajor3>(a.data()); }

boost::array<double, 9> toArray9(const Mat3& m) {
  boost::array<double, 9> a;
  Eigen::Map<RowMajor3>(a.data()) = m;
  return a;
}

Vec6 toVec6(const boost::array<double, 6>& a) { return Eigen::Map<const Vec6>(a.data()); }

Mat6 toMat6(const std::vector<double>& a, const std::string& what) {
  if (a.size() != 36) {
    throw InvalidInputError(what + ": a 6x6 covariance needs 36 values (row-major), got " +
                            std::to_string(a.size()));
  }
  const Mat6 m = Eigen::Map<const RowMajor6>(a.data());
  if (!m.allFinite()) throw InvalidInputError(what + ": covariance has a non-finite entry");
  return m;
}

Mat3 toMat3(const std::vector<double>& a, const std::string& what) {
  if (a.size() != 9) {
    throw InvalidInputError(what + ": a 3x3 covariance needs 9 values (row-major), got " + std::to_string(a.size()));
  }
  const Mat3 m = Eigen::Map<const RowMajor3>(a.data());
  if (!m.allFinite()) throw InvalidInputError(what + ": covariance has a non-finite entry");
  return m;
}

Mat6 scaledCovariance(const boost::array<double, 36>& a, double scale) {
  checkScale(scale, "covariance");
  const Mat6 C = toMat6(a);
  if (!C.allFinite()) throw InvalidInputError("covariance has a non-finite entry");
  Vec6 s;
  s << scale, scale, scale, 1.0, 1.0, 1.0;
  const Mat6 scaled = s.asDiagonal() * C * s.asDiagonal();
  if (!scaled.allFinite()) throw InvalidInputError("covariance scaled by " + fmt(scale) + " overflows");
  return scaled;
}

// ----- UncertainTransform <-> messages -----

geometry_msgs::TransformStamped toTransformStamped(const UncertainTransform& T, const std::string& parent,
                                                   const std::string& child, const ros::Time& stamp) {
  geometry_msgs::TransformStamped ts;
  ts.header.frame_id = parent;
  ts.header.stamp = stamp;
  ts.child_frame_id = child;
  ts.transform = toTransformMsg(T.rotation(), T.translation());
  return ts;
}

geometry_msgs::PoseWithCovarianceStamped toPoseWithCovarianceStamped(const UncertainTransform& T,
                                                                     const std::string& frame,
                                                                     const ros::Time& stamp) {
  geometry_msgs::PoseWithCovarianceStamped p;
  p.header.frame_id = frame;
  p.header.stamp = stamp;
  p.pose.pose = toPoseMsg(T.rotation(), T.translation());
  p.pose.covariance = toArray36(T.messageCovariance());
  return p;
}

UncertainTransform toUncertainTransform(const geometry_msgs::Transform& tf, const boost::array<double, 36>& cov,
                                        const std::string& what, const std::optional<Vec6>& bounds,
                                        double bound_sigmas, double unit_tolerance) {
  const RigidPose pose = toRigid(tf, what, 1.0, unit_tolerance);
  const Mat6 C = toMat6(cov);
  try {
    checkCovariance(C, what + " covariance");
    UncertainTransform T = UncertainTransform::fromMessage(pose.R, pose.t, C, bounds, bound_sigmas);
    // Entries near DBL_MAX pass checkCovariance but overflow when rotated between the two conventions.
    if (!T.covariance().allFinite() || !T.messageCovariance().allFinite()) {
      throw InvalidInputError(what + ": covariance overflows when rotated (largest entry " +
                              fmt(C.cwiseAbs().maxCoeff()) + ")");
    }
    return T;
  } catch (const InvalidInputError& e) {
    const std::string msg = e.what();
    if (msg.compare(0, what.size(), what) == 0) throw;
    throw InvalidInputError(what + ": " + msg);
  }
}

StaticEdge toStaticEdge(const std::string& parent, const std::string& child, const geometry_msgs::Transform& tf,
                        const boost::array<double, 36>& covariance, const boost::array<double, 6>& bounds,
                        const std::string& what, double unit_tolerance) {
  const RigidPose T = toRigid(tf, what, 1.0, unit_tolerance);
  const Vec6 b = toVec6(bounds);
  // Validates the covariance and the bounds, naming the edge and the field.
  return StaticEdge::measured(parent, child, T.R, T.t, toMat6(covariance),
                              b.isZero(0.0) ? std::nullopt : std::optional<Vec6>(b));
}

geometry_msgs::TransformStamped toTransformStamped(const RigidPose& T, const std::string& parent,
                                                   const std::string& child, const ros::Time& stamp) {
  geometry_msgs::TransformStamped ts;
  ts.header.frame_id = parent;
  ts.header.stamp = stamp;
  ts.child_frame_id = child;
  ts.transform = toTransformMsg(T.R, T.t);
  return ts;
}

geometry_msgs::TransformStamped toTransformStamped(const StaticEdge& edge, const ros::Time& stamp) {
  geometry_msgs::TransformStamped ts;
  ts.header.frame_id = edge.parent;
  ts.header.stamp = stamp;
  ts.child_frame_id = edge.child;
  ts.transform = toTransformMsg(edge.rotation(), edge.translation());
  return ts;
}

// ----- time -----

Stamp toStamp(const ros::Time& t) { return Stamp::fromNs(static_cast<std::int64_t>(t.toNSec())); }

ros::Time toRosTime(Stamp t) {
  if (!t.valid()) throw InvalidInputError("time is not finite or out of range");
  if (t.ns() < 0) throw InvalidInputError("time must be >= 0 s, got " + toString(t));
  const std::int64_t sec = t.ns() / 1000000000;
  if (sec > std::numeric_limits<std::uint32_t>::max()) {
    throw InvalidInputError("time " + toString(t) + " s is beyond the range of ros::Time");
  }
  return ros::Time(static_cast<std::uint32_t>(sec), static_cast<std::uint32_t>(t.ns() % 1000000000));
}

}  // namespace surgnav::ros_conv
