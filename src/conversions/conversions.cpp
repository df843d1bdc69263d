// Message <-> core conversions (see include/surgnav/ros/conversions.h).
#include "surgnav/ros/conversions.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/rotation.h"
#include "conversions_detail.h"

namespace surgnav::ros_conv {

using detail::fmt;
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

std::string joinWarnings(const std::vector<std::string>& warnings) {
  std::string out;
  for (const std::string& w : warnings) {
    if (!out.empty()) out += "; ";
    out += w;
  }
  return out;
}

geometry_msgs::Quaternion quaternionMsgFromMatrix(const Mat3& R) { return toQuaternionMsg(quaternionFromMatrix(R)); }

// Path names from target to source (the core stores source ... target).
std::vector<std::string> pathTargetToSource(const LookupResult& r) {
  return std::vector<std::string>(r.path_names.rbegin(), r.path_names.rend());
}

}  // namespace

namespace detail {

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

ros::Time stampOrZero(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0.0 ||
      seconds >= static_cast<double>(std::numeric_limits<std::uint32_t>::max())) {
    return ros::Time(0, 0);
  }
  return toRosTime(seconds);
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
  StaticEdge e;
  e.parent = parent;
  e.child = child;
  e.rotation = T.R;
  e.translation = T.t;
  e.covariance = toMat6(covariance);
  const Vec6 b = toVec6(bounds);
  if (!b.isZero(0.0)) e.bounds = b;
  return e;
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
  ts.transform = toTransformMsg(edge.rotation, edge.translation);
  return ts;
}

// ----- tracker input -----

TrackerMessage toTrackerMessage(const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                const boost::array<double, 36>* covariance, double receive_time) {
  TrackerMessage m;
  m.frame_id = &header.frame_id;
  m.stamp = header.stamp.isZero() ? 0.0 : header.stamp.toSec();
  m.receive_time = receive_time;
  m.position = Vec3(pose.position.x, pose.position.y, pose.position.z);
  m.q_xyzw = Eigen::Vector4d(pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w);
  m.covariance = covariance ? covariance->data() : nullptr;
  return m;
}

// ----- time -----

double toSeconds(const ros::Time& t) { return t.toSec(); }

ros::Time toRosTime(double seconds) {
  if (!std::isfinite(seconds)) throw InvalidInputError("time is not finite: " + fmt(seconds));
  if (seconds < 0.0) throw InvalidInputError("time must be >= 0 s, got " + fmt(seconds));
  if (seconds >= static_cast<double>(std::numeric_limits<std::uint32_t>::max())) {
    throw InvalidInputError("time " + fmt(seconds) + " s is beyond the range of ros::Time");
  }
  std::uint32_t sec = static_cast<std::uint32_t>(std::floor(seconds));
  double frac_ns = std::round((seconds - static_cast<double>(sec)) * 1e9);
  if (frac_ns >= 1e9) {
    frac_ns -= 1e9;
    ++sec;
  }
  return ros::Time(sec, static_cast<std::uint32_t>(frac_ns));
}

// ----- lookups and error bounds -----

std::string errorBoundStatus(LookupStatus status) {
  using EB = surgnav::ErrorBound;
  switch (status) {
    case LookupStatus::Ok: return EB::STATUS_OK;
    case LookupStatus::InvalidArgument:
    case LookupStatus::NonFinite: return EB::STATUS_ERROR;
    case LookupStatus::UnknownFrame: return EB::STATUS_UNKNOWN_FRAME;
    case LookupStatus::NotConnected: return EB::STATUS_NOT_CONNECTED;
    case LookupStatus::Uncalibrated: return EB::STATUS_UNCALIBRATED;
    case LookupStatus::Inconsistent: return EB::STATUS_INCONSISTENT;
    case LookupStatus::NoData: return EB::STATUS_NO_DATA;
    case LookupStatus::Stale: return EB::STATUS_STALE;
    case LookupStatus::Missing: return EB::STATUS_MISSING;
    // GAP: the bracketing samples are too far apart to interpolate; like extrapolation, the time is refused
    // rather than guessed (the core throws ExtrapolationError for both). The message says which.
    case LookupStatus::Extrapolation:
    case LookupStatus::Gap: return EB::STATUS_EXTRAPOLATION;
  }
  return EB::STATUS_ERROR;
}

namespace {
// The figures both LookupPose and ErrorBound carry, from one result.
template <class M>
void copyFigures(const LookupResult& r, M& m) {
  m.point_covariance = toArray9(r.point.point.covariance);
  m.rms = r.point.position.rms;
  m.bound = r.point.position.bound;
  m.worst_case = r.point.position.worst_case;
  m.confidence = r.point.position.confidence;
  m.rotation_rms = r.point.orientation.rms;
  m.rotation_bound = r.point.orientation.bound;
  m.rotation_worst_case = r.point.orientation.worst_case;
}
}  // namespace

