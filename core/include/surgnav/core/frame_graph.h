// The frame graph: a tree of named frames joined by static edges (calibrations, registrations), placeholder
// edges (structure only, until registered), tracked edges (a time buffer of tracker samples, tracked_buffer.h)
// and joint edges (a robot's joints, driven by one buffer of joint readings per kinematic chain), with chained
// queries that carry covariance and worst-case bounds.
//
// Conventions (doc/conventions.md sections 2, 3, 5):
// - An edge parent -> child holds T_parent_child (p_parent = T_parent_child * p_child). Every frame has at most
//   one parent, so an edge is named by its child. A tracked edge's parent is the tracker frame, its child the body.
// - Covariances given to and returned by this API are in the public message convention ([dt; dtheta] in the
//   parent frame, ROS order); UncertainTransform holds the internal form. Edges are independent.
// - lookup(target, source, time, point) returns T_target_source, the direction of tf2's lookupTransform.
//
// Time: a `Stamp` (time.h: integer nanoseconds of the graph's clock, i.e. a device's stamp plus its clock offset;
// the ROS layer passes the message's own nanoseconds, so results carry exactly the stamps of the samples used).
// Time 0 in a query means "latest common time" (as tf2): the oldest of the newest samples of the tracked and
// joint edges on the chain; a chain without them is time-independent and reports stamp 0.
//
// The graph clock now(): with FrameGraphConfig::external_clock (the node: the ROS clock, sim time under
// playback) only setCurrentTime() sets it; otherwise (the core used on its own) it is the newest of every
// stamp inserted and every setCurrentTime(). Latest queries measure age against it. Clock rules:
// - a backwards jump of the clock by more than time_jump_tolerance (a bag restarting under use_sim_time), given
//   to setCurrentTime(), clears every tracked and joint buffer (static edges survive), counts in timeJumps()
//   and returns InsertResult::TimeJumpCleared so the ROS layer can warn once. One body's sample never clears
//   the others: a sample older than its own edge's newest is dropped and counted, and a sample that lags the
//   clock is kept in its own buffer (and is STALE there);
// - with an external clock that is running (now() > 0), a sample stamped more than future_tolerance ahead of it
//   is refused (InsertResult::RejectedFuture), so a wrongly stamped body cannot make the others look old.
//
// Edges: every edge is an EdgeSource (edge_source.h: static, placeholder, tracked, joint), evaluated through that one
// interface. Evaluation of an edge at the query time (tracked_buffer.h has the rules and their order): NO_DATA, MISSING,
// STALE, EXTRAPOLATION, GAP for tracked and joint edges; UNCALIBRATED for a placeholder; otherwise its
// transform. A chain whose figures come out non-finite (a covariance near overflow) is NON_FINITE, never valid.
//
// Concurrency (tracker callbacks insert while services and watches read, from several threads):
// - topology_mutex_ (std::shared_mutex) guards the frames, names and edge objects. Lookups, inserts and
//   listings take it SHARED; only structural changes (add/replace/remove an edge, configure a tracked edge,
//   clear on a time jump) take it exclusively.
// - each buffer has its own std::shared_mutex: inserts lock it exclusively for one sample; readers lock it
//   shared while they evaluate it. So readers never block each other; a writer blocks only readers of its own
//   edge, for one sample. Every value a reader uses is read under a lock: no torn reads. The clock is an atomic.
// - a latest query reads each buffer twice (its newest stamp, then the evaluation at the common time); when
//   the data moved in between so far that the common time left a buffer (a reader descheduled for longer than
//   buffer_duration), the lookup is redone, at most three times.
// Lock order: topology, then one buffer at a time (never two buffer locks at once).
//
// Memo: each reader thread keeps its last successful lookup, tagged with the graph's version (an atomic counter
// bumped after every insert, clock advance, clear or structural change); an identical query on an unchanged
// graph copies it (watches and services re-asking between tracker frames). FrameGraphConfig::memoize_lookups.
//
// Allocation on the non-throwing happy path: none after warm-up for chains of up to ErrorSourceList::kInline
// bounded edges and frame names of up to 15 characters (std::string's small-buffer size); failures format
// their message.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "surgnav/core/edge_source.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/motion.h"
#include "surgnav/core/static_edge.h"
#include "surgnav/core/time.h"
#include "surgnav/core/tracked_buffer.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Index of a frame in the graph. Stable for the graph's lifetime (never reused after removal).
using FrameId = std::int32_t;
constexpr FrameId kNoFrame = -1;

