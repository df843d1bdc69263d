// The one place where ROS messages and surgnav core types are converted (doc/conventions.md sections 1-4, 6),
// defined in src/ros/conversions.cpp (geometry, covariances, lookups, registrations) and conversions_status.cpp
// (listings and diagnostics).
//
// - Units: SI in and out. The only unit change is an explicit `scale` argument (tracker unit -> metres).
// - Quaternions: messages store (x, y, z, w); the swap to Eigen's (w, x, y, z) goes through
//   surgnav::quaternionFromXyzw / quaternionToXyzw.
// - Covariances: boost::array<double, 36> is row-major over [dx, dy, dz, drx, dry, drz] in the public message
//   convention (section 3: dt, dtheta in the header / parent / target frame); Mat6 here is in the same
//   convention. Internal (right-perturbation) covariances never appear in a message: UncertainTransform's
//   messageCovariance() / fromMessage() do that conversion.
// - Everything that comes from outside is validated; bad input throws surgnav::InvalidInputError whose message
//   names `what` (the caller's description of the input, e.g. "pose of 'pointer'") and the field.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <boost/array.hpp>
#include <diagnostic_msgs/DiagnosticStatus.h>
#include <geometry_msgs/Point.h>
#include <geometry_msgs/Pose.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/Quaternion.h>
#include <geometry_msgs/Transform.h>
#include <geometry_msgs/TransformStamped.h>
#include <geometry_msgs/Vector3.h>
#include <ros/time.h>

#include "surgnav/CalibratePivot.h"
#include "surgnav/Consistency.h"
#include "surgnav/ErrorBound.h"
#include "surgnav/FrameStatus.h"
#include "surgnav/LookupPose.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency_check.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/static_edge.h"
#include "surgnav/core/tracked_body.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/registration.h"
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

// ----- tracker input -----
/// The tracker-input view of a message (tracked_body.h): frame_id by pointer (the header must outlive it),
/// stamp (0 stays exactly 0), the receive time, the pose in the driver's units, the covariance pointer.
TrackerMessage toTrackerMessage(const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                const boost::array<double, 36>* covariance, double receive_time);

// ----- listings and diagnostics -----
/// One ~list_frames row: the graph's FrameInfo, the body's topic ("" for untracked frames) and the write path's
/// record of a static edge.
surgnav::FrameStatus toFrameStatus(const FrameInfo& frame, const std::string& topic, const EdgeRecord& record);
/// The /diagnostics status of one tracked body.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const BodyHealth& health);
/// ~consistency: one check's last evaluation.
surgnav::Consistency toConsistency(const CheckState& state);
/// The /diagnostics status of one consistency check.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const CheckState& state);
/// The /diagnostics status of one kinematic chain.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const ChainHealth& health);
/// A key/value pair for a DiagnosticStatus.
diagnostic_msgs::KeyValue keyValue(const std::string& key, const std::string& value);

// ----- time -----
double toSeconds(const ros::Time& t);
/// InvalidInputError for NaN/Inf, negative times and times beyond ros::Time's range.
ros::Time toRosTime(double seconds);

// ----- lookups and error bounds -----
/// The surgnav/ErrorBound STATUS_* constant for a lookup status (also used for LookupPose.status and
/// FrameStatus.status): the core's name (toString(LookupStatus)) where the message has it; Gap ->
/// EXTRAPOLATION (the time is refused, like an extrapolation; the message says which), InvalidArgument and
/// NonFinite -> ERROR.
std::string errorBoundStatus(LookupStatus status);

/// Fills the LookupPose response from a lookup result (success, message, status, transform with
/// header.frame_id = target, child_frame_id = source, stamp = r.stamp, covariance, point_in_target,
/// point_covariance, rms, bound, worst_case, rotation_*, confidence, path from target to source).
/// On failure the numeric fields are left at 0 (the frame ids, status, message and the path walked are set);
/// a success with a warning (interpolation across a large rotation) carries it in `message`.
void fillLookupResponse(const LookupResult& r, const std::string& target, const std::string& source,
                        surgnav::LookupPose::Response& res);

/// The ErrorBound message of a watch. valid = r.ok(); status/message from r; header.stamp = r.stamp (for a
/// failure the time it was judged at, so stamps keep their order). When not valid, every numeric field except
/// the configured point_in_source and confidence is 0.
surgnav::ErrorBound toErrorBound(const LookupResult& r, const std::string& watch_name, const std::string& target,
                                 const std::string& source, const Vec3& point_source, double confidence);
/// The same into an existing message, every field assigned: a watch reuses one message, so that publishing at
/// tracker rate allocates nothing once the strings and the path have their size.
void fillErrorBound(const LookupResult& r, const std::string& watch_name, const std::string& target,
                    const std::string& source, const Vec3& point_source, double confidence, surgnav::ErrorBound& eb);

// ----- registration / pivot calibration -----
/// success = true, message = the result's warnings joined with "; ", transform and covariance (public
/// convention, fixed frame), fre_rms, residuals |r_i|, tre_rms and targets_in_fixed per target, fle_rms_used.
/// `stored` is left false (the caller sets it after persisting).
void fillRegisterResponse(const RegistrationResult& r, surgnav::RegisterPoints::Response& res);
/// success = true, message = warnings joined with "; ", tip_offset, pivot_point, residual_rms, tip_covariance,
/// poses_used, poses_rejected, angular_spread, condition_number. `stored` is left false.
void fillPivotResponse(const PivotCalibrationResult& r, surgnav::CalibratePivot::Response& res);

}  // namespace surgnav::ros_conv