void fillLookupResponse(const LookupResult& r, const std::string& target, const std::string& source,
                        surgnav::LookupPose::Response& res) {
  res = surgnav::LookupPose::Response();
  res.success = r.ok();
  res.message = r.ok() ? r.warning : r.message;
  res.status = errorBoundStatus(r.status);
  res.transform.header.frame_id = target;
  res.transform.child_frame_id = source;
  res.path = pathTargetToSource(r);
  if (!r.ok()) return;  // numbers stay 0: not meaningful
  const UncertainTransform& T = r.T_target_source;
  res.transform.header.stamp = stampOrZero(r.stamp);
  res.transform.transform = toTransformMsg(T.rotation(), T.translation());
  res.covariance = toArray36(T.messageCovariance());
  res.point_in_target = toPointMsg(r.point.point.position);
  copyFigures(r, res);
}

void fillErrorBound(const LookupResult& r, const std::string& watch_name, const std::string& target,
                    const std::string& source, const Vec3& point_source, double confidence, surgnav::ErrorBound& eb) {
  // Every field is assigned (strings and the path by assignment, which keeps their storage).
  eb.header.frame_id = target;
  eb.header.stamp = stampOrZero(r.stamp);
  eb.name = watch_name;
  eb.target_frame = target;
  eb.source_frame = source;
  eb.point_in_source = toPointMsg(point_source);
  eb.valid = r.ok();
  eb.status = errorBoundStatus(r.status);
  eb.message = r.ok() ? r.warning : r.message;
  eb.path.assign(r.path_names.rbegin(), r.path_names.rend());
  if (!eb.valid) {  // numbers 0: not meaningful
    eb.point = geometry_msgs::Point();
    eb.transform = geometry_msgs::Transform();
    eb.pose_covariance.fill(0.0);
    eb.point_covariance.fill(0.0);
    eb.rms = eb.bound = eb.worst_case = eb.rotation_rms = eb.rotation_bound = eb.rotation_worst_case = 0.0;
    eb.confidence = confidence;
    return;
  }
  const UncertainTransform& T = r.T_target_source;
  eb.point = toPointMsg(r.point.point.position);
  eb.transform = toTransformMsg(T.rotation(), T.translation());
  eb.pose_covariance = toArray36(T.messageCovariance());
  copyFigures(r, eb);
}

surgnav::ErrorBound toErrorBound(const LookupResult& r, const std::string& watch_name, const std::string& target,
                                 const std::string& source, const Vec3& point_source, double confidence) {
  surgnav::ErrorBound eb;
  fillErrorBound(r, watch_name, target, source, point_source, confidence, eb);
  return eb;
}

// ----- registration / pivot calibration -----

void fillRegisterResponse(const RegistrationResult& r, surgnav::RegisterPoints::Response& res) {
  res.success = true;
  res.message = joinWarnings(r.warnings);
  const UncertainTransform& T = r.T_fixed_moving;
  res.transform = toTransformMsg(T.rotation(), T.translation());
  res.covariance = toArray36(T.messageCovariance());
  res.fre_rms = r.fre_rms;
  res.residuals.clear();
  res.residuals.reserve(r.residuals.size());
  for (const Vec3& ri : r.residuals) res.residuals.push_back(ri.norm());
  res.tre_rms.clear();
  res.targets_in_fixed.clear();
  res.tre_rms.reserve(r.targets.size());
  res.targets_in_fixed.reserve(r.targets.size());
  for (const TargetError& te : r.targets) {
    res.tre_rms.push_back(te.tre_rms);
    res.targets_in_fixed.push_back(toPointMsg(te.position_fixed));
  }
  res.fle_rms_used = r.fle_rms_used;
  res.stored = false;
}

void fillPivotResponse(const PivotCalibrationResult& r, surgnav::CalibratePivot::Response& res) {
  res.success = true;
  res.message = joinWarnings(r.warnings);
  res.tip_offset = toVector3Msg(r.tip_offset);
  res.pivot_point = toVector3Msg(r.pivot_point);
  res.residual_rms = r.residual_rms;
  res.tip_covariance = toArray9(r.tip_covariance);
  res.poses_used = static_cast<std::uint32_t>(std::max(0, r.poses_used));
  res.poses_rejected = static_cast<std::uint32_t>(std::max(0, r.poses_rejected));
  res.angular_spread = r.angular_spread;
  res.condition_number = r.condition_number;
  res.stored = false;
}

}  // namespace surgnav::ros_conv