/// Graph-wide settings.
struct FrameGraphConfig {
  double time_jump_tolerance = 1.0;  ///< s; setCurrentTime this far backwards clears the tracked buffers
  /// s; with an external clock, samples stamped further ahead of now() are refused (>= 0).
  double future_tolerance = 0.5;
  /// true: now() is set only by setCurrentTime (the ROS clock); false: inserted stamps advance it too.
  bool external_clock = false;
  /// k in b_i = k sigma_i for static edges given without explicit bounds (doc/conventions.md section 4).
  double bound_sigmas = kDefaultBoundSigmas;
  /// Per-thread memo of the last successful lookup: the same query (frames, time, point, confidence) on an
  /// unchanged graph (no sample, clock advance or structural change since) returns the memoized result.
  bool memoize_lookups = true;
};

enum class LookupStatus {
  Ok,
  InvalidArgument,  ///< empty frame name, NaN point, confidence outside (0, 1), NaN time
  UnknownFrame,
  NotConnected,
  Uncalibrated,     ///< a placeholder edge on the chain (e.g. ct before its registration)
  NoData,           ///< a tracked or joint edge on the chain has no sample yet
  Missing,          ///< the tracker reported a body on the chain lost (NaN pose, stamp 0), or a joint absent
  Stale,
  Extrapolation,
  Gap,              ///< bracketing samples further apart than max_interpolation_gap
  OutOfLimits,      ///< a robot joint on the chain beyond its URDF limits (by more than limit_tolerance)
  NonFinite,        ///< the figures overflowed (a covariance near 1e308): never reported as valid
  /// Set by the node's consistency checks on a guarded watch (consistency_check.h), never by the graph.
  Inconsistent,
};
/// "OK", "INVALID_ARGUMENT", "UNKNOWN_FRAME", "NOT_CONNECTED", "UNCALIBRATED", "NO_DATA", "MISSING", "STALE",
/// "EXTRAPOLATION", "GAP", "OUT_OF_LIMITS", "NON_FINITE", "INCONSISTENT".
const char* toString(LookupStatus status);

/// What a lookup returns. Valid only when status == Ok (a result is never valid when any edge of its chain
/// is not). On failure, the offending edge (child and parent frames) and the numbers are filled in.
struct LookupResult {
  LookupStatus status = LookupStatus::Ok;
  bool ok() const { return status == LookupStatus::Ok; }

  UncertainTransform T_target_source;  ///< pose of source in target, with covariance and error sources
  PointErrorReport point;              ///< the query point in the target frame, its covariance and figures
  std::vector<FrameId> path;           ///< frames walked source ... common ancestor ... target
  std::vector<std::string> path_names; ///< their names, same order
  /// Ok: the time every tracked edge was evaluated at (0: static chain). Failure: the time the chain was judged
  /// at (the requested time, or now() for a latest query), so consumers can order results.
  Stamp stamp;
  /// Largest rotation interpolated across on the chain (rad) and the edge (child) where; a warning (the result
  /// stays valid) when it exceeds that edge's max_rotation_warning: `warning` says so.
  double max_interpolated_rotation = 0.0;
  /// Explicit-time queries: the largest, over the chain's time-dependent edges, of the time between the query and
  /// the edge's nearest sample (s): how far the answer leans on interpolation (0 for latest queries).
  double sample_distance = 0.0;
  std::string warning;

