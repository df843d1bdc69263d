#include "surgnav/core/frame_graph.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

/// Serial numbers of graphs (for the per-thread lookup memo; never reused, unlike addresses).
std::atomic<std::uint64_t> g_next_graph_serial{1};

/// A latest query redone this often at most when the data moved under it (see the header).
constexpr int kLookupAttempts = 3;

std::string fmtTime(double t) {
  std::ostringstream s;
  s.precision(15);
  s << t;
  return s.str();
}

void checkStamp(Stamp stamp, const std::string& body) {
  if (!std::isfinite(stamp)) {
    throw InvalidInputError("tracked sample of '" + body + "': stamp is not finite (" + fmtTime(stamp) + ")");
  }
}

void checkTrackedConfig(const std::string& edge, const TrackedEdgeConfig& config) {
  auto positive = [&](double v, const char* field) {
    if (!(std::isfinite(v) && v > 0.0)) {
      throw InvalidInputError(edge + field + " must be finite and > 0, got " + fmtTime(v));
    }
  };
  positive(config.max_age, "max_age");
  positive(config.buffer_duration, "buffer_duration");
  positive(config.max_interpolation_gap, "max_interpolation_gap");
  positive(config.max_rotation_warning, "max_rotation_warning");
  if (!(std::isfinite(config.extrapolation_tolerance) && config.extrapolation_tolerance >= 0.0)) {
    throw InvalidInputError(edge + "extrapolation_tolerance must be finite and >= 0, got " +
                            fmtTime(config.extrapolation_tolerance));
  }
  if (config.max_samples < 2) {
    throw InvalidInputError(edge + "max_samples must be >= 2, got " + std::to_string(config.max_samples));
  }
  try {
    checkCovariance(config.default_covariance, "default_covariance");
    if (config.bounds) {
      checkFinite(*config.bounds, "bounds");
      if ((config.bounds->array() < 0.0).any()) throw InvalidInputError("bounds must be >= 0");
    }
    if (!(std::isfinite(config.bound_sigmas) && config.bound_sigmas >= 0.0)) {
      throw InvalidInputError("bound_sigmas must be finite and >= 0, got " + fmtTime(config.bound_sigmas));
    }
  } catch (const InvalidInputError& e) {
    throw InvalidInputError(edge + e.what());
  }
}

LookupStatus toLookupStatus(BufferStatus s) {
  switch (s) {
    case BufferStatus::Ok: return LookupStatus::Ok;
    case BufferStatus::NoData: return LookupStatus::NoData;
    case BufferStatus::Missing: return LookupStatus::Missing;
    case BufferStatus::Stale: return LookupStatus::Stale;
    case BufferStatus::Extrapolation: return LookupStatus::Extrapolation;
    case BufferStatus::Gap: return LookupStatus::Gap;
  }
  return LookupStatus::InvalidArgument;
}

}  // namespace

const char* toString(LookupStatus status) {
  switch (status) {
    case LookupStatus::Ok: return "OK";
    case LookupStatus::InvalidArgument: return "INVALID_ARGUMENT";
    case LookupStatus::UnknownFrame: return "UNKNOWN_FRAME";
    case LookupStatus::NotConnected: return "NOT_CONNECTED";
    case LookupStatus::Uncalibrated: return "UNCALIBRATED";
    case LookupStatus::NoData: return "NO_DATA";
    case LookupStatus::Missing: return "MISSING";
    case LookupStatus::Stale: return "STALE";
    case LookupStatus::Extrapolation: return "EXTRAPOLATION";
    case LookupStatus::Gap: return "GAP";
    case LookupStatus::NonFinite: return "NON_FINITE";
  }
  return "UNKNOWN_STATUS";
}

struct FrameGraph::Frame {
  std::string name;
  FrameId parent = kNoFrame;
  EdgeKind kind = EdgeKind::None;
  // Static or placeholder edge parent -> this frame: the transform used in chains and its description.
  UncertainTransform T_static;
  StaticEdge description;
  // Tracked edge parent -> this frame (kept across reconfiguration; reset when the edge is removed).
  std::unique_ptr<TrackedPoseBuffer> tracked;
  std::atomic<std::uint64_t> rejected_future{0};
  // Joint edge parent -> this frame.
  std::shared_ptr<JointEdgeSource> joint;
  std::size_t joint_index = 0;

  bool buffered() const { return kind == EdgeKind::Tracked || kind == EdgeKind::Joint; }
  bool newestStamp(Stamp& out) const {
    return kind == EdgeKind::Tracked ? tracked->buffer().newestStamp(out) : joint->newestStamp(out);
  }
};

// ---------------------------------------------------------------------------------------------------------------
// Frames and edges

