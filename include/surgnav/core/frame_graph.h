// The frame graph: a tree of named frames joined by static edges (calibrations, registrations) and tracked
// edges (a time buffer of tracker samples), with chained queries that carry covariance and worst-case bounds.
//
// Conventions (CONVENTIONS.md sections 2, 3, 5):
// - An edge parent -> child holds T_parent_child (p_parent = T_parent_child * p_child). Every frame has at most
//   one parent, so an edge is named by its child. A tracked edge's parent is the tracker frame, its child the body.
// - Covariances given to and returned by this API are in the public message convention ([dt; dtheta] in the
//   parent frame, ROS order); UncertainTransform holds the internal form. Edges are independent.
// - lookup(target, source, time, point) returns T_target_source, the direction of tf2's lookupTransform.
//
// Time: a plain `Stamp` (double, seconds on whatever clock the tracker stamps with; the ROS layer passes
// ros::Time::toSec()). A double has ~0.24 us resolution at Unix time 1.7e9 s: ample for a 1 kHz tracker.
// Time 0 in a query means "latest common time" (as tf2): the oldest of the newest samples of the tracked
// edges on the chain; a chain without tracked edges is time-independent and reports stamp 0.
//
// The graph clock `now()` is the newest of (every tracked stamp inserted, every setCurrentTime()). The ROS
// layer should call setCurrentTime(ros::Time::now()) so that bodies that stop reporting become STALE.
// All tracked edges and setCurrentTime must use ONE clock (the time-jump rule below compares across edges).
//
// Evaluation of a tracked edge at a query (first failing check wins; the result names the edge and numbers):
//   MISSING        no sample yet, or the sample(s) used (the newest for a query after it) is a "lost" report;
//   STALE          age > max_age, where age = now() - newest stamp for a time-0 query and
//                  age = time - newest stamp for an explicit time after the newest sample;
//   EXTRAPOLATION  time outside [oldest - tol, newest + tol] (tol = extrapolation_tolerance, default 1 ms);
//                  inside the tolerance the end sample is used as is;
//   GAP            the two samples bracketing the time are more than max_interpolation_gap (0.5 s) apart.
//   Otherwise: an exact sample (|time - stamp| <= 1 ns), or interpolation between the bracketing samples with
//   s = (time - t0) / (t1 - t0): translation linear, rotation slerp, and the MESSAGE-convention covariance and
//   bounds interpolated linearly, Sigma = (1-s) Sigma0 + s Sigma1, b = (1-s) b0 + s b1. The bound is exact
//   for the interpolated error (1-s) e0 + s e1 of bounded sample errors; the covariance is that of fully
//   correlated sample errors, an upper bound of the independent case (1-s)^2 Sigma0 + s^2 Sigma1, continuous at
//   the samples, and never below the smaller neighbour.
//
// Buffers: per tracked edge a ring buffer bounded by age (samples older than newest - buffer_duration, default
// 10 s, are dropped) and by count (max_samples). Repeated stamp (within 1 ns of the newest): the new sample
// replaces the newest and a counter increments (never logged here). A sample older than the edge's newest but
// not by more than the time-jump tolerance is dropped and counted (trackers deliver each body in order).
//
// Time jumps: a tracked sample (or setCurrentTime) earlier than now() by more than time_jump_tolerance (1 s)
// means the clock went backwards (a bag restarting under use_sim_time): every tracked buffer is cleared, the
// clock restarts at the new stamp, timeJumps() increments and the call returns InsertResult::TimeJumpCleared so
// the ROS layer can warn once. Static edges survive.
//
// Concurrency (tracker callbacks insert while services and watches read, from several threads):
// - topology_mutex_ (std::shared_mutex) guards the frames, names and edge objects. Lookups, inserts and
//   listings take it SHARED; only structural changes (add/replace/remove an edge, configure a tracked edge,
//   clear on a time jump) take it exclusively.
// - each tracked edge has its own std::shared_mutex for its buffer: inserts lock it exclusively for the copy of
//   one sample; readers lock it shared while they copy out the one or two samples they need.
// So readers never block each other; a writer blocks only readers of its own edge, for a sample copy. Every
// value a reader uses was copied under a lock, so there are no torn reads. The clock is an atomic.
// Lock order: topology, then one edge at a time (never two edge locks at once).
//
// Memo: each reader thread keeps its last successful lookup, tagged with the graph's version (an atomic counter
// bumped after every insert, clock advance, clear or structural change); an identical query on an unchanged
// graph copies it (watches and services re-asking between tracker frames). FrameGraphConfig::memoize_lookups.
//
// Allocation on the non-throwing happy path: no strings and no exceptions. UncertainTransform keeps its error
// sources in a std::vector, so composing allocates a few small vectors; reusing a LookupResult across calls
// reuses its path storage.
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Seconds on the tracker's clock (see the file comment).
using Stamp = double;