  // Failure details (meaningful for the matching status only).
  FrameId offending_child = kNoFrame;   ///< the edge at fault (its child frame), or the unknown/unconnected frame
  FrameId offending_parent = kNoFrame;
  double age = 0.0;                     ///< STALE: age of the newest sample (s)
  double max_age = 0.0;                 ///< STALE
  Stamp requested_time;                 ///< the time asked for (0 = latest)
  Stamp available_begin;                ///< EXTRAPOLATION / GAP: the buffered range (GAP: the bracketing pair)
  Stamp available_end;
  std::string message;                  ///< empty on success; formatted only on failure
};

/// One row of listFrames().
struct FrameInfo {
  std::string name;
  std::string parent;         ///< empty for a root
  EdgeKind kind = EdgeKind::None;
  Stamp newest_stamp;         ///< tracked / joint: newest sample (0 when none)
  double age = 0.0;           ///< tracked / joint: now() - newest_stamp
  /// The edge's own state: OK, NO_DATA, MISSING, STALE (tracked, joint), UNCALIBRATED (placeholder).
  LookupStatus status = LookupStatus::Ok;
  bool valid() const { return status == LookupStatus::Ok; }
  std::size_t sample_count = 0;
  Provenance provenance;      ///< static and placeholder edges
};

/// A tracked edge for publication (/tf) and diagnostics.
struct TrackedEdgeInfo {
  std::string parent, child;
  TrackedEdgeConfig config;
  std::optional<TrackedSample> newest;
  std::size_t sample_count = 0;
  std::uint64_t repeated_stamps = 0;
  std::uint64_t dropped_out_of_order = 0;
  std::uint64_t rejected_future = 0;
};

class FrameGraph {
 public:
  explicit FrameGraph(FrameGraphConfig config = {});
  ~FrameGraph();
  FrameGraph(const FrameGraph&) = delete;
  FrameGraph& operator=(const FrameGraph&) = delete;

  const FrameGraphConfig& config() const { return config_; }

  // ----- frames and edges (throw InvalidInputError / UnknownFrameError / TreeStructureError) -----
  /// Adds a frame without a parent (a root). No-op when it exists. The name must be valid (frame_name.h).
  FrameId addFrame(const std::string& name);
  /// The id of a frame, or kNoFrame.
  FrameId frameId(const std::string& name) const;
  /// The name of a frame id (also of a removed frame). Throws UnknownFrameError for an id never issued.
  std::string frameName(FrameId id) const;
  bool hasFrame(const std::string& name) const;
  /// Frames ever created (the ids issued, removed ones included).
  std::size_t frameCount() const;

  /// Adds the static (or, with edge.placeholder, placeholder) edge parent -> child (edge.T as it is); frames are
  /// created when new. TreeStructureError naming both frames when child already has a parent or when parent is child
  /// or a descendant of child (a loop; tree_rules.h).
  void addStatic(const StaticEdge& edge);
  /// Replaces the static or placeholder edge of child (a re-registration), possibly under a new parent
  /// (loop-checked; the write path of calibration_store.h allows only the same parent). TreeStructureError when
  /// child has no edge or a tracked or joint one (the tracker / the robot owns it).
  void replaceStatic(const StaticEdge& edge);

  /// Declares the tracked edge tracker -> body (frames created when new), or reconfigures it (the buffer is
  /// kept). TreeStructureError when body has another parent or a static edge, or on a loop.
  void setTracked(const std::string& tracker, const std::string& body, const TrackedEdgeConfig& config = {});

  /// A joint edge parent -> child: joint `index` of a kinematic chain whose buffer of joint readings is `readings`
  /// (shared by the chain's joints). TreeStructureError as for setTracked.
  void setJoint(const std::string& parent, const std::string& child, std::shared_ptr<JointReadings> readings,
                std::size_t index);

  /// Removes the edge parent -> child (child becomes a root). TreeStructureError naming both when there is no
  /// such edge.
  void removeEdge(const std::string& parent, const std::string& child);

