// Conversions of the session's operations: tracker input, lookups and ErrorBound, the services' requests and
// replies (conversions.h has the rules).
#pragma once

#include <string>
#include <vector>

#include <geometry_msgs/Pose.h>
#include <std_msgs/Header.h>

#include "surgnav/CalibratePivot.h"
#include "surgnav/CalibrateHandEye.h"
#include "surgnav/CalibrateTimeOffset.h"
#include "surgnav/CalibrateUsProbe.h"
#include "surgnav/CaptureRelation.h"
#include "surgnav/CollectPoint.h"
#include "surgnav/ErrorBound.h"
#include "surgnav/ListFrames.h"
#include "surgnav/LookupPose.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/VerifyPoint.h"
#include "surgnav/core/session_requests.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/tracked_body.h"

namespace surgnav::ros_conv {

// ----- tracker input -----
/// The tracker-input view of a message (tracked_body.h): frame_id by pointer (the header must outlive it),
/// stamp (0 stays exactly 0), the receive time, the pose in the driver's units, the covariance pointer.
TrackerMessage toTrackerMessage(const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                const boost::array<double, 36>* covariance, Stamp receive_time);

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

// ----- the services' requests and replies (navigation_session.h; the session validates the values) -----
LookupRequest toRequest(const surgnav::LookupPose::Request& req);
RegisterRequest toRequest(const surgnav::RegisterPoints::Request& req);
/// The poses are converted with toRigid (InvalidInputError naming poses[i] for NaN or a bad quaternion).
PivotRequest toRequest(const surgnav::CalibratePivot::Request& req);
CollectRequest toRequest(const surgnav::CollectPoint::Request& req);
VerifyRequest toRequest(const surgnav::VerifyPoint::Request& req);
CaptureRequest toRequest(const surgnav::CaptureRelation::Request& req);
TimeOffsetRequest toRequest(const surgnav::CalibrateTimeOffset::Request& req);
/// Poses converted with toRigid (InvalidInputError naming probe_poses[i] / hand_poses[i] / sensor_poses[i]).
UsProbeRequest toRequest(const surgnav::CalibrateUsProbe::Request& req);
HandEyeRequest toRequest(const surgnav::CalibrateHandEye::Request& req);
/// success = true and every field of the reply (the stored / fused transform when there is one).
void fillResponse(const RegisterReply& reply, surgnav::RegisterPoints::Response& res);
void fillResponse(const PivotReply& reply, surgnav::CalibratePivot::Response& res);
void fillResponse(const CollectReply& reply, const std::string& reference_frame, surgnav::CollectPoint::Response& res);
void fillResponse(const VerifyReply& reply, const std::string& image_frame, surgnav::VerifyPoint::Response& res);
void fillResponse(const CaptureReply& reply, surgnav::CaptureRelation::Response& res);
void fillResponse(const TimeOffsetReply& reply, surgnav::CalibrateTimeOffset::Response& res);
void fillResponse(const UsProbeReply& reply, surgnav::CalibrateUsProbe::Response& res);
void fillResponse(const HandEyeReply& reply, surgnav::CalibrateHandEye::Response& res);
void fillResponse(const FrameListing& listing, surgnav::ListFrames::Response& res);

}  // namespace surgnav::ros_conv
