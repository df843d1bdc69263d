// Scene configuration: frames, tracked bodies, static edges, watches, the calibration file.
//
// A scene YAML (config/default_scene.yaml is the reference) is parsed into the plain structs below and
// validated once, at load: an unknown key, an unknown parent, a duplicate frame, a second parent, a loop, a
// bad covariance, an unknown message type, a bad confidence, a non-unit quaternion, a negative max_age ...
// throw ConfigError whose message names the entry, e.g.
//   scene 'default_scene.yaml': tracked body 'pointer': unknown message type 'PoseArray' (expected
//   PoseStamped, TransformStamped or PoseWithCovarianceStamped)
// ROS-free (yaml-cpp and Eigen only). Units: metres, radians, seconds (REP 103); a tracker that reports
// millimetres declares unit_scale: 0.001 and is converted once, at the ROS boundary.
//
// Schema (every key optional unless marked required; unknown keys are refused):
//
//   frames:                      # frames that are not the child of a tracked body or static edge (roots),
//     - name: tracker            # or any frame, to state its parent explicitly (checked against the edge)
//       parent: ""               # empty / absent = a root
//   devices:                     # clocks (CONVENTIONS.md section 9; doc/time.md): graph time = stamp + clock_offset
//     - name: tracker2           # required, [A-Za-z][A-Za-z0-9_]*; a body or chain names it with `device:`
//       clock_offset: 0.0        # s, |.| <= 10; a stored ~calibrate_time_offset replaces it
//       clock_offset_sigma: 0.0  # s, >= 0: how well the offset is known
//       stamp_jitter: 0.0        # s, >= 0: the spread of one stamp around its true time
//                                # A sample's time uncertainty sigma_t^2 = clock_offset_sigma^2 + stamp_jitter^2
//                                # adds V sigma_t^2 V^T (V the body's velocity) to its covariance.
//   tracked_bodies:
//     - frame: pointer           # required; the body frame (child of the tracked edge)
//       parent: tracker          # required; the tracker frame (header.frame_id of the messages)
//       device: tracker          # its clock (default: the parent frame's name, offset 0 unless declared)
//       topic: /ndi/pointer      # required
//       message_type: PoseStamped  # PoseStamped | TransformStamped | PoseWithCovarianceStamped | PoseArray
//       index: 0                 # PoseArray only (required there): the body's position in the array
//       frame_id: tracker        # expected header.frame_id of the messages; default = parent. An empty or
//                                # slash-prefixed frame_id ("" or "/tracker", as older drivers send) is taken
//                                # as this frame and counted in /diagnostics
//       max_age: 0.2             # s, > 0; newest sample older than this = STALE
//       unit_scale: 1.0          # > 0; message translation * unit_scale = metres (0.001 for mm)
//       max_distance: 10.0       # m, > 0; a body farther from the tracker is refused (millimetres in a metre scene)
//       fit_error_topic: /atracsys/pointer/registration_error   # optional std_msgs/Float64, the driver's RMS
//                                # marker-fit residual (m): markers FLE = max(fle_rms, sqrt(N/(N-2)) fit_error)
//       error_model:             # required
//         type: markers          # fixed | message | markers
//         # fixed:   covariance: [36 numbers] (row-major, [dx dy dz drx dry drz] in the parent frame,
//         #          doc/conventions.md section 3) or sigmas: [6 numbers] (m, rad; diagonal), optional bounds: [6]
//         # message: the PoseWithCovarianceStamped's own covariance (needs that message type)
//         # markers: markers: [[x, y, z], ...] (body frame, m, >= 3, not collinear) and either
//         #          fle_rms: 0.00025 (3-D RMS per marker, m: per-axis sigma = fle_rms / sqrt(3)) or
//         #          fle_sigma: (per-axis sigma, m) or marker_covariances: [[9 numbers], ...] (m^2, row-major, in the
//         #          TRACKER (parent) frame, as body_error_model.h takes them); fit: svd | ml, how the tracker
//         #          fits the pose (default svd: the unweighted SVD fit of every optical tracker; ml = the
//         #          covariance-weighted maximum-likelihood fit)
//   static_edges:
//     - parent: pointer          # required
//       child: pointer_tip       # required
//       translation: [0, 0, -0.15]        # m, default 0
//       quaternion: [0, 0, 0, 1]          # x y z w (Hamilton, unit within 1e-3, then normalised) or
//       rpy: [0, 0, 0]                    # rad, R = Rz(yaw) Ry(pitch) Rx(roll); not both; default identity
//       covariance: [36] | sigmas: [6]    # as for a fixed error model; default 0 (exact)
//       bounds: [6]                       # optional worst-case bounds (m, rad), each >= 0
//       placeholder: false                # true = stands in until a calibration/registration replaces it
//       image:                            # the child is an ultrasound image frame (doc/ultrasound.md)
//         pixel_spacing: [8.0e-5, 7.4e-5]       # required, m/pixel along x (columns) and y (rows), > 0
//         pixel_spacing_sigma: [0.0, 0.0]       # m/pixel, >= 0
//         elevation_sigma: 0.0                  # m, >= 0: beam thickness (out-of-plane) standard deviation
//   watches:
//     - name: pointer_tip_in_ct  # required, [A-Za-z][A-Za-z0-9_]* (also the ~<name>/pose topic)
//       target: ct               # required, a known frame
//       source: pointer_tip      # required, a known frame
//       point: [0, 0, 0]         # m, in the source frame
//       confidence: 0.95         # in (0, 1)
//       mode: on_update          # on_update | rate
//       rate: 0                  # Hz; required > 0 for mode rate; with on_update, > 0 = also at this rate
//       pixel: false             # true: point is (u, v, 0) in pixels of the source, an image frame
//       igtl_name: PointerTipToCt  # OpenIGTLink device name (surgnav_igtl_bridge, doc/slicer.md): 1..20 of
//                                  # [A-Za-z0-9_]; default CamelCase <Source>To<Target>, refused by the
//                                  # bridge when that is longer than 20
//   kinematic_chains:            # robot-held tools (kinematic_edges.h)
//     - name: arm                # required, [A-Za-z][A-Za-z0-9_]*
//       parent: tracker          # required, the scene frame the robot base (root_link) is attached to
//       urdf_file: urdf/arm.urdf # the robot's URDF (relative to the scene file), or
//       urdf_param: /robot_description   # a ROS parameter holding it (read by the node)
//       root_link: base_link     # required; every link root_link .. tip_link becomes a frame
//       tip_link: tool0          # required
//       joint_states_topic: /joint_states  # required, sensor_msgs/JointState (names matched, any order)
//       device: arm              # its clock (default: the chain's name)
//       max_age: 0.2             # s, > 0
//       limit_tolerance: 0.01    # rad or m, >= 0: a joint beyond its URDF limits by more = OUT_OF_LIMITS
//       translation / quaternion | rpy / covariance | sigmas / bounds / placeholder   # T_parent_root_link, as a
//                                # static edge (default identity, exact); placeholder: a base registration to come
//       joint_errors:            # per joint, all optional
//         shoulder_pan_joint: {sigma_position: 0.0005, sigma_origin: [dx, dy, dz, drx, dry, drz]}
//                                # rad or m about / along the axis; origin errors m, rad in the joint's parent link
//   consistency_checks:          # redundant paths tested live (doc/conventions.md section 8, consistency_check.h)
//     - name: second_reference   # required, [A-Za-z][A-Za-z0-9_]*
//       frame_a: patient_ref     # required, known frames: T_a_b is captured (~capture_relation) and tested
//       frame_b: patient_ref2
//       confidence: 0.99         # in (0, 1); consistent while d2 <= chi2inv(confidence, 6)
//       guards: [pointer_tip_in_ct]   # watches invalid (INCONSISTENT) while the check fails
//   calibration_file: ~/.ros/surgnav/calibration.yaml   # "" = no persistence; "~/" = $HOME; a relative
//                                                       # path is relative to the scene file's directory
//   locked: false                # true = start write-protected (~lock; every write service refuses)
//   bound_sigmas: 3              # k in b_i = k sigma_i (doc/conventions.md section 4), > 0
//   interpolation:               # the time rules (doc/conventions.md section 5)
//     max_gap: 0.5               # s, largest gap between two samples interpolated across (> 0)
//     extrapolation_tolerance: 0.005  # s, how far outside a buffer a query may fall (>= 0)
//     max_rotation_warning: 0.1745    # rad, warn when interpolating across more than this (> 0)
//     buffer_duration: 10.0      # s, history kept per tracked edge (> 0)
//     future_tolerance: 0.5      # s, samples stamped further ahead of the ROS clock are refused (>= 0)
//     time_jump_tolerance: 1.0   # s, the ROS clock going back by more clears the tracked buffers (>= 0)
//
// The frames form a forest: every frame has at most one parent, every parent is a declared frame (a frames
// entry or the child of an edge), and no chain of parents loops. Frames are reported in tree order.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/static_edge.h"
#include "surgnav/core/types.h"