/// Index of a frame in the graph. Stable for the graph's lifetime (never reused after removal).
using FrameId = std::int32_t;
constexpr FrameId kNoFrame = -1;

/// Where a static edge came from.
struct StaticProvenance {
  Stamp time = 0.0;          ///< when it was measured (s, tracker/ROS clock; 0 = unknown)
  std::string method;        ///< "pivot", "paired_point", "manual", "config", ...
  int sample_count = 0;      ///< poses or fiducials used
  double residual = 0.0;     ///< fit residual (m RMS; 0 = none)
};

/// Per tracked edge settings (all in seconds except max_samples).
struct TrackedEdgeConfig {
  double max_age = 0.5;                 ///< STALE beyond this age of the newest sample
  double buffer_duration = 10.0;        ///< samples older than newest - buffer_duration are dropped
  std::size_t max_samples = 16384;      ///< hard cap on the buffer (>= 2)
  double max_interpolation_gap = 0.5;   ///< GAP when the bracketing samples are further apart
  double extrapolation_tolerance = 1e-3;///< a query this close outside the buffer uses the end sample
  /// Default covariance of a sample given without one (message convention, m^2 / rad^2).
  Mat6 default_covariance = Mat6::Zero();
  /// Explicit worst-case bounds of a sample's error (message convention, m / rad); none = bound_sigmas * sigma.
  std::optional<Vec6> bounds;
  double bound_sigmas = kDefaultBoundSigmas;
};

/// Graph-wide settings.
struct FrameGraphConfig {
  double time_jump_tolerance = 1.0;  ///< s; a stamp this much older than now() clears the tracked buffers
  /// Per-thread memo of the last successful lookup: the same query (frames, time, point, confidence) on an
  /// unchanged graph (no sample, clock advance or structural change since) returns the memoized result.
  bool memoize_lookups = true;
};

/// One tracker sample of T_tracker_body.
struct TrackedSample {
  Stamp stamp = 0.0;
  bool valid = false;              ///< false: the tracker reported the body lost
  Quat q = Quat::Identity();       ///< rotation (unit)
  Mat3 R = Mat3::Identity();       ///< the same rotation as a matrix
  Vec3 t = Vec3::Zero();           ///< m
  Mat6 covariance = Mat6::Zero();  ///< message convention
};

enum class EdgeKind { None, Static, Tracked };

enum class LookupStatus {
  Ok,
  InvalidArgument,  ///< empty frame name, NaN point, confidence outside (0, 1), NaN time
  UnknownFrame,
  NotConnected,
  Stale,
  Missing,
  Extrapolation,
  Gap,              ///< bracketing samples further apart than max_interpolation_gap
};
const char* toString(LookupStatus status);

enum class InsertResult { Inserted, RepeatedStampReplaced, DroppedOutOfOrder, TimeJumpCleared };

/// What a lookup returns. Valid only when status == Ok (a result is never valid when any edge of its chain
/// is not). On failure, the offending edge (child and parent frames) and the numbers are filled in.
struct LookupResult {
  LookupStatus status = LookupStatus::Ok;
  bool ok() const { return status == LookupStatus::Ok; }

  UncertainTransform T_target_source;  ///< pose of source in target, with covariance and error sources
  PointErrorReport point;              ///< the query point in the target frame, its covariance and figures
  std::vector<FrameId> path;           ///< frames walked source ... common ancestor ... target (names: pathNames)
  Stamp stamp = 0.0;                   ///< the time every tracked edge was evaluated at (0: static chain)