  // ----- tracker input (thread-safe against lookups and other inserts) -----
  /// One sample of T_tracker_body for the tracked edge of `body`. covariance: message convention, none = the
  /// edge's default (cheapest: validated once in setTracked). A given covariance is validated with
  /// checkCovariance unless it equals the last one that passed on this edge. A NaN/Inf pose marks the edge
  /// MISSING at that stamp and then throws InvalidInputError naming the body and field; a non-orthonormal
  /// rotation or bad covariance throws without changing the edge. UnknownFrameError / TreeStructureError when
  /// body has no tracked edge. RejectedFuture (nothing inserted) for a stamp ahead of an external clock.
  /// covariance_validated: the caller guarantees that `covariance` is finite, symmetric and PSD (a covariance it
  /// built from an error model it validated once, tracked_body.h), so it is not checked again per sample.
  InsertResult addTrackedSample(const std::string& body, Stamp stamp, const Mat3& R_tracker_body,
                                const Vec3& t_tracker_body, const std::optional<Mat6>& covariance = std::nullopt,
                                bool covariance_validated = false);
  InsertResult addTrackedSample(const std::string& body, Stamp stamp, const Quat& q_tracker_body,
                                const Vec3& t_tracker_body, const std::optional<Mat6>& covariance = std::nullopt,
                                bool covariance_validated = false);
  /// A sample whose pose the caller has already checked (finite, sample.q unit and sample.pose.R its matrix: the
  /// tracker-input rules of tracked_body.h check a driver's quaternion once, with their own tolerance). The
  /// covariance as for the overloads above (covariance_given false = the edge's default).
  /// `sample` is the caller's scratch: the graph may change it (the default covariance, a lost report's stamp).
  /// time_sigma (s) > 0: the sample's time uncertainty, whose motion term its covariance gets (motion.h).
  InsertResult addCheckedSample(const std::string& body, TrackedSample& sample, bool covariance_given,
                                bool covariance_validated, double time_sigma = 0.0);
  /// The velocity of a tracked body from its newest samples (motion.h). UnknownFrameError for a frame without a
  /// tracked edge.
  VelocityEstimate trackedVelocity(const std::string& body) const;
  /// Moves the buffered samples of a tracked body by `seconds` (its device's clock offset changed).
  void shiftTracked(const std::string& body, double seconds);
  /// The tracker reported the body lost at `stamp`: the edge is MISSING until a newer valid sample. A stamp
  /// older than the newest sample (a receive time behind the driver's stamps) is placed just after it.
  InsertResult markMissing(const std::string& body, Stamp stamp);

  /// Sets (external clock) or advances the graph clock. Backwards by more than the tolerance: a time jump.
  InsertResult setCurrentTime(Stamp now);
  Stamp now() const { return now_.load(std::memory_order_acquire); }
  /// The time-jump bookkeeping for sources outside the graph (the joint buffers of kinematic chains): a stamp
  /// this graph would refuse as a future stamp (RejectedFuture), else Inserted after advancing the clock.
  InsertResult admitStamp(Stamp stamp);
  /// How many times a backwards time jump cleared the tracked buffers.
  std::uint64_t timeJumps() const { return time_jumps_.load(std::memory_order_relaxed); }
  /// Repeated stamps over all tracked edges.
  std::uint64_t repeatedStamps() const;
  /// Marks a change made outside the graph that lookups depend on (a joint buffer insert): invalidates memos.
  void bumpVersion() { version_.fetch_add(1, std::memory_order_acq_rel); }