FrameGraph::FrameGraph(FrameGraphConfig config)
    : config_(config), serial_(g_next_graph_serial.fetch_add(1, std::memory_order_relaxed)) {
  if (!(std::isfinite(config_.time_jump_tolerance) && config_.time_jump_tolerance >= 0.0)) {
    throw InvalidInputError("time_jump_tolerance must be finite and >= 0, got " +
                            fmtTime(config_.time_jump_tolerance));
  }
  if (!(std::isfinite(config_.bound_sigmas) && config_.bound_sigmas >= 0.0)) {
    throw InvalidInputError("bound_sigmas must be finite and >= 0, got " + fmtTime(config_.bound_sigmas));
  }
  if (!(std::isfinite(config_.future_tolerance) && config_.future_tolerance >= 0.0)) {
    throw InvalidInputError("future_tolerance must be finite and >= 0, got " + fmtTime(config_.future_tolerance));
  }
}

FrameGraph::~FrameGraph() = default;

FrameId FrameGraph::findFrameLocked(const std::string& name) const {
  const auto it = ids_.find(name);
  return it == ids_.end() ? kNoFrame : it->second;
}

FrameId FrameGraph::getOrAddFrameLocked(const std::string& name) {
  const FrameId existing = findFrameLocked(name);
  if (existing != kNoFrame) return existing;
  const FrameId id = static_cast<FrameId>(frames_.size());
  auto f = std::make_unique<Frame>();
  f->name = name;
  frames_.push_back(std::move(f));
  ids_.emplace(name, id);
  return id;
}

FrameId FrameGraph::addFrame(const std::string& name) {
  checkFrameName(name, "new frame");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = getOrAddFrameLocked(name);
  bumpVersion();
  return id;
}

FrameId FrameGraph::frameId(const std::string& name) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  return findFrameLocked(name);
}

bool FrameGraph::hasFrame(const std::string& name) const { return frameId(name) != kNoFrame; }

std::string FrameGraph::frameName(FrameId id) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  if (id < 0 || static_cast<std::size_t>(id) >= frames_.size()) {
    throw UnknownFrameError("no frame with id " + std::to_string(id));
  }
  return frames_[id]->name;
}

void FrameGraph::checkTreeEdgeLocked(FrameId parent, FrameId child) const {
  const std::string& p = frames_[parent]->name;
  const std::string& c = frames_[child]->name;
  if (parent == child) throw TreeStructureError("edge '" + p + "' -> '" + c + "' would connect a frame to itself");
  // A loop: parent is child or one of child's descendants, i.e. child is an ancestor of parent.
  for (FrameId a = frames_[parent]->parent; a != kNoFrame; a = frames_[a]->parent) {
    if (a == child) {
      throw TreeStructureError("edge '" + p + "' -> '" + c + "' would close a loop: '" + c +
                               "' is already an ancestor of '" + p + "'");
    }
  }
}

void FrameGraph::setStaticImpl(const StaticEdge& description, const UncertainTransform& T, bool replace) {
  const std::string& parent = description.parent;
  const std::string& child = description.child;
  checkFrameName(parent, "parent");
  checkFrameName(child, "child");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  // Frames created for a refused edge stay as roots: harmless, and ids stay stable.
  const FrameId p = getOrAddFrameLocked(parent);
  const FrameId c = getOrAddFrameLocked(child);
  Frame& fc = *frames_[c];
  if (replace) {
    if (fc.kind == EdgeKind::None) {
      throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child +
                               "' has no parent edge (use addStatic)");
    }
    if (fc.kind == EdgeKind::Tracked || fc.kind == EdgeKind::Joint) {
      throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child + "' is " +
                               (fc.kind == EdgeKind::Tracked ? "tracked" : "a robot joint's child") + " from '" +
                               frames_[fc.parent]->name + "' (the " +
                               (fc.kind == EdgeKind::Tracked ? "tracker" : "robot") + " owns it)");
    }
  } else if (fc.kind != EdgeKind::None) {
    throw TreeStructureError("edge '" + parent + "' -> '" + child + "' would give '" + child +
                             "' a second parent (it already has '" + frames_[fc.parent]->name + "')");
  }
  checkTreeEdgeLocked(p, c);
  fc.parent = p;
  fc.kind = description.placeholder ? EdgeKind::Placeholder : EdgeKind::Static;
  fc.T_static = T;
  fc.description = description;
  fc.tracked.reset();
  fc.joint.reset();
  bumpVersion();
}