  // Failure details (meaningful for the matching status only).
  FrameId offending_child = kNoFrame;   ///< the edge at fault (its child frame), or the unknown/unconnected frame
  FrameId offending_parent = kNoFrame;
  double age = 0.0;                     ///< STALE: age of the newest sample (s)
  double max_age = 0.0;                 ///< STALE
  Stamp requested_time = 0.0;           ///< EXTRAPOLATION / GAP / STALE: the time asked for
  Stamp available_begin = 0.0;          ///< EXTRAPOLATION / GAP: the buffered range (GAP: the bracketing pair)
  Stamp available_end = 0.0;
  std::string message;                  ///< empty on success; formatted only on failure
};

/// One row of listFrames().
struct FrameInfo {
  std::string name;
  std::string parent;         ///< empty for a root
  EdgeKind kind = EdgeKind::None;
  Stamp newest_stamp = 0.0;   ///< tracked: newest sample (0 when none); static: provenance time
  double age = 0.0;           ///< tracked: now() - newest_stamp
  bool valid = true;          ///< tracked: has a newest sample that is valid and not stale
  std::size_t sample_count = 0;
};

/// A static edge for publication (/tf_static) and persistence.
struct StaticEdgeInfo {
  std::string parent, child;
  UncertainTransform T_parent_child;
  Mat6 covariance = Mat6::Zero();  ///< message convention, as given
  std::optional<Vec6> bounds;
  StaticProvenance provenance;
};

/// A tracked edge for publication (/tf) and diagnostics.
struct TrackedEdgeInfo {
  std::string parent, child;
  TrackedEdgeConfig config;
  std::optional<TrackedSample> newest;
  std::size_t sample_count = 0;
  std::uint64_t repeated_stamps = 0;
  std::uint64_t dropped_out_of_order = 0;
};

class FrameGraph {
 public:
  explicit FrameGraph(FrameGraphConfig config = {});
  ~FrameGraph();
  FrameGraph(const FrameGraph&) = delete;
  FrameGraph& operator=(const FrameGraph&) = delete;

  // ----- frames and edges (throw InvalidInputError / UnknownFrameError / TreeStructureError) -----
  /// Adds a frame without a parent (a root). No-op when it exists.
  FrameId addFrame(const std::string& name);
  /// The id of a frame, or kNoFrame.
  FrameId frameId(const std::string& name) const;
  /// The name of a frame id (also of a removed frame). Throws UnknownFrameError for an id never issued.
  std::string frameName(FrameId id) const;
  bool hasFrame(const std::string& name) const;

