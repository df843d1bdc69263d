// Geometry, covariance and time conversions between ROS messages and the core (conversions.h has the rules).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <boost/array.hpp>
#include <geometry_msgs/Point.h>
#include <geometry_msgs/Pose.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/Quaternion.h>
#include <geometry_msgs/Transform.h>
#include <geometry_msgs/TransformStamped.h>
#include <geometry_msgs/Vector3.h>
#include <ros/time.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/static_edge.h"
#include "surgnav/core/time.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav::ros_conv {

// ----- vectors and quaternions (plain copies, no validation) -----
Vec3 toEigen(const geometry_msgs::Point& p);
geometry_msgs::Point toPointMsg(const Vec3& v);
Vec3 toEigen(const geometry_msgs::Vector3& v);
geometry_msgs::Vector3 toVector3Msg(const Vec3& v);
/// Message (x, y, z, w) -> Eigen quaternion (not normalised).
Quat toEigen(const geometry_msgs::Quaternion& q);
/// Eigen quaternion -> message (x, y, z, w) (not normalised).
geometry_msgs::Quaternion toQuaternionMsg(const Quat& q);

// ----- rigid transforms (surgnav::RigidPose, types.h) -----
/// Validated, normalised unit quaternion from a message: finite, | |q| - 1 | <= unit_tolerance, else
/// InvalidInputError "<what>: <field> quaternion norm 0.5 differs from 1 by more than 0.01". unit_tolerance must be
/// in [0, 1) (InvalidInputError otherwise: 1 or more would admit the zero quaternion).
Quat toUnitQuaternion(const geometry_msgs::Quaternion& q, const std::string& what, const std::string& field,
                      double unit_tolerance = 1e-2);

/// Rigid pose from a message (position / orientation), translation multiplied by `scale` (finite, > 0).
/// Throws InvalidInputError naming `what` and the field (position, orientation) on NaN/Inf or a quaternion
/// whose norm differs from 1 by more than unit_tolerance, or a translation that overflows when scaled; a near-unit
/// quaternion is normalised.
RigidPose toRigid(const geometry_msgs::Pose& pose, const std::string& what, double scale = 1.0,
                  double unit_tolerance = 1e-2);
/// As above for a Transform (fields translation / rotation).
RigidPose toRigid(const geometry_msgs::Transform& tf, const std::string& what, double scale = 1.0,
                  double unit_tolerance = 1e-2);
/// R must be a rotation (its quaternion is taken with w >= 0); no unit change.
geometry_msgs::Pose toPoseMsg(const Mat3& R, const Vec3& t);
geometry_msgs::Transform toTransformMsg(const Mat3& R, const Vec3& t);
/// The same numbers as a Pose (translation -> position, rotation -> orientation), unvalidated.
geometry_msgs::Pose toPoseMsg(const geometry_msgs::Transform& tf);
/// True when every position and orientation component is finite.
bool allFinite(const geometry_msgs::Pose& pose);

// ----- covariances (row-major, public message convention both sides) -----
Mat6 toMat6(const boost::array<double, 36>& a);
boost::array<double, 36> toArray36(const Mat6& m);
Mat3 toMat3(const boost::array<double, 9>& a);
boost::array<double, 9> toArray9(const Mat3& m);
Vec6 toVec6(const boost::array<double, 6>& a);
/// From rosparam / YAML lists: InvalidInputError naming `what` unless the size is 36 (9) and every entry finite.
Mat6 toMat6(const std::vector<double>& a, const std::string& what);
Mat3 toMat3(const std::vector<double>& a, const std::string& what);
/// Covariance of a pose whose translation is multiplied by `scale` (e.g. 1e-3 for a tracker in mm): the
/// translation block scales by scale^2, the translation-rotation blocks by scale, the rotation block not at all.
/// InvalidInputError for a non-finite entry or scale, or a scaled covariance that overflows.
Mat6 scaledCovariance(const boost::array<double, 36>& a, double scale);

// ----- UncertainTransform <-> messages -----
/// T_parent_child as a TransformStamped (header.frame_id = parent, child_frame_id = child).
geometry_msgs::TransformStamped toTransformStamped(const UncertainTransform& T, const std::string& parent,
                                                   const std::string& child, const ros::Time& stamp);
/// The pose of the child in `frame` with its covariance in the public convention (T.messageCovariance()).
geometry_msgs::PoseWithCovarianceStamped toPoseWithCovarianceStamped(const UncertainTransform& T,
                                                                     const std::string& frame,
                                                                     const ros::Time& stamp);
/// A measured edge from a Transform and its message-convention covariance (and optional per-component bounds,
/// same convention). Validates the transform (see toRigid), the covariance (finite, symmetric, PSD, and finite in
/// both conventions: entries near DBL_MAX overflow when rotated) and the bounds; InvalidInputError names `what` and
/// the field.
UncertainTransform toUncertainTransform(const geometry_msgs::Transform& tf, const boost::array<double, 36>& cov,
                                        const std::string& what,
                                        const std::optional<Vec6>& bounds = std::nullopt,
                                        double bound_sigmas = kDefaultBoundSigmas, double unit_tolerance = 1e-2);

/// A static edge T_parent_child from a service request: the transform validated (toRigid, unit_tolerance), the
/// covariance (message convention) and bounds (all zero = none) copied; the write path validates the rest.
StaticEdge toStaticEdge(const std::string& parent, const std::string& child, const geometry_msgs::Transform& tf,
                        const boost::array<double, 36>& covariance, const boost::array<double, 6>& bounds,
                        const std::string& what, double unit_tolerance = 1e-2);
/// An exact T_parent_child (a tracker sample) as a TransformStamped.
geometry_msgs::TransformStamped toTransformStamped(const RigidPose& T, const std::string& parent,
                                                   const std::string& child, const ros::Time& stamp);
/// T_parent_child of a static edge as a TransformStamped.
geometry_msgs::TransformStamped toTransformStamped(const StaticEdge& edge, const ros::Time& stamp);

// ----- time -----
/// Exact both ways (integer nanoseconds).
Stamp toStamp(const ros::Time& t);
/// InvalidInputError for the invalid stamp, negative times and times beyond ros::Time's range.
ros::Time toRosTime(Stamp t);

}  // namespace surgnav::ros_conv