namespace {
// The transform of a static edge description, validated; the error names the edge.
UncertainTransform validatedStaticEdge(const StaticEdge& e, double bound_sigmas) {
  try {
    return UncertainTransform::fromMessage(e.rotation, e.translation, e.covariance, e.bounds, bound_sigmas);
  } catch (const InvalidInputError& ex) {
    throw InvalidInputError("static edge " + e.name() + ": " + ex.what());
  }
}

StaticEdge describe(const std::string& parent, const std::string& child, const UncertainTransform& T,
                    const Provenance& provenance) {
  StaticEdge e;
  e.parent = parent;
  e.child = child;
  e.rotation = T.rotation();
  e.translation = T.translation();
  e.covariance = T.messageCovariance();
  e.provenance = provenance;
  return e;
}

StaticEdge describe(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                    const Mat6& covariance, const std::optional<Vec6>& bounds, const Provenance& provenance) {
  StaticEdge e;
  e.parent = parent;
  e.child = child;
  e.rotation = R;
  e.translation = t;
  e.covariance = covariance;
  e.bounds = bounds;
  e.provenance = provenance;
  return e;
}
}  // namespace

void FrameGraph::addStatic(const StaticEdge& edge) {
  setStaticImpl(edge, validatedStaticEdge(edge, config_.bound_sigmas), false);
}

void FrameGraph::replaceStatic(const StaticEdge& edge) {
  setStaticImpl(edge, validatedStaticEdge(edge, config_.bound_sigmas), true);
}

void FrameGraph::addStatic(const std::string& parent, const std::string& child, const UncertainTransform& T,
                           const Provenance& provenance) {
  setStaticImpl(describe(parent, child, T, provenance), T, false);
}

void FrameGraph::replaceStatic(const std::string& parent, const std::string& child, const UncertainTransform& T,
                               const Provenance& provenance) {
  setStaticImpl(describe(parent, child, T, provenance), T, true);
}

void FrameGraph::addStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                           const Mat6& covariance, const std::optional<Vec6>& bounds, const Provenance& provenance) {
  addStatic(describe(parent, child, R, t, covariance, bounds, provenance));
}

void FrameGraph::replaceStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                               const Mat6& covariance, const std::optional<Vec6>& bounds,
                               const Provenance& provenance) {
  replaceStatic(describe(parent, child, R, t, covariance, bounds, provenance));
}

void FrameGraph::setTracked(const std::string& tracker, const std::string& body, const TrackedEdgeConfig& config) {
  checkFrameName(tracker, "tracker");
  checkFrameName(body, "body");
  checkTrackedConfig("tracked edge '" + tracker + "' -> '" + body + "': ", config);
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = getOrAddFrameLocked(tracker);
  const FrameId c = getOrAddFrameLocked(body);
  Frame& fc = *frames_[c];
  if (fc.kind == EdgeKind::Static || fc.kind == EdgeKind::Placeholder || fc.kind == EdgeKind::Joint) {
    throw TreeStructureError("cannot track '" + body + "' from '" + tracker + "': it has a " +
                             (fc.kind == EdgeKind::Joint ? "joint" : "static") + " edge from '" +
                             frames_[fc.parent]->name + "' (remove it first)");
  }
  if (fc.kind == EdgeKind::Tracked && fc.parent != p) {
    throw TreeStructureError("tracked edge '" + tracker + "' -> '" + body + "' would give '" + body +
                             "' a second parent (it is tracked from '" + frames_[fc.parent]->name + "')");
  }
  checkTreeEdgeLocked(p, c);
  if (fc.tracked) {
    fc.tracked->reconfigure(config);
  } else {
    fc.tracked = std::make_unique<TrackedPoseBuffer>(config);
  }
  fc.parent = p;
  fc.kind = EdgeKind::Tracked;
  bumpVersion();
}

void FrameGraph::setJoint(const std::string& parent, const std::string& child, std::shared_ptr<JointEdgeSource> source,
                          std::size_t index) {
  checkFrameName(parent, "joint parent link");
  checkFrameName(child, "joint child link");
  if (!source) throw InvalidInputError("joint edge '" + parent + "' -> '" + child + "': no joint source");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = getOrAddFrameLocked(parent);
  const FrameId c = getOrAddFrameLocked(child);
  Frame& fc = *frames_[c];
  if (fc.kind != EdgeKind::None && !(fc.kind == EdgeKind::Joint && fc.parent == p)) {
    throw TreeStructureError("joint edge '" + parent + "' -> '" + child + "' would give '" + child +
                             "' a second parent (it already has '" + frames_[fc.parent]->name + "')");
  }
  checkTreeEdgeLocked(p, c);
  fc.parent = p;
  fc.kind = EdgeKind::Joint;
  fc.joint = std::move(source);
  fc.joint_index = index;
  bumpVersion();
}

void FrameGraph::removeEdge(const std::string& parent, const std::string& child) {
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = findFrameLocked(parent), c = findFrameLocked(child);
  if (p == kNoFrame || c == kNoFrame || frames_[c]->parent != p) {
    throw TreeStructureError("cannot remove the edge '" + parent + "' -> '" + child + "': there is no such edge");
  }
  Frame& fc = *frames_[c];
  fc.parent = kNoFrame;
  fc.kind = EdgeKind::None;
  fc.T_static = UncertainTransform();
  fc.description = StaticEdge();
  fc.tracked.reset();
  fc.joint.reset();
  bumpVersion();
}

