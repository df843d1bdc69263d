// The navigation session: everything the node does, without ROS (the node is to the session what tf2_ros::Buffer
// is to tf2::BufferCore). It owns the frame graph, the write path (calibration store), the devices with their
// tracked bodies, the kinematic chains, the consistency monitor, the watches with their publishing rules and the
// live pivot collection, and offers the domain operations:
// - input (the tracker thread): ingest(body, message), ingestJointState(chain, ...), tick(now). What is to be
//   published goes to the SessionListener, in order: a consistency check before the watches it guards, then each
//   on_update watch whose last chain holds the updated frame (every watch until its chain was walked once);
// - queries and writes (any thread): lookup, register (and fuse), calibrate a pivot, set a transform, list, save,
//   lock, health;
// - waits (the long-call threads): collect a point, verify a landmark, capture a relation. Each takes a still window
//   through a Clock, so gtests run them with a fake clock.
//
// Rules it applies (the node has none of its own):
// - watches: watch_rules.h (published on an update of the chain, on a rate tick, on any change of validity or
//   status; stamps never decrease; one valid message per stamp). A guarded watch is INCONSISTENT while one of its
//   consistency checks fails. A backwards time jump (a bag restarting) clears the tracked buffers and starts the
//   watches' ordering over;
// - still windows: a latest lookup per new chain stamp; UNKNOWN_FRAME, NOT_CONNECTED, INVALID_ARGUMENT and
//   UNCALIBRATED end the wait at once (they do not go away by waiting); any other failure (STALE, MISSING, ...)
//   breaks the window; the wait ends after `timeout` of session time, or of wall time plus 2 s when the session
//   clock stops (a bag that ended);
// - requests: at most kMaxRequestItems points / poses / weights / targets, durations in (0, kMaxDuration] s, at most
//   kMaxLongCalls waits at once; every refusal is a typed surgnav::Error whose message names the field or frame;
// - fuse: only with store, with a stored (not placeholder) registration of the same edge, and only when the two
//   agree (d2 <= chi2inv(0.95, 6)); a capture stores a relation only when it held still (translation spread
//   <= kCaptureMaxTranslationSpread, rotation spread <= kCaptureMaxRotationSpread).
//
// Threads: input and tick on one thread (the watches' state is touched only there); everything else from any
// thread (the graph, the store, the bodies' counters, the monitor's expectations and the pivot collection are
// thread-safe).
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency_check.h"
#include "surgnav/core/device.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/session_requests.h"
#include "surgnav/core/tracked_body.h"
#include "surgnav/core/watch_rules.h"

namespace surgnav {

/// The time source of the session's waits: the session clock (ROS time, sim time under playback) and a monotonic
/// wall clock that bounds a wait when the session clock stops. The node gives ROS's; gtests a fake one.
class Clock {
 public:
  virtual ~Clock() = default;
  virtual Stamp now() = 0;
  virtual double wallSeconds() = 0;
  /// Waits a little (s); false when the process is shutting down.
  virtual bool sleep(double seconds) = 0;
};

enum class LogLevel { Info, Warn, Error };

/// One watch as the session keeps it (touched only by the input thread).
struct SessionWatch {
  std::size_t index = 0;           ///< in scene order
  WatchConfig config;
  LookupResult result;             ///< the last evaluation (reused: no allocation per evaluation)
  std::vector<FrameId> last_path;  ///< the chain at the last successful evaluation
  WatchGate gate;
};

/// Where the session's output goes: the node publishes it, a gtest records it.
class SessionListener {
 public:
  virtual ~SessionListener() = default;
  /// A watch's result to publish (ErrorBound; pose and markers too when valid). Input thread, in order.
  virtual void watchUpdated(const SessionWatch& watch) = 0;
  /// A consistency check evaluated on an update of its chain, or whose status changed. Input thread.
  virtual void checkUpdated(const CheckState& check) = 0;
  /// An accepted tracker sample of body `index` (scene order) at graph time `stamp` (/tf). Input thread.
  virtual void bodySample(std::size_t index, const TrackedBodyConfig& body, Stamp stamp,
                          const RigidPose& T_parent_body) = 0;
  /// An accepted joint state: the exact link poses T_parent_child at its stamp (/tf). Input thread.
  virtual void chainSample(const KinematicChainEdges& chain, Stamp stamp,
                           const std::vector<std::pair<const ChainJoint*, RigidPose>>& links) = 0;
  /// Every static (non-placeholder) edge after a change of the write path (/tf_static): any thread, under the
  /// write path's lock, one call at a time.
  virtual void staticEdgesChanged(const std::vector<StaticEdge>& edges) = 0;
  /// Something a user should read in the log (any thread).
  virtual void log(LogLevel level, const std::string& text) = 0;
};

class NavigationSession {
 public:
  /// Largest number of poses, points, weights or targets in one request.
  static constexpr std::size_t kMaxRequestItems = 100000;
  /// Longest wait of a service (durations and timeouts), s.
  static constexpr double kMaxDuration = 60.0;
  /// Waits (collect_point, verify_point, capture_relation) running at once.
  static constexpr int kMaxLongCalls = 4;
  /// set_transform: the largest translation (m, as a tracked body's default max_distance) and the most frames.
  static constexpr double kMaxStaticTranslation = 10.0;
  static constexpr std::size_t kMaxFrames = 1000;
  /// A captured relation is stored only when it held this still over its window (RMS, m and rad).
  static constexpr double kCaptureMaxTranslationSpread = 1e-3;
  static constexpr double kCaptureMaxRotationSpread = 0.01;
  /// verify_point's still window: motion up to max(this, kVerifyMotionFactor x the chain's predicted RMS), m. (A
  /// fixed 0.5 mm never completed a window with a Polaris-class pointer, whose tip in CT jitters by ~0.65 mm RMS.)
  static constexpr double kVerifyMinMotion = 0.5e-3;
  static constexpr double kVerifyMotionFactor = 2.0;

