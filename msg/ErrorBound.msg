# Error bound of one configured watch: a point fixed in the source frame (a tool tip, a target), seen in the
# target frame through the chain T_target_source. Published on ~error_bounds, one message per watch update.
#
# Units: metres, radians, seconds (REP 103). Covariances follow doc/conventions.md section 3: pose covariance is
# row-major over [dx, dy, dz, drx, dry, drz] (ROS PoseWithCovariance order), the true pose being t* = t + dt,
# R* = Exp(dtheta) R, with dt and dtheta expressed in the TARGET frame (header.frame_id).
# Figures follow doc/conventions.md section 4. When valid is false, the numbers are not meaningful (they are
# left at 0) and status/message say why; an invalid chain is never marked valid.

# Status codes (the value of `status`).
string STATUS_OK=OK
# A tracked edge on the chain is older than its max_age (message names the frame and its age).
string STATUS_STALE=STALE
# The tracker reported a body on the chain as missing (stamp 0, or NaN) since its last valid sample, or a
# joint of a robot on the chain is absent or NaN in its JointState.
string STATUS_MISSING=MISSING
# A tracked or joint edge on the chain has not received any sample yet.
string STATUS_NO_DATA=NO_DATA
# The requested time is outside a tracked edge's buffered range (no guessing).
string STATUS_EXTRAPOLATION=EXTRAPOLATION
string STATUS_OUT_OF_LIMITS=OUT_OF_LIMITS
# target_frame and source_frame are not connected in the frame tree.
string STATUS_NOT_CONNECTED=NOT_CONNECTED
# A frame of the watch is not known to the node.
string STATUS_UNKNOWN_FRAME=UNKNOWN_FRAME
# The chain passes a static edge that is still a configuration placeholder (e.g. ct before registration).
string STATUS_UNCALIBRATED=UNCALIBRATED
# A consistency check that guards this watch fails (~consistency: a bumped reference, a wrong registration).
string STATUS_INCONSISTENT=INCONSISTENT
# Any other failure (message has the details): a bad query, or figures that came out non-finite.
string STATUS_ERROR=ERROR

# frame_id = target_frame; stamp = time of the pose (the data time of the chain, the message stamp of the
# tracker samples used, never the receive time). When not valid: the time the chain was judged at (the node's
# clock). Per watch, stamps never decrease.
std_msgs/Header header
# Watch name as configured in the scene (also the ~<name>/pose topic).
string name
# Frame the point and covariances are expressed in (= header.frame_id).
string target_frame
# Frame the watched point is fixed in.
string source_frame
# The watched point as configured, in source_frame (m).
geometry_msgs/Point point_in_source
# True when point_in_source is (u, v, 0) in pixels of source_frame, an ultrasound image frame (a watch with
# pixel: true); its covariance then includes the pixel spacing and beam-thickness errors.
bool pixel
# The watched point expressed in target_frame (m): x = T_target_source * point_in_source.
geometry_msgs/Point point
# 3x3 covariance of `point`, row-major, target frame axes (m^2).
float64[9] point_covariance
# T_target_source (translation m, rotation unit quaternion x y z w); the pose of source in target.
geometry_msgs/Transform transform
# 6x6 covariance of `transform`, row-major over [dx, dy, dz, drx, dry, drz] in the target frame
# (m^2, m*rad, rad^2), doc/conventions.md section 3.
float64[36] pose_covariance
# Expected RMS position error of the point, sqrt(trace point_covariance) (m); the literature's TRE.
float64 rms
# Radius (m) of the sphere holding the point with probability >= confidence:
# sqrt(chi2inv(confidence, 3) * lambda_max(point_covariance)).
float64 bound
# Linearised worst-case position error (m) under the per-edge bounded-error model, ||c||_2 with
# c_j = sum_i |J_ji| b_i (doc/conventions.md section 4; b_i = k sigma_i where an edge gives no explicit bound).
float64 worst_case
# Confidence used for `bound` and `rotation_bound`, in (0, 1) (the watch's configured value, default 0.95).
float64 confidence
# Orientation figures of T_target_source from the dtheta block of pose_covariance (rad): RMS, confidence
# bound and linearised worst case, defined as the position figures above.
float64 rotation_rms
float64 rotation_bound
float64 rotation_worst_case
# True only when every edge on the chain has fresh, valid data and the figures are meaningful.
bool valid
# One of the STATUS_* codes above.
string status
# Human-readable detail: empty when OK; otherwise names the frame/edge at fault and the value (e.g. its age).
string message
# Frames walked from target_frame to source_frame, both included.
string[] path