// ---------------------------------------------------------------------------------------------------------------
// Tracker input and the clock

bool FrameGraph::advanceClock(Stamp stamp) {
  Stamp current = now_.load(std::memory_order_acquire);
  while (true) {
    if (stamp < current - config_.time_jump_tolerance) return false;
    if (stamp <= current) return true;
    if (now_.compare_exchange_weak(current, stamp, std::memory_order_acq_rel)) {
      bumpVersion();
      return true;
    }
  }
}

void FrameGraph::clearBuffersLocked(Stamp new_now) {
  for (auto& f : frames_) {
    if (f->tracked) f->tracked->clear();
    if (f->joint) f->joint->clear();  // a chain's joints share one buffer: clearing it twice is harmless
  }
  now_.store(new_now, std::memory_order_release);
  time_jumps_.fetch_add(1, std::memory_order_relaxed);
  bumpVersion();
}

InsertResult FrameGraph::setCurrentTime(Stamp now) {
  if (!std::isfinite(now)) throw InvalidInputError("current time is not finite (" + fmtTime(now) + ")");
  if (config_.external_clock) {
    // The clock is the caller's: it may move back by less than the tolerance (a slower clock source).
    const Stamp current = now_.load(std::memory_order_acquire);
    if (now >= current - config_.time_jump_tolerance) {
      if (now != current) {
        now_.store(now, std::memory_order_release);
        bumpVersion();
      }
      return InsertResult::Inserted;
    }
  } else if (advanceClock(now)) {
    return InsertResult::Inserted;
  }
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  if (now >= now_.load(std::memory_order_acquire) - config_.time_jump_tolerance) {
    return InsertResult::Inserted;  // someone else handled the jump
  }
  clearBuffersLocked(now);
  return InsertResult::TimeJumpCleared;
}

InsertResult FrameGraph::admitStamp(Stamp stamp) {
  if (config_.external_clock) {
    const Stamp current = now();
    return (current > 0.0 && stamp > current + config_.future_tolerance) ? InsertResult::RejectedFuture
                                                                         : InsertResult::Inserted;
  }
  advanceClock(stamp);  // a lagging sample never clears the others: only setCurrentTime decides a jump
  return InsertResult::Inserted;
}

InsertResult FrameGraph::insertSample(const std::string& body, TrackedSample sample, bool check_covariance) {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId c = findFrameLocked(body);
  if (c == kNoFrame) throw UnknownFrameError("tracked sample for unknown frame '" + body + "'");
  Frame& f = *frames_[c];
  if (f.kind != EdgeKind::Tracked) {
    throw TreeStructureError("tracked sample for '" + body + "', which has no tracked edge (declare it with setTracked)");
  }
  TrackedPoseBuffer& b = *f.tracked;
  if (sample.valid) {
    if (!check_covariance) {
      sample.covariance = b.config().default_covariance;
    } else if (!b.covarianceAlreadyChecked(sample.covariance)) {
      try {
        checkCovariance(sample.covariance, "covariance");
      } catch (const InvalidInputError& e) {
        throw InvalidInputError("tracked sample of '" + body + "' at " + fmtTime(sample.stamp) + ": " + e.what());
      }
      b.rememberCheckedCovariance(sample.covariance);
    }
  }
  if (admitStamp(sample.stamp) == InsertResult::RejectedFuture) {
    if (!sample.valid) {
      sample.stamp = now();  // a lost report is never refused: the body is lost now
    } else {
      f.rejected_future.fetch_add(1, std::memory_order_relaxed);
      return InsertResult::RejectedFuture;
    }
  }
  const InsertResult r = b.insert(sample);
  if (r != InsertResult::DroppedOutOfOrder) bumpVersion();
  return r;
}

InsertResult FrameGraph::addTrackedSample(const std::string& body, Stamp stamp, const Mat3& R, const Vec3& t,
                                          const std::optional<Mat6>& covariance) {
  checkStamp(stamp, body);
  if (!R.allFinite() || !t.allFinite()) {
    markMissing(body, stamp);
    std::ostringstream s;
    s << "tracked sample of '" << body << "' at " << fmtTime(stamp) << ": "
      << (R.allFinite() ? "translation" : "rotation") << " is not finite (t = [" << t.transpose()
      << "]); the edge is MISSING until a valid sample";
    throw InvalidInputError(s.str());
  }
  try {
    checkRotation(R, "rotation");
  } catch (const InvalidInputError& e) {
    throw InvalidInputError("tracked sample of '" + body + "' at " + fmtTime(stamp) + ": " + e.what());
  }
  TrackedSample s;
  s.stamp = stamp;
  s.valid = true;
  s.R = R;
  s.q = Quat(R).normalized();
  s.t = t;
  if (covariance) s.covariance = *covariance;
  return insertSample(body, s, covariance.has_value());
}