  // ----- queries -----
  /// Non-throwing: fills `out` (status, transform, point report, path, stamp; details and message on failure).
  /// time 0 = latest common time. confidence in (0, 1). Never throws for bad arguments (InvalidArgument).
  /// point_covariance (optional): the point's own covariance in the source frame (m^2), e.g. an ultrasound pixel's
  /// (ImageSpec::pointCovariance); it adds to the point's figures (error_bounds.h).
  void tryLookup(const std::string& target, const std::string& source, Stamp time, const Vec3& point_source,
                 double confidence, LookupResult& out, const Mat3* point_covariance = nullptr) const noexcept;
  LookupResult tryLookup(const std::string& target, const std::string& source, Stamp time = Stamp(),
                         const Vec3& point_source = Vec3::Zero(),
                         double confidence = kDefaultConfidence) const noexcept;
  /// Throwing twin: the result on success, else UnknownFrameError, NotConnectedError, StaleDataError,
  /// MissingDataError (MISSING, NO_DATA), ExtrapolationError (EXTRAPOLATION and GAP), UncalibratedError or
  /// InvalidInputError (INVALID_ARGUMENT, NON_FINITE) with the message.
  LookupResult lookup(const std::string& target, const std::string& source, Stamp time = Stamp(),
                      const Vec3& point_source = Vec3::Zero(), double confidence = kDefaultConfidence) const;
  /// Throws the typed error matching a failed result (no-op for Ok).
  static void throwIfFailed(const LookupResult& result);

  // ----- listing and accessors -----
  std::vector<FrameInfo> listFrames() const;
  /// Static and placeholder edges (placeholder flag set), in frame order.
  std::vector<StaticEdge> staticEdges() const;
  std::vector<TrackedEdgeInfo> trackedEdges() const;
  /// The kind of the edge whose child is `frame` (None for a root). UnknownFrameError for an unknown frame.
  EdgeKind edgeKind(const std::string& frame) const;
  /// The parent of `frame` ("" for a root). UnknownFrameError for an unknown frame.
  std::string parentOf(const std::string& frame) const;
  /// The pixel geometry of an image frame (the child of a static edge with an ImageSpec), or none.
  std::optional<ImageSpec> imageSpec(const std::string& frame) const;
  /// A copy of the buffered samples of the tracked edge of `body`, oldest first.
  std::vector<TrackedSample> trackedSamples(const std::string& body) const;

 private:
  struct Frame;

  FrameId findFrameLocked(const std::string& name) const;
  FrameId getOrAddFrameLocked(const std::string& name);
  /// The tree rules (tree_rules.h) for the edge parent -> child with the current topology.
  void checkTreeEdgeLocked(FrameId parent, FrameId child) const;
  void setStaticImpl(const StaticEdge& edge, bool replace);
  /// check_covariance: the sample carries its own covariance (else the edge's default); validated: it needs no check.
  InsertResult insertSample(const std::string& body, TrackedSample& sample, bool check_covariance,
                            bool validated = false, double time_sigma = 0.0);
  /// false when stamp is a backwards jump of the clock (setCurrentTime only)
  bool advanceClock(Stamp stamp);
  void clearBuffersLocked(Stamp new_now);
  /// One lookup attempt; false when the data moved under a latest query (retry). (frame_graph_lookup.cpp)
  bool lookupOnce(const std::string& target, const std::string& source, Stamp time, const Vec3& point_source,
                  double confidence, LookupResult& out, const Mat3* point_covariance) const;
  /// T_parent_child of one edge at t_query into T (or `use` pointing at a static edge); false on failure
  /// (`out` filled) or when the data moved (`moved`).
  bool evaluateEdgeLocked(FrameId child, Stamp t_query, bool latest, Stamp now_stamp, UncertainTransform& scratch,
                          const UncertainTransform*& T, LookupResult& out, bool& moved) const;
  /// Sets the failure (status, message, stamp = the time judged at, the offending edge); returns true.
  bool failLookup(LookupResult& out, LookupStatus status, std::string message, FrameId child = kNoFrame) const;
  std::string edgeNameLocked(FrameId child) const;

  FrameGraphConfig config_;
  std::uint64_t serial_;
  mutable std::shared_mutex topology_mutex_;
  std::vector<std::unique_ptr<Frame>> frames_;
  std::unordered_map<std::string, FrameId> ids_;
  std::atomic<Stamp> now_{Stamp()};
  std::atomic<std::uint64_t> time_jumps_{0};
  std::atomic<std::uint64_t> version_{0};
};

}  // namespace surgnav
