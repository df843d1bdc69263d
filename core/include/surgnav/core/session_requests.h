// The requests and replies of the navigation session's operations (navigation_session.h): plain structs of core
// types, one per service, so that the node only converts messages to and from them. Units SI; covariances in the
// message convention (CONVENTIONS.md section 3).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/still_window.h"
#include "surgnav/core/hand_eye.h"
#include "surgnav/core/temporal_calibration.h"
#include "surgnav/core/us_calibration.h"
#include "surgnav/core/time.h"
#include "surgnav/core/types.h"

namespace surgnav {

/// ~lookup: the pose of `source` in `target` at `stamp` (0 = latest common time) with a point of `source`.
struct LookupRequest {
  std::string target, source;
  Stamp stamp;
  Vec3 point = Vec3::Zero();  ///< m in the source frame
  double confidence = 0.0;    ///< 0 = 0.95
  bool pixel = false;         ///< point is (u, v, 0) in pixels of source, an image frame (static_edge.h ImageSpec)
};

/// ~register_points: paired points, fixed_points in fixed_frame and moving_points in moving_frame.
struct RegisterRequest {
  std::string fixed_frame, moving_frame;
  std::vector<Vec3> fixed_points, moving_points;  ///< m
  std::vector<double> weights;                    ///< empty = all 1
  double fle_rms = 0.0;                           ///< m, 3-D RMS; 0 = estimate from FRE
  std::vector<Vec3> targets;                      ///< m, moving frame
  bool store = false;
  bool fuse = false;                              ///< with store: fuse with the stored registration
  bool force = false;  ///< with store: store although the residuals contradict fle_rms (audited)
};
struct RegisterReply {
  RegistrationResult result;
  UncertainTransform stored_transform;  ///< what was stored (the fused estimate when fused)
  bool fused = false, stored = false;
  double d2 = 0.0, d2_threshold = 0.0;  ///< the fuse test
  /// Sum of squared residuals over fle_rms^2 / 3 and chi2inv(0.999, 3N - 6); -1 when fle_rms was not given.
  double plausibility = -1.0, plausibility_limit = 0.0;
  std::string message;
};

/// ~calibrate_pivot: the actions of CalibratePivot.srv.
enum class PivotAction { SolveGiven = 0, Start = 1, StopAndSolve = 2, Cancel = 3 };
struct PivotRequest {
  std::string tool_frame, tip_frame;
  std::vector<RigidPose> poses;  ///< T_tracker_tool; SolveGiven with none = the live collection so far
  int action = 0;                ///< PivotAction (an int: an unknown value is refused by name)
  bool reject_outliers = true;
  bool store = false;
};
struct PivotReply {
  std::optional<PivotCalibrationResult> result;  ///< none for Start and Cancel
  bool stored = false;
  std::string message;
};

/// ~collect_point: the tip point of tip_frame in reference_frame, averaged over a still window.
struct CollectRequest {
  std::string tip_frame, reference_frame;
  Vec3 point = Vec3::Zero();  ///< m in tip_frame
  double duration = 0.0;      ///< s, 0 = 1
  double timeout = 0.0;       ///< s, 0 = min(3 duration, the cap)
  double max_motion = 0.0;    ///< m RMS, 0 = 0.5 mm
};
struct CollectReply {
  StillWindow::Average average;
  double rms = 0.0;  ///< m, sqrt(trace covariance)
  std::string message;
};

/// ~verify_point: touch a known landmark of image_frame with the tip.
struct VerifyRequest {
  std::string tip_frame, image_frame;
  Vec3 landmark = Vec3::Zero();  ///< m in image_frame
  double landmark_rms = 0.0;     ///< m
  double duration = 0.0;         ///< s, 0 = 1
  double confidence = 0.0;       ///< 0 = 0.95
};
struct VerifyReply {
  StillWindow::Average average;
  LandmarkVerification verification;
  double confidence = 0.0;
  std::string message;
};

/// ~capture_relation: the expected relation of a consistency check over a still window.
struct CaptureRequest {
  std::string name;
  double duration = 0.0;  ///< s, 0 = 2
};
struct CaptureReply {
  TransformAverage average;
  std::string message;
};

/// ~calibrate_time_offset: the clock offset of `device` against `reference_device` from a motion both saw.
struct TimeOffsetRequest {
  std::string device, reference_device;
  std::string frame, reference_frame;  ///< a body of each, moving rigidly together
  double duration = 0.0;               ///< s of motion to record (<= 60); 0 = the buffered samples
  double max_lag = 0.0;                ///< s, 0 = 0.5
  bool store = false;
};
struct TimeOffsetReply {
  TemporalCalibrationResult alignment;  ///< of the graph-time signals: alignment.offset is the change found
  double offset = 0.0;                  ///< s, the device's total clock offset (graph time = device stamp + offset)
  double offset_sigma = 0.0;            ///< s, of the alignment and of the reference device's own offset
  double previous_offset = 0.0;         ///< s
  double error = 0.0;                   ///< sqrt(2 (1 - correlation)): normalised RMS residual of the alignment
  bool stored = false;
  std::string message;
};

/// ~calibrate_us_probe: T_probe_image and the pixel scales from images of targets (us_calibration.h).
struct UsProbeRequest {
  std::string probe_frame, image_frame, reference_frame;
  std::vector<Eigen::Vector2d> pixels;  ///< (u, v) per image
  std::vector<Stamp> stamps;            ///< per image: T_ref_probe looked up at it; or
  std::vector<RigidPose> probe_poses;   ///< per image T_ref_probe (offline)
  std::vector<Vec3> targets;            ///< per image (reference frame, m); empty = one fixed unknown point
  double pixel_sigma = 0.0;             ///< px, 0 = 1
  double elevation_sigma = 0.0;         ///< m, 0 = the image frame's scene value (or isotropic)
  bool store = false;
  bool force = false;                   ///< store although the residuals contradict pixel_sigma (audited)
};
struct UsProbeReply {
  UsCalibrationResult result;
  std::vector<std::string> refused;  ///< images left out before the fit, each with its reason (a stamp's lookup)
  double plausibility = 0.0;         ///< sum of the whitened squared residuals
  double plausibility_limit = 0.0;   ///< chi2inv(0.999, 3 n - p)
  bool stored = false;
  std::string message;
};

/// ~calibrate_hand_eye: A_i X = Y B_i (hand_eye.h).
struct HandEyeRequest {
  std::string base_frame, hand_frame, sensor_frame, target_frame;
  std::vector<Stamp> stamps;            ///< per pose: A_i and B_i looked up at it; or
  std::vector<RigidPose> hand_poses;    ///< A_i = T_base_hand_i (offline)
  std::vector<RigidPose> sensor_poses;  ///< B_i = T_sensor_target_i (offline)
  double rotation_weight = 0.0;         ///< m/rad, 0 = 0.1
  /// A pose is refused when the nearest marker sample or joint reading is farther than this from its stamp (s;
  /// 0 = kHandEyeMaxSampleDistance): an answer leaning on interpolation across the robot's motion.
  double max_sample_distance = 0.0;
  std::string x_child_frame;            ///< the child of the stored X edge; "" = see CalibrateHandEye.srv
  bool store = false;
  bool force = false;
};
/// Nearest sample or reading allowed from a hand-eye pose's stamp (s): within one frame of a 30 Hz tracker.
constexpr double kHandEyeMaxSampleDistance = 0.035;
struct HandEyeReply {
  HandEyeResult result;
  /// Poses by stamp: sum over the inlier poses of e_i^T C_i^-1 e_i, C_i the pose's stated error (the marker's and
  /// the chain's covariance at the stamp, seen in the target frame); -1 for offline poses (no stated error).
  double plausibility = -1.0;
  double plausibility_limit = 0.0;   ///< chi2inv(0.999, 6 n - 12)
  std::vector<std::string> refused;  ///< poses left out before the fit, each with its reason
  std::string x_child_frame;         ///< the child of the X edge (stored or not)
  bool stored = false;
  std::string message;
};

/// One ~list_frames row.
struct FrameRow {
  FrameInfo frame;
  std::string topic;  ///< the body's tracker topic ("" for untracked frames)
  EdgeRecord record;  ///< the write path's persistence state of a static edge
};
struct FrameListing {
  std::vector<FrameRow> frames;
  std::vector<std::string> problems;  ///< stored calibrations skipped at start
};

/// The write path's state for /diagnostics.
struct CalibrationHealth {
  bool error = false;  ///< skipped entries, a refused file running on its backup, or audit lines not written
  std::string path;    ///< "" = not persisting
  std::string message;
  std::vector<std::pair<std::string, std::string>> values;
};

}  // namespace surgnav