InsertResult FrameGraph::addTrackedSample(const std::string& body, Stamp stamp, const Quat& q, const Vec3& t,
                                          const std::optional<Mat6>& covariance) {
  checkStamp(stamp, body);
  if (!q.coeffs().allFinite() || !t.allFinite()) {
    markMissing(body, stamp);
    std::ostringstream s;
    s << "tracked sample of '" << body << "' at " << fmtTime(stamp) << ": "
      << (q.coeffs().allFinite() ? "translation" : "quaternion") << " is not finite (t = [" << t.transpose()
      << "], q xyzw = [" << q.coeffs().transpose() << "]); the edge is MISSING until a valid sample";
    throw InvalidInputError(s.str());
  }
  if (std::abs(q.norm() - 1.0) > 1e-6) {
    std::ostringstream s;
    s << "tracked sample of '" << body << "' at " << fmtTime(stamp) << ": quaternion norm " << q.norm()
      << " is not 1";
    throw InvalidInputError(s.str());
  }
  TrackedSample s;
  s.stamp = stamp;
  s.valid = true;
  s.q = q.normalized();
  s.R = s.q.toRotationMatrix();
  s.t = t;
  if (covariance) s.covariance = *covariance;
  return insertSample(body, s, covariance.has_value());
}

InsertResult FrameGraph::markMissing(const std::string& body, Stamp stamp) {
  checkStamp(stamp, body);
  TrackedSample s;
  s.stamp = stamp;
  s.valid = false;
  return insertSample(body, s, false);
}

std::uint64_t FrameGraph::repeatedStamps() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::uint64_t n = 0;
  for (const auto& f : frames_) {
    if (f->tracked) n += f->tracked->buffer().counters().repeated_stamps;
  }
  return n;
}

// ---------------------------------------------------------------------------------------------------------------
// Queries

namespace {

/// Scratch for the ancestor walks and the last successful lookup of this thread (the memo): one per thread,
/// so the happy path does not allocate after warm-up and readers share nothing.
struct Scratch {
  std::vector<FrameId> up_source, up_target;
  std::uint64_t memo_graph = 0;    // serial of the graph the memo belongs to (0 = none)
  std::uint64_t memo_version = 0;  // the graph's version when it was computed
  std::string memo_target, memo_source;
  Stamp memo_time = 0.0;
  Vec3 memo_point = Vec3::Zero();
  double memo_confidence = 0.0;
  LookupResult memo_result;
};

Scratch& scratch() {
  thread_local Scratch s;
  return s;
}

bool finiteReport(const LookupResult& r) {
  const ErrorFigures& p = r.point.position;
  const ErrorFigures& o = r.point.orientation;
  return r.point.point.position.allFinite() && r.point.point.covariance.allFinite() &&
         std::isfinite(p.rms) && std::isfinite(p.bound) && std::isfinite(p.worst_case) && std::isfinite(o.rms) &&
         std::isfinite(o.bound) && std::isfinite(o.worst_case) && r.T_target_source.covariance().allFinite();
}

}  // namespace

void FrameGraph::tryLookup(const std::string& target, const std::string& source, Stamp time,
                           const Vec3& point_source, double confidence, LookupResult& out) const noexcept {
  try {
    for (int attempt = 0; attempt < kLookupAttempts; ++attempt) {
      if (lookupOnce(target, source, time, point_source, confidence, out)) return;
    }
    out.status = LookupStatus::Extrapolation;
    out.stamp = now();
    out.message = "lookup '" + target + "' <- '" + source + "': the tracked data moved on faster than the lookup " +
                  "could read it (" + std::to_string(kLookupAttempts) + " attempts); refusing to extrapolate";
  } catch (const std::exception& e) {
    out.status = LookupStatus::InvalidArgument;
    out.message = std::string("lookup '") + target + "' <- '" + source + "' failed: " + e.what();
  } catch (...) {
    out.status = LookupStatus::InvalidArgument;
    out.message = "lookup failed with an unknown exception";
  }
}