  /// Adds the static edge parent -> child (frames created when new). TreeStructureError naming both frames when
  /// child already has a parent or when parent is child or a descendant of child (a loop).
  void addStatic(const std::string& parent, const std::string& child, const UncertainTransform& T_parent_child,
                 const StaticProvenance& provenance = {});
  /// As addStatic from R, t and a message-convention covariance (validated; InvalidInputError names the edge).
  void addStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                 const Mat6& covariance = Mat6::Zero(), const std::optional<Vec6>& bounds = std::nullopt,
                 const StaticProvenance& provenance = {});
  /// Replaces the static edge of child (a re-registration), possibly under a new parent (loop-checked).
  /// TreeStructureError when child has no edge or a tracked one (the tracker owns it).
  void replaceStatic(const std::string& parent, const std::string& child, const UncertainTransform& T_parent_child,
                     const StaticProvenance& provenance = {});
  void replaceStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                     const Mat6& covariance = Mat6::Zero(), const std::optional<Vec6>& bounds = std::nullopt,
                     const StaticProvenance& provenance = {});

  /// Declares the tracked edge tracker -> body (frames created when new), or reconfigures it (the buffer is
  /// kept). TreeStructureError when body has another parent or a static edge, or on a loop.
  void setTracked(const std::string& tracker, const std::string& body, const TrackedEdgeConfig& config = {});

  /// Removes the edge parent -> child (child becomes a root). TreeStructureError naming both when there is no
  /// such edge.
  void removeEdge(const std::string& parent, const std::string& child);

  // ----- tracker input (thread-safe against lookups and other inserts) -----
  /// One sample of T_tracker_body for the tracked edge of `body`. covariance: message convention, none = the
  /// edge's default (cheapest: validated once in setTracked). A given covariance is validated with
  /// checkCovariance unless it equals the last one that passed on this edge. A NaN/Inf pose marks the edge MISSING at that stamp and then throws InvalidInputError
  /// naming the body and field; a non-orthonormal rotation or bad covariance throws without changing the edge.
  /// UnknownFrameError / TreeStructureError when body has no tracked edge.
  InsertResult addTrackedSample(const std::string& body, Stamp stamp, const Mat3& R_tracker_body,
                                const Vec3& t_tracker_body, const std::optional<Mat6>& covariance = std::nullopt);
  InsertResult addTrackedSample(const std::string& body, Stamp stamp, const Quat& q_tracker_body,
                                const Vec3& t_tracker_body, const std::optional<Mat6>& covariance = std::nullopt);
  /// The tracker reported the body lost at `stamp`: the edge is MISSING until a newer valid sample.
  InsertResult markMissing(const std::string& body, Stamp stamp);

  /// Advances the graph clock (ROS layer: ros::Time::now()). Backwards by more than the tolerance: time jump.
  InsertResult setCurrentTime(Stamp now);
  Stamp now() const { return now_.load(std::memory_order_acquire); }
  /// How many times a backwards time jump cleared the tracked buffers.
  std::uint64_t timeJumps() const { return time_jumps_.load(std::memory_order_relaxed); }
  /// Repeated stamps over all tracked edges.
  std::uint64_t repeatedStamps() const;

  // ----- queries -----
  /// Non-throwing: fills `out` (status, transform, point report, path, stamp; details and message on failure).
  /// time 0 = latest common time. confidence in (0, 1). Never throws for bad arguments (InvalidArgument).
  void tryLookup(const std::string& target, const std::string& source, Stamp time, const Vec3& point_source,
                 double confidence, LookupResult& out) const noexcept;
  LookupResult tryLookup(const std::string& target, const std::string& source, Stamp time = 0.0,
                         const Vec3& point_source = Vec3::Zero(),
                         double confidence = kDefaultConfidence) const noexcept;
  /// Throwing twin: the result on success, else UnknownFrameError, NotConnectedError, StaleDataError,
  /// MissingDataError, ExtrapolationError (EXTRAPOLATION and GAP) or InvalidInputError with the message.
  LookupResult lookup(const std::string& target, const std::string& source, Stamp time = 0.0,
                      const Vec3& point_source = Vec3::Zero(), double confidence = kDefaultConfidence) const;
  /// Throws the typed error matching a failed result (no-op for Ok).
  static void throwIfFailed(const LookupResult& result);
  /// Names of result.path.
  std::vector<std::string> pathNames(const LookupResult& result) const;

  // ----- listing and accessors -----
  std::vector<FrameInfo> listFrames() const;
  std::vector<StaticEdgeInfo> staticEdges() const;
  std::vector<TrackedEdgeInfo> trackedEdges() const;
  /// The kind of the edge whose child is `frame` (None for a root). UnknownFrameError for an unknown frame.
  EdgeKind edgeKind(const std::string& frame) const;
  /// A copy of the buffered samples of the tracked edge of `body`, oldest first.
  std::vector<TrackedSample> trackedSamples(const std::string& body) const;

 private:
  struct TrackedBuffer;
  struct Frame;

  FrameId findFrameLocked(const std::string& name) const;
  FrameId getOrAddFrameLocked(const std::string& name);
  void checkTreeEdgeLocked(FrameId parent, FrameId child) const;
  void setStaticImpl(const std::string& parent, const std::string& child, const UncertainTransform& T,
                     const Mat6& covariance, const std::optional<Vec6>& bounds, const StaticProvenance& prov,
                     bool replace);
  InsertResult insertSample(const std::string& body, TrackedSample sample, bool check_covariance);
  bool advanceClock(Stamp stamp);  // false when stamp is a backwards jump
  void clearTrackedBuffersLocked(Stamp new_now);
  /// After every mutation (release): the lookup memo keys on this.
  void bumpVersion() { version_.fetch_add(1, std::memory_order_acq_rel); }

  FrameGraphConfig config_;
  std::uint64_t serial_;
  mutable std::shared_mutex topology_mutex_;
  std::vector<std::unique_ptr<Frame>> frames_;
  std::unordered_map<std::string, FrameId> ids_;
  std::atomic<Stamp> now_{0.0};
  std::atomic<std::uint64_t> time_jumps_{0};
  std::atomic<std::uint64_t> version_{0};
};

}  // namespace surgnav
