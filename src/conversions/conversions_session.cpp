// Message conversions of the session's operations: tracker input, lookups and ErrorBound, and the requests and
// replies of the services (declared in include/surgnav/ros/conversions_session.h).
#include "surgnav/ros/conversions_session.h"

#include <algorithm>

#include "conversions_detail.h"
#include "surgnav/ros/conversions_geometry.h"
#include "surgnav/ros/conversions_status.h"

namespace surgnav::ros_conv {

using detail::stampOrZero;

namespace {

std::string joinWarnings(const std::vector<std::string>& warnings) {
  std::string out;
  for (const std::string& w : warnings) {
    if (!out.empty()) out += "; ";
    out += w;
  }
  return out;
}

/// The path from target to source (the core walks source to target).
std::vector<std::string> pathTargetToSource(const LookupResult& r) {
  return std::vector<std::string>(r.path_names.rbegin(), r.path_names.rend());
}

}  // namespace

// ----- tracker input -----

TrackerMessage toTrackerMessage(const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                const boost::array<double, 36>* covariance, Stamp receive_time) {
  TrackerMessage m;
  m.frame_id = &header.frame_id;
  m.stamp = toStamp(header.stamp);  // exact: the message's own nanoseconds (0 stays 0, "not visible")
  m.receive_time = receive_time;
  m.position = Vec3(pose.position.x, pose.position.y, pose.position.z);
  m.q_xyzw = Eigen::Vector4d(pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w);
  m.covariance = covariance ? covariance->data() : nullptr;
  return m;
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
    case LookupStatus::OutOfLimits: return EB::STATUS_OUT_OF_LIMITS;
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

// ----- the services' requests and replies -----

namespace {
std::vector<Vec3> toPoints(const std::vector<geometry_msgs::Point>& points) {
  std::vector<Vec3> out;
  out.reserve(points.size());
  for (const geometry_msgs::Point& p : points) out.push_back(toEigen(p));
  return out;
}
}  // namespace

LookupRequest toRequest(const surgnav::LookupPose::Request& req) {
  LookupRequest q;
  q.pixel = req.pixel;
  q.target = req.target_frame;
  q.source = req.source_frame;
  q.stamp = toStamp(req.stamp);
  q.point = toEigen(req.point);
  q.confidence = req.confidence;
  return q;
}

RegisterRequest toRequest(const surgnav::RegisterPoints::Request& req) {
  RegisterRequest q;
  q.fixed_frame = req.fixed_frame;
  q.moving_frame = req.moving_frame;
  q.fixed_points = toPoints(req.fixed_points);
  q.moving_points = toPoints(req.moving_points);
  q.weights = req.weights;
  q.fle_rms = req.fle_rms;
  q.targets = toPoints(req.targets);
  q.store = req.store;
  q.fuse = req.fuse;
  q.force = req.force;
  return q;
}

PivotRequest toRequest(const surgnav::CalibratePivot::Request& req) {
  PivotRequest q;
  q.tool_frame = req.tool_frame;
  q.tip_frame = req.tip_frame;
  q.action = req.action;
  q.reject_outliers = req.reject_outliers;
  q.store = req.store;
  q.poses.reserve(req.poses.size());
  for (std::size_t i = 0; i < req.poses.size(); ++i) {
    q.poses.push_back(toRigid(req.poses[i], "poses[" + std::to_string(i) + "]"));
  }
  return q;
}

CollectRequest toRequest(const surgnav::CollectPoint::Request& req) {
  CollectRequest q;
  q.tip_frame = req.tip_frame;
  q.reference_frame = req.reference_frame;
  q.point = toEigen(req.point);
  q.duration = req.duration;
  q.timeout = req.timeout;
  q.max_motion = req.max_motion;
  return q;
}

VerifyRequest toRequest(const surgnav::VerifyPoint::Request& req) {
  VerifyRequest q;
  q.tip_frame = req.tip_frame;
  q.image_frame = req.image_frame;
  q.landmark = toEigen(req.landmark);
  q.landmark_rms = req.landmark_rms;
  q.duration = req.duration;
  q.confidence = req.confidence;
  return q;
}

CaptureRequest toRequest(const surgnav::CaptureRelation::Request& req) {
  CaptureRequest q;
  q.name = req.name;
  q.duration = req.duration;
  return q;
}

TimeOffsetRequest toRequest(const surgnav::CalibrateTimeOffset::Request& req) {
  TimeOffsetRequest q;
  q.device = req.device;
  q.reference_device = req.reference_device;
  q.frame = req.frame;
  q.reference_frame = req.reference_frame;
  q.duration = req.duration;
  q.max_lag = req.max_lag;
  q.store = req.store;
  return q;
}

namespace {
template <class Poses>
std::vector<RigidPose> toPoses(const Poses& poses, const std::string& field) {
  std::vector<RigidPose> out;
  out.reserve(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) out.push_back(toRigid(poses[i], field + "[" + std::to_string(i) + "]"));
  return out;
}
std::vector<Stamp> toStamps(const std::vector<ros::Time>& stamps) {
  std::vector<Stamp> out;
  out.reserve(stamps.size());
  for (const ros::Time& t : stamps) out.push_back(toStamp(t));
  return out;
}
}  // namespace

UsProbeRequest toRequest(const surgnav::CalibrateUsProbe::Request& req) {
  UsProbeRequest q;
  q.probe_frame = req.probe_frame;
  q.image_frame = req.image_frame;
  q.reference_frame = req.reference_frame;
  q.pixels.reserve(req.pixels.size());
  for (const geometry_msgs::Point& p : req.pixels) q.pixels.emplace_back(p.x, p.y);
  q.stamps = toStamps(req.stamps);
  q.probe_poses = toPoses(req.probe_poses, "probe_poses");
  q.targets = toPoints(req.targets);
  q.pixel_sigma = req.pixel_sigma;
  q.elevation_sigma = req.elevation_sigma;
  q.store = req.store;
  q.force = req.force;
  return q;
}

HandEyeRequest toRequest(const surgnav::CalibrateHandEye::Request& req) {
  HandEyeRequest q;
  q.base_frame = req.base_frame;
  q.hand_frame = req.hand_frame;
  q.sensor_frame = req.sensor_frame;
  q.target_frame = req.target_frame;
  q.stamps = toStamps(req.stamps);
  q.hand_poses = toPoses(req.hand_poses, "hand_poses");
  q.sensor_poses = toPoses(req.sensor_poses, "sensor_poses");
  q.rotation_weight = req.rotation_weight;
  q.max_sample_distance = req.max_sample_distance;
  q.x_child_frame = req.x_child_frame;
  q.store = req.store;
  q.force = req.force;
  return q;
}

void fillResponse(const UsProbeReply& reply, surgnav::CalibrateUsProbe::Response& res) {
  const UsCalibrationResult& r = reply.result;
  res.success = true;
  res.message = reply.message;
  for (const std::string& s : reply.refused) res.message += "; refused " + s;
  res.transform = toTransformMsg(r.T_probe_image.R, r.T_probe_image.t);
  res.pixel_spacing = {r.pixel_spacing.x(), r.pixel_spacing.y()};
  for (int i = 0; i < 8; ++i)
    for (int k = 0; k < 8; ++k) res.covariance[8 * i + k] = r.covariance(i, k);
  if (r.point) res.point = toPointMsg(*r.point);
  res.residual_rms = r.residual_rms;
  res.residuals = r.residuals;
  res.outliers.assign(r.outliers.begin(), r.outliers.end());
  res.condition = r.condition;
  res.stored = reply.stored;
}

void fillResponse(const HandEyeReply& reply, surgnav::CalibrateHandEye::Response& res) {
  const HandEyeResult& r = reply.result;
  res.success = true;
  res.message = reply.message;
  for (const std::string& s : reply.refused) res.message += "; refused " + s;
  res.hand_to_target = toTransformMsg(r.hand_to_target.rotation(), r.hand_to_target.translation());
  res.base_to_sensor = toTransformMsg(r.base_to_sensor.rotation(), r.base_to_sensor.translation());
  res.covariance_x = toArray36(r.hand_to_target.messageCovariance());
  res.covariance_y = toArray36(r.base_to_sensor.messageCovariance());
  res.rotation_residual_rms = r.rotation_residual_rms;
  res.translation_residual_rms = r.translation_residual_rms;
  res.residuals = r.translation_residuals;
  res.outliers.assign(r.outliers.begin(), r.outliers.end());
  res.rotation_spread = r.rotation_spread;
  res.stored = reply.stored;
}

void fillResponse(const TimeOffsetReply& reply, surgnav::CalibrateTimeOffset::Response& res) {
  res.success = true;
  res.message = reply.message;
  res.offset = reply.offset;
  res.offset_sigma = reply.offset_sigma;
  res.previous_offset = reply.previous_offset;
  res.error = reply.error;
  res.correlation = reply.alignment.correlation;
  res.samples = static_cast<std::uint32_t>(reply.alignment.samples);
  res.stored = reply.stored;
}

void fillResponse(const RegisterReply& reply, surgnav::RegisterPoints::Response& res) {
  fillRegisterResponse(reply.result, res);
  if (reply.fused) {
    const UncertainTransform& T = reply.stored_transform;
    res.transform = toTransformMsg(T.rotation(), T.translation());
    res.covariance = toArray36(T.messageCovariance());
  }
  res.fused = reply.fused;
  res.stored = reply.stored;
  res.d2 = reply.d2;
  res.d2_threshold = reply.d2_threshold;
  res.message = reply.message;
}

void fillResponse(const PivotReply& reply, surgnav::CalibratePivot::Response& res) {
  if (reply.result) fillPivotResponse(*reply.result, res);
  res.success = true;
  res.stored = reply.stored;
  res.message = reply.message;
}

void fillResponse(const CollectReply& reply, const std::string& reference_frame, surgnav::CollectPoint::Response& res) {
  const StillWindow::Average& a = reply.average;
  res.point.header.frame_id = reference_frame;
  res.point.header.stamp = toRosTime(a.last_stamp);
  res.point.point = toPointMsg(a.mean);
  res.point_covariance = toArray9(a.covariance);
  res.rms = reply.rms;
  res.motion_rms = a.motion_rms;
  res.samples = static_cast<std::uint32_t>(a.samples);
  res.success = true;
  res.message = reply.message;
}

void fillResponse(const VerifyReply& reply, const std::string& image_frame, surgnav::VerifyPoint::Response& res) {
  const StillWindow::Average& a = reply.average;
  const LandmarkVerification& v = reply.verification;
  res.measured.header.frame_id = image_frame;
  res.measured.header.stamp = toRosTime(a.last_stamp);
  res.measured.point = toPointMsg(a.mean);
  res.distance = v.distance;
  res.predicted_rms = v.predicted_rms;
  res.bound = v.bound;
  res.consistent = v.consistent;
  res.success = true;
  res.message = reply.message;
}

void fillResponse(const CaptureReply& reply, surgnav::CaptureRelation::Response& res) {
  const UncertainTransform& T = reply.average.mean;
  res.transform = toTransformMsg(T.rotation(), T.translation());
  res.covariance = toArray36(T.messageCovariance());
  res.success = true;
  res.message = reply.message;
}

void fillResponse(const FrameListing& listing, surgnav::ListFrames::Response& res) {
  for (const FrameRow& row : listing.frames) res.frames.push_back(toFrameStatus(row.frame, row.topic, row.record));
  res.problems = listing.problems;
  res.success = true;
  res.message = std::to_string(res.frames.size()) + " frames" +
                (res.problems.empty() ? "" : ", " + std::to_string(res.problems.size()) + " problem(s)");
}

}  // namespace surgnav::ros_conv