bool FrameGraph::lookupOnce(const std::string& target, const std::string& source, Stamp time,
                            const Vec3& point_source, double confidence, LookupResult& out) const {
  out.status = LookupStatus::Ok;
  out.path.clear();
  out.path_names.clear();
  out.stamp = 0.0;
  out.max_interpolated_rotation = 0.0;
  out.warning.clear();
  out.offending_child = out.offending_parent = kNoFrame;
  out.age = out.max_age = 0.0;
  out.requested_time = time;
  out.available_begin = out.available_end = 0.0;
  out.message.clear();
  auto fail = [&](LookupStatus status, std::string message) {
    out.status = status;
    out.message = std::move(message);
    out.stamp = time == 0.0 ? now() : time;
    return true;
  };
  if (target.empty() || source.empty()) {
    return fail(LookupStatus::InvalidArgument, std::string(target.empty() ? "target" : "source") +
                                                   " frame name is empty");
  }
  if (!std::isfinite(time)) return fail(LookupStatus::InvalidArgument, "query time is not finite");
  if (!point_source.allFinite()) {
    std::ostringstream s;
    s << "query point in '" << source << "' is not finite: [" << point_source.transpose() << "]";
    return fail(LookupStatus::InvalidArgument, s.str());
  }
  if (confidence == 0.0) confidence = kDefaultConfidence;
  if (!(confidence > 0.0 && confidence < 1.0)) {
    return fail(LookupStatus::InvalidArgument, "confidence must be in (0, 1), got " + fmtTime(confidence));
  }

  // The memo: the same query on an unchanged graph (no insert, clock change or structural change since)
  // returns the same answer. The version is read before computing and bumped after every mutation, so a
  // result is tagged with a version no newer than the data it saw.
  Scratch& sc = scratch();
  const std::uint64_t version = version_.load(std::memory_order_acquire);
  if (config_.memoize_lookups && sc.memo_graph == serial_ && sc.memo_version == version && sc.memo_time == time &&
      sc.memo_confidence == confidence && sc.memo_point == point_source && sc.memo_source == source &&
      sc.memo_target == target) {
    out = sc.memo_result;
    return true;
  }

  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId s_id = findFrameLocked(source);
  const FrameId t_id = findFrameLocked(target);
  if (s_id == kNoFrame || t_id == kNoFrame) {
    const std::string& name = (t_id == kNoFrame) ? target : source;
    return fail(LookupStatus::UnknownFrame, "unknown frame '" + name + "' (" +
                                                (t_id == kNoFrame ? "target" : "source") + " of the query '" +
                                                target + "' <- '" + source + "')");
  }

  // Ancestor chains, each ending at its root.
  auto walk = [&](FrameId id, std::vector<FrameId>& up) {
    up.clear();
    for (FrameId a = id; a != kNoFrame; a = frames_[a]->parent) up.push_back(a);
  };
  walk(s_id, sc.up_source);
  walk(t_id, sc.up_target);
  const std::vector<FrameId>& us = sc.up_source;
  const std::vector<FrameId>& ut = sc.up_target;
  if (us.back() != ut.back()) {
    out.offending_child = s_id;
    out.offending_parent = t_id;
    return fail(LookupStatus::NotConnected, "frames '" + target + "' and '" + source +
                                                "' are not connected (their roots are '" + frames_[ut.back()]->name +
                                                "' and '" + frames_[us.back()]->name + "')");
  }
  std::size_t i = us.size() - 1, j = ut.size() - 1;  // us[i] == ut[j] is a common ancestor
  while (i > 0 && j > 0 && us[i - 1] == ut[j - 1]) {
    --i;
    --j;
  }
  for (std::size_t k = 0; k <= i; ++k) out.path.push_back(us[k]);
  for (std::size_t k = j; k-- > 0;) out.path.push_back(ut[k]);
  out.path_names.resize(out.path.size());
  for (std::size_t k = 0; k < out.path.size(); ++k) out.path_names[k] = frames_[out.path[k]]->name;

  auto edgeName = [&](FrameId child) {
    return "'" + frames_[frames_[child]->parent]->name + "' -> '" + frames_[child]->name + "'";
  };
  auto edgeFail = [&](FrameId child, LookupStatus status, std::string message) {
    out.offending_child = child;
    out.offending_parent = frames_[child]->parent;
    return fail(status, std::move(message));
  };

  // Placeholders first: whatever the data, a chain through one is not calibrated.
  for (const auto& [up, n] : {std::pair<const std::vector<FrameId>*, std::size_t>{&us, i}, {&ut, j}}) {
    for (std::size_t k = 0; k < n; ++k) {
      if (frames_[(*up)[k]]->kind == EdgeKind::Placeholder) {
        return edgeFail((*up)[k], LookupStatus::Uncalibrated,
                        "edge " + edgeName((*up)[k]) + " is only a placeholder (UNCALIBRATED): register or calibrate it "
                        "first (register_points / calibrate_pivot / set_transform)");
      }
    }
  }

  // The query time: 0 = the oldest newest sample of the buffered edges on the chain.
  const bool latest = (time == 0.0);
  Stamp t_query = time;
  if (latest) {
    Stamp common = std::numeric_limits<Stamp>::infinity();
    bool any = false;
    for (const auto& [up, n] : {std::pair<const std::vector<FrameId>*, std::size_t>{&us, i}, {&ut, j}}) {
      for (std::size_t k = 0; k < n; ++k) {
        const Frame& f = *frames_[(*up)[k]];
        if (!f.buffered()) continue;
        any = true;
        Stamp newest = 0.0;
        if (!f.newestStamp(newest)) {
          return edgeFail((*up)[k], LookupStatus::NoData,
                          std::string(f.kind == EdgeKind::Tracked ? "tracked" : "joint") + " edge " +
                              edgeName((*up)[k]) + " has NO_DATA: no sample received yet");
        }
        common = std::min(common, newest);
      }
    }
    t_query = any ? common : 0.0;
  }
  const Stamp now_stamp = now();
  bool moved = false;  // the common time left a buffer between the two reads (see the header)

  // Evaluate one edge: T_parent_child at t_query, or a failure status. Static edges are used in place.
  auto evaluate = [&](FrameId child, UncertainTransform& T, const UncertainTransform*& use) -> bool {
    const Frame& f = *frames_[child];
    if (f.kind == EdgeKind::Static) {
      use = &f.T_static;
      return true;
    }
    use = &T;
    BufferFailure bf;
    double rotation = 0.0;
    const BufferStatus st = f.kind == EdgeKind::Tracked
                                ? f.tracked->evaluateAt(t_query, latest, now_stamp, T, bf, rotation)
                                : f.joint->evaluateJoint(f.joint_index, t_query, latest, now_stamp, T, bf);
    if (st == BufferStatus::Ok) {
      if (rotation > out.max_interpolated_rotation) {
        out.max_interpolated_rotation = rotation;
        if (rotation > f.tracked->config().max_rotation_warning) {
          out.warning = "interpolated across " + fmtTime(rotation * 180.0 / M_PI) + " deg of rotation on " +
                        edgeName(child) + " (max_rotation_warning " +
                        fmtTime(f.tracked->config().max_rotation_warning * 180.0 / M_PI) + " deg)";
        }
      }
      return true;
    }
    if (latest && st == BufferStatus::Extrapolation && t_query < bf.begin) {
      moved = true;
      return false;
    }
    const std::string kind = f.kind == EdgeKind::Tracked ? "tracked edge " : "joint edge ";
    std::string message;
    switch (st) {
      case BufferStatus::NoData: message = kind + edgeName(child) + " has NO_DATA: no sample received yet"; break;
      case BufferStatus::Missing:
        message = kind + edgeName(child) + " is MISSING: " +
                  (f.kind == EdgeKind::Tracked ? "the tracker reported the body lost"
                                               : "the joint state of chain '" + f.joint->chainName() +
                                                     "' lacks a joint or holds NaN") +
                  (bf.between ? " between " + fmtTime(bf.begin) + " and " + fmtTime(bf.end)
                              : " at " + fmtTime(bf.lost_at));
        break;
      case BufferStatus::Stale:
        out.age = bf.age;
        out.max_age = bf.max_age;
        message = kind + edgeName(child) + " is STALE: newest sample " + fmtTime(bf.end) + " is " +
                  fmtTime(bf.age) + " s old (max_age " + fmtTime(bf.max_age) + " s)";
        break;
      case BufferStatus::Extrapolation:
        message = kind + edgeName(child) + ": time " + fmtTime(t_query) + " is outside the buffered range [" +
                  fmtTime(bf.begin) + ", " + fmtTime(bf.end) + "]; refusing to extrapolate";
        break;
      case BufferStatus::Gap:
        message = kind + edgeName(child) + ": time " + fmtTime(t_query) + " falls in a gap of " +
                  fmtTime(bf.end - bf.begin) + " s between samples " + fmtTime(bf.begin) + " and " + fmtTime(bf.end) +
                  " (larger than max_interpolation_gap)";
        break;
      case BufferStatus::Ok: break;
    }
    out.available_begin = bf.begin;
    out.available_end = bf.end;
    edgeFail(child, toLookupStatus(st), std::move(message));
    return false;
  };

  // T_common_source = T(us[i-1]) ... T(us[0]); T_common_target likewise; then T_target_source.
  UncertainTransform edge_T;
  const UncertainTransform* use = nullptr;
  auto chain = [&](const std::vector<FrameId>& up, std::size_t n, UncertainTransform& T) -> bool {
    for (std::size_t k = n; k-- > 0;) {
      if (!evaluate(up[k], edge_T, use)) return false;
      if (k == n - 1) T = *use; else T = T * *use;
    }
    return true;
  };
  UncertainTransform T_common_source, T_common_target;
  if (!chain(us, i, T_common_source) || !chain(ut, j, T_common_target)) return !moved;
  if (j == 0) {
    out.T_target_source = std::move(T_common_source);
  } else if (i == 0) {
    out.T_target_source = T_common_target.inverse();
  } else {
    out.T_target_source = T_common_target.inverseTimes(T_common_source);  // one propagation, not two
  }
  lock.unlock();
  out.stamp = t_query;
  out.point = pointErrorReport(out.T_target_source, point_source, confidence);
  if (!finiteReport(out)) {
    return fail(LookupStatus::NonFinite, "lookup '" + target + "' <- '" + source +
                                             "': the propagated covariance or a figure is not finite (a covariance "
                                             "on the chain is too large); refusing to report it");
  }
  if (config_.memoize_lookups) {
    sc.memo_graph = serial_;
    sc.memo_version = version;
    sc.memo_target = target;
    sc.memo_source = source;
    sc.memo_time = time;
    sc.memo_point = point_source;
    sc.memo_confidence = confidence;
    sc.memo_result = out;
  }
  return true;
}