namespace YAML {
class Node;
}

namespace surgnav {

/// Message type a tracked body's topic carries (header.frame_id = tracker frame).
enum class TrackerMessageType { PoseStamped, TransformStamped, PoseWithCovarianceStamped, PoseArray };
/// "PoseStamped", "TransformStamped", "PoseWithCovarianceStamped", "PoseArray".
std::string toString(TrackerMessageType type);

/// How a tracked body's pose covariance is obtained.
enum class BodyErrorModelType {
  Fixed,    ///< a configured 6x6 covariance (message convention)
  Message,  ///< the covariance carried by each PoseWithCovarianceStamped
  Markers,  ///< from the marker geometry and the marker FLE (body_error_model.h)
};
/// "fixed", "message", "markers".
std::string toString(BodyErrorModelType type);

struct BodyErrorModelConfig {
  BodyErrorModelType type = BodyErrorModelType::Fixed;
  /// Fixed: covariance of T_parent_body in the PUBLIC message convention (doc/conventions.md section 3):
  /// row-major over [dx, dy, dz, drx, dry, drz], dt and dtheta in the parent (tracker) frame; m^2, m rad, rad^2.
  Mat6 covariance = Mat6::Zero();
  /// Fixed: optional worst-case bounds per component of the same vector (m, rad).
  std::optional<Vec6> bounds;
  /// Markers: marker positions in the body frame (m).
  std::vector<Vec3> markers;
  /// Markers: 3x3 FLE covariance of each marker in the TRACKER (parent) frame (m^2), same order as markers,
  /// as markerBodyErrorModel() takes them. Always filled when type == Markers (from fle_rms, fle_sigma or
  /// marker_covariances); isotropic when fle_rms or fle_sigma was given.
  std::vector<Mat3> marker_covariances;
  /// Markers: 3-D RMS FLE per marker as configured (m), sqrt(trace) of the mean marker covariance.
  double fle_rms = 0.0;
  /// Markers: how the tracker fits the pose (the covariance follows from it).
  BodyFitType fit = BodyFitType::UnweightedSvd;
};

/// One `devices:` entry: a tracker, a second tracker, a robot's joint-state source, each with one clock
/// (CONVENTIONS.md section 9). Graph time = device stamp + clock_offset; the time uncertainty of a sample is
/// sigma_t^2 = clock_offset_sigma^2 + stamp_jitter^2 (the motion term of tracked_buffer.h).
struct DeviceConfig {
  std::string name;                 ///< [A-Za-z][A-Za-z0-9_]*
  double clock_offset = 0.0;        ///< s, |offset| <= kMaxClockOffset
  double clock_offset_sigma = 0.0;  ///< s, >= 0
  double stamp_jitter = 0.0;        ///< s, >= 0
};
/// The largest clock offset a scene or a calibration may set (s): beyond it the clocks are not synchronised at all
/// (another epoch), which an offset does not fix.
constexpr double kMaxClockOffset = 10.0;
/// The largest time uncertainty (s) a device may declare.
constexpr double kMaxTimeSigma = 1.0;

struct TrackedBodyConfig {
  std::string frame;   ///< body frame (child of the tracked edge T_parent_frame)
  std::string parent;  ///< tracker frame
  std::string device;  ///< its device (`devices:`); default: the parent frame's name
  std::string topic;
  TrackerMessageType message_type = TrackerMessageType::PoseStamped;
  int index = -1;            ///< PoseArray: the body's position in the array (>= 0)
  std::string frame_id;      ///< expected header.frame_id of the messages (default: parent)
  double max_age = 0.2;      ///< s, > 0
  double unit_scale = 1.0;   ///< message translation units -> metres
  double max_distance = 10.0;  ///< m: a body farther from the tracker is refused
  std::string fit_error_topic;  ///< std_msgs/Float64 marker-fit residual (m); empty = none
  BodyErrorModelConfig error_model;
};

enum class WatchMode { OnUpdate, Rate };

struct WatchConfig {
  std::string name;
  std::string target;
  std::string source;
  Vec3 point = Vec3::Zero();  ///< in the source frame (m)
  double confidence = 0.95;   ///< in (0, 1)
  WatchMode mode = WatchMode::OnUpdate;
  double rate = 0.0;          ///< Hz; > 0 for Rate; with OnUpdate, > 0 means also publish at this rate
  /// OpenIGTLink device name of the watch's TRANSFORM (1..20 of [A-Za-z0-9_]); empty = the bridge's default.
  std::string igtl_name;
  /// point is (u, v, 0) in pixels of the source frame, an image frame (its static edge has `image:`).
  bool pixel = false;
};

/// Longest OpenIGTLink device name (the header's 20-byte field).
constexpr std::size_t kMaxIgtlNameLength = 20;

/// One `consistency_checks:` entry: the relation T_a_b of two frames reached by redundant paths (a second
/// patient reference, a marker on the table, a checkpoint on the robot), captured once and tested live.
struct ConsistencyCheckConfig {
  std::string name;                 ///< [A-Za-z][A-Za-z0-9_]*
  std::string frame_a, frame_b;     ///< known frames; T_a_b is tested
  double confidence = 0.95;         ///< in (0, 1): consistent while d2 <= chi2inv(confidence, 6)
  std::vector<std::string> guards;  ///< watches made invalid (INCONSISTENT) while the check fails
};

struct InterpolationConfig {
  double max_gap = 0.5;                    ///< s
  double extrapolation_tolerance = 0.005;  ///< s
  double max_rotation_warning = 0.17453292519943295;  ///< rad (10 degrees)
  double buffer_duration = 10.0;           ///< s
  double future_tolerance = 0.5;           ///< s
  double time_jump_tolerance = 1.0;        ///< s
};

struct FrameConfig {
  std::string name;
  std::string parent;  ///< empty for a root
  enum class Kind { Root, Tracked, Static, Joint } kind = Kind::Root;
};

struct SceneConfig {
  /// Every frame, in tree order (each parent before its children), with its resolved parent and kind.
  std::vector<FrameConfig> frames;
  /// Every device: the declared ones, then one per name a body or chain uses that is not declared (offset 0).
  std::vector<DeviceConfig> devices;
  std::vector<TrackedBodyConfig> tracked_bodies;
  std::vector<StaticEdge> static_edges;  ///< provenance.method "config"
  std::vector<WatchConfig> watches;
  /// Robot-held tools: each chain's links are frames (kind Joint); its attachment parent -> root_link is one of
  /// static_edges.
  std::vector<KinematicChainConfig> kinematic_chains;
  std::vector<ConsistencyCheckConfig> consistency_checks;
  std::string calibration_file;  ///< resolved path ("" = no persistence)
  bool locked = false;           ///< start write-protected
  double bound_sigmas = 3.0;
  InterpolationConfig interpolation;
  std::string source_name;       ///< where the scene came from (file path or a caller-given name)