  /// Builds the graph of a validated scene. `calibration_path` "" = no persistence; `saver` as CalibrationStore's.
  /// The listener must outlive the session. Throws what the graph and the store throw (never for a valid scene).
  NavigationSession(SceneConfig scene, std::string calibration_path, SessionListener& listener,
                    CalibrationStore::Saver saver = nullptr);
  ~NavigationSession();
  NavigationSession(const NavigationSession&) = delete;
  NavigationSession& operator=(const NavigationSession&) = delete;

  /// Loads the calibration file (what fits the scene is applied, the rest skipped and reported), arms the
  /// consistency checks with their stored relations and announces the static edges. Logs what it did. Throws
  /// ConfigError only when neither the file nor a backup loads.
  void start();

  const SceneConfig& scene() const { return scene_; }
  const std::string& calibrationPath() const { return calibration_path_; }
  FrameGraph& graph() { return *graph_; }
  const FrameGraph& graph() const { return *graph_; }
  CalibrationStore& store() { return *store_; }
  std::size_t bodyCount() const { return bodies_.size(); }
  const TrackedBody& body(std::size_t i) const { return *bodies_[i]; }
  std::size_t deviceCount() const { return devices_.size(); }
  const Device& device(std::size_t i) const { return *devices_[i]; }
  /// The device of a tracked body / kinematic chain (scene order).
  const Device& bodyDevice(std::size_t body) const { return *body_device_[body]; }
  std::size_t chainCount() const { return chains_.size(); }
  const KinematicChainEdges& chain(std::size_t i) const { return *chains_[i]; }
  std::size_t watchCount() const { return watches_.size(); }
  const SessionWatch& watch(std::size_t i) const { return watches_[i]; }
  const ConsistencyMonitor& monitor() const { return *monitor_; }

  // ----- input (one thread) -----
  /// Follows the session clock (ROS time). A backwards jump beyond the tolerance clears the tracked buffers,
  /// restarts the watches' ordering and logs a warning once per jump.
  void followClock(Stamp now);
  /// One tracker message of body `index` (scene order): the clock (the receive time), the tracker-input rules, the
  /// pivot collection, /tf, then the checks and watches that depend on the body.
  SampleOutcome ingest(std::size_t index, const TrackerMessage& message);
  /// A message refused before the rules (tracked_body.h TrackedBody::refuse).
  void refuse(std::size_t index, SampleOutcome outcome, const std::string& reason);
  void setFitError(std::size_t index, double rms);
  /// One JointState of chain `index` (scene order): its buffer, /tf for its links, the checks and watches.
  JointStateOutcome ingestJointState(std::size_t index, Stamp stamp, const std::vector<std::string>& names,
                                     const std::vector<double>& positions, Stamp receive_time);
  /// The clock tick: follows `now`, evaluates every check and every watch (published only on a change of validity
  /// or status, so a body that stops reporting goes STALE on the watches without a sample).
  void tick(Stamp now);
  /// A rate watch's tick: evaluated and published.
  void evaluateWatch(std::size_t index, bool publish);