LookupResult FrameGraph::tryLookup(const std::string& target, const std::string& source, Stamp time,
                                   const Vec3& point_source, double confidence) const noexcept {
  LookupResult r;
  tryLookup(target, source, time, point_source, confidence, r);
  return r;
}

void FrameGraph::throwIfFailed(const LookupResult& r) {
  switch (r.status) {
    case LookupStatus::Ok: return;
    case LookupStatus::InvalidArgument:
    case LookupStatus::NonFinite: throw InvalidInputError(r.message);
    case LookupStatus::UnknownFrame: throw UnknownFrameError(r.message);
    case LookupStatus::NotConnected: throw NotConnectedError(r.message);
    case LookupStatus::Uncalibrated: throw UncalibratedError(r.message);
    case LookupStatus::Stale: throw StaleDataError(r.message);
    case LookupStatus::NoData:
    case LookupStatus::Missing: throw MissingDataError(r.message);
    case LookupStatus::Extrapolation:
    case LookupStatus::Gap: throw ExtrapolationError(r.message);
  }
  throw Error(r.message);
}

LookupResult FrameGraph::lookup(const std::string& target, const std::string& source, Stamp time,
                                const Vec3& point_source, double confidence) const {
  LookupResult r;
  tryLookup(target, source, time, point_source, confidence, r);
  throwIfFailed(r);
  return r;
}

