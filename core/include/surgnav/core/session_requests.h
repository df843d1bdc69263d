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
#include "surgnav/core/time.h"
#include "surgnav/core/types.h"

namespace surgnav {

/// ~lookup: the pose of `source` in `target` at `stamp` (0 = latest common time) with a point of `source`.
struct LookupRequest {
  std::string target, source;
  Stamp stamp;
  Vec3 point = Vec3::Zero();  ///< m in the source frame
  double confidence = 0.0;    ///< 0 = 0.95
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
};
struct RegisterReply {
  RegistrationResult result;
  UncertainTransform stored_transform;  ///< what was stored (the fused estimate when fused)
  bool fused = false, stored = false;
  double d2 = 0.0, d2_threshold = 0.0;  ///< the fuse test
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