  const FrameConfig* findFrame(const std::string& name) const;
  const TrackedBodyConfig* findTrackedBody(const std::string& frame) const;
  /// The static edge whose child is `child`, or nullptr.
  const StaticEdge* findStaticEdge(const std::string& child) const;
  StaticEdge* findStaticEdge(const std::string& child);
  const WatchConfig* findWatch(const std::string& name) const;
  const DeviceConfig* findDevice(const std::string& name) const;
  /// The image geometry of an image frame (the child of a static edge with `image:`), or nullptr.
  const ImageSpec* findImage(const std::string& frame) const;
};

/// Parses and validates a scene from YAML text. `source_name` names it in error messages; relative
/// calibration_file paths are resolved against `base_dir` (empty = left relative).
/// `urdf_reader` reads kinematic chains given by urdf_param (none: such a chain is refused).
SceneConfig parseSceneConfig(const std::string& yaml_text, const std::string& source_name = "scene",
                             const std::string& base_dir = "", const UrdfParamReader& urdf_reader = nullptr);
/// As above, from an already parsed YAML node (e.g. the node's rosparam tree converted to YAML).
SceneConfig parseSceneConfig(const YAML::Node& root, const std::string& source_name = "scene",
                             const std::string& base_dir = "", const UrdfParamReader& urdf_reader = nullptr);
/// Reads, parses and validates a scene file; relative calibration_file and urdf_file paths resolve against its
/// directory.
SceneConfig loadSceneConfigFile(const std::string& path, const UrdfParamReader& urdf_reader = nullptr);
const KinematicChainConfig* findKinematicChain(const SceneConfig& scene, const std::string& link);

/// Re-checks the structure of a (possibly modified) scene: frames, parents, loops, covariances, watches.
/// Rebuilds `frames` in tree order. Throws ConfigError naming the entry.
void validateSceneConfig(SceneConfig& scene);

/// A multi-line human-readable summary of the resolved scene (for the node's start-up log).
std::string describeScene(const SceneConfig& scene);

/// Expands a leading "~/" with $HOME and resolves a relative path against base_dir (when non-empty).
std::string resolveConfigPath(const std::string& path, const std::string& base_dir);

}  // namespace surgnav