// ---------------------------------------------------------------------------------------------------------------
// Listing

std::vector<FrameInfo> FrameGraph::listFrames() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const Stamp now_stamp = now();
  std::vector<FrameInfo> list;
  list.reserve(frames_.size());
  for (const auto& f : frames_) {
    FrameInfo info;
    info.name = f->name;
    info.kind = f->kind;
    if (f->parent != kNoFrame) info.parent = frames_[f->parent]->name;
    if (f->kind == EdgeKind::Static || f->kind == EdgeKind::Placeholder) {
      info.provenance = f->description.provenance;
      if (f->kind == EdgeKind::Placeholder) info.status = LookupStatus::Uncalibrated;
    } else if (f->buffered()) {
      BufferFailure bf;
      const BufferStatus st = f->kind == EdgeKind::Tracked ? f->tracked->state(now_stamp, bf)
                                                           : f->joint->jointState(f->joint_index, now_stamp, bf);
      info.status = toLookupStatus(st);
      if (f->newestStamp(info.newest_stamp)) info.age = now_stamp - info.newest_stamp;
      if (f->kind == EdgeKind::Tracked) info.sample_count = f->tracked->buffer().counters().count;
    }
    list.push_back(std::move(info));
  }
  return list;
}

std::vector<StaticEdge> FrameGraph::staticEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<StaticEdge> edges;
  for (const auto& f : frames_) {
    if (f->kind == EdgeKind::Static || f->kind == EdgeKind::Placeholder) edges.push_back(f->description);
  }
  return edges;
}

std::vector<TrackedEdgeInfo> FrameGraph::trackedEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<TrackedEdgeInfo> edges;
  for (const auto& f : frames_) {
    if (f->kind != EdgeKind::Tracked) continue;
    TrackedEdgeInfo info;
    info.parent = frames_[f->parent]->name;
    info.child = f->name;
    info.config = f->tracked->config();
    TrackedSample newest;
    if (f->tracked->buffer().newest(newest)) info.newest = newest;
    const auto counters = f->tracked->buffer().counters();
    info.sample_count = counters.count;
    info.repeated_stamps = counters.repeated_stamps;
    info.dropped_out_of_order = counters.dropped_out_of_order;
    info.rejected_future = f->rejected_future.load(std::memory_order_relaxed);
    edges.push_back(std::move(info));
  }
  return edges;
}

EdgeKind FrameGraph::edgeKind(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->kind;
}

std::string FrameGraph::parentOf(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->parent == kNoFrame ? std::string() : frames_[frames_[id]->parent]->name;
}

std::vector<TrackedSample> FrameGraph::trackedSamples(const std::string& body) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(body);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + body + "'");
  if (frames_[id]->kind != EdgeKind::Tracked) {
    throw TreeStructureError("frame '" + body + "' has no tracked edge");
  }
  return frames_[id]->tracked->buffer().samples();
}

}  // namespace surgnav