  // ----- queries and writes (any thread; each throws a surgnav::Error naming the problem) -----
  LookupResult lookup(const LookupRequest& request) const;
  RegisterReply registerPoints(const RegisterRequest& request, const std::string& caller);
  PivotReply calibratePivot(const PivotRequest& request, const std::string& caller);
  /// set_transform: the edge through the write path; returns its message.
  std::string setTransform(StaticEdge edge, bool store, const std::string& caller);
  FrameListing listFrames() const;
  std::string saveCalibration(const std::string& caller);
  std::string setLocked(bool locked, const std::string& caller);

  /// ~calibrate_us_probe (images by stamp: the probe looked up at each, an image refused with its reason).
  UsProbeReply calibrateUsProbe(const UsProbeRequest& request, const std::string& caller);
  /// ~calibrate_hand_eye (poses by stamp: both looked up at each; a stale marker or joint state refuses the pose).
  HandEyeReply calibrateHandEye(const HandEyeRequest& request, const std::string& caller);

  // ----- waits (long-call threads) -----
  /// ~calibrate_time_offset: records `duration` s of both bodies (or takes the buffered samples), aligns their
  /// principal-axis signals (temporal_calibration.h) and, with store, stores the device's new offset through the
  /// write path and applies it (its bodies' and chains' buffered samples move with the offset).
  TimeOffsetReply calibrateTimeOffset(const TimeOffsetRequest& request, const std::string& caller, Clock& clock);
  CollectReply collectPoint(const CollectRequest& request, Clock& clock);
  VerifyReply verifyPoint(const VerifyRequest& request, Clock& clock);
  CaptureReply captureRelation(const CaptureRequest& request, const std::string& caller, Clock& clock);

  // ----- health (/diagnostics) -----
  /// Every body's health with its edge's own state and age filled in.
  std::vector<BodyHealth> bodyHealth() const;
  std::vector<ChainHealth> chainHealth() const;
  CalibrationHealth calibrationHealth() const;

 private:
  struct LongCall;  // a slot of kMaxLongCalls, released on every way out

  /// Evaluates the checks an update of `frames` can change (all when empty) and reports them.
  void evaluateChecks(const std::vector<FrameId>* frames, FrameId frame);
  /// Re-evaluates the on_update watches whose chain holds `frame` (or one of `frames`).
  void onFramesUpdated(const std::vector<FrameId>* frames, FrameId frame);
  /// A latest lookup of target <- source sampled at every new stamp until `on_sample` says the window is complete
  /// (see the header); throws InvalidInputError naming the frames and the last problem on timeout.
  template <class OnSample, class OnBreak>
  void acquireWindow(const std::string& what, const std::string& target, const std::string& source, const Vec3& point,
                     double confidence, double timeout, Clock& clock, OnSample&& on_sample, OnBreak&& on_break);
  StillWindow::Average collectStill(const std::string& what, const std::string& tip, const std::string& reference,
                                    const Vec3& point, double duration, double max_motion, double timeout, Clock& clock);
  /// The metric point and its covariance (image frame) of a pixel (u, v, 0) of an image frame; false with the
  /// problem when the frame has no image geometry or the pixel is bad.
  bool pixelPoint(const std::string& image_frame, const Vec3& pixel, Vec3& point, Mat3& covariance,
                  std::string& problem) const;
  /// The device called `name`, or nullptr.
  Device* findDevice(const std::string& name);
  /// The index of the tracked body of `frame` (bodyCount() when none).
  std::size_t findBody(const std::string& frame) const;
  /// Records the positions of tracked bodies while a time-offset calibration collects (input thread adds).
  struct Recording;
  void record(std::size_t body, Stamp stamp, const RigidPose& T);
  /// The write path; throws Error(message) when refused.
  std::string write(const std::string& service, const std::string& caller, const StaticEdge& edge, bool store);

  SceneConfig scene_;
  std::string calibration_path_;
  SessionListener& listener_;
  std::unique_ptr<FrameGraph> graph_;
  std::unique_ptr<CalibrationStore> store_;
  std::vector<std::unique_ptr<Device>> devices_;
  std::vector<std::unique_ptr<TrackedBody>> bodies_;
  std::vector<FrameId> body_frames_;
  std::vector<Device*> body_device_, chain_device_;
  std::unique_ptr<Recording> recording_;
  std::vector<std::shared_ptr<KinematicChainEdges>> chains_;
  std::vector<std::vector<FrameId>> chain_frames_;  // per chain: its link frames
  std::unique_ptr<ConsistencyMonitor> monitor_;
  std::vector<SessionWatch> watches_;
  PivotCollector pivot_;
  std::atomic<int> long_calls_{0};
  std::uint64_t reported_time_jumps_ = 0;  // input thread
};

}  // namespace surgnav
