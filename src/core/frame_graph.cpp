#include "surgnav/core/frame_graph.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

/// Serial numbers of graphs (for the per-thread lookup memo; never reused, unlike addresses).
std::atomic<std::uint64_t> g_next_graph_serial{1};

/// Two stamps this close are the same sample (s).
constexpr double kSameStampTolerance = 1e-9;

std::size_t nextPowerOfTwo(std::size_t n) {
  std::size_t p = 1;
  while (p < n) p <<= 1;
  return p;
}

std::string fmtTime(double t) {
  std::ostringstream s;
  s.precision(15);
  s << t;
  return s.str();
}

void checkName(const std::string& name, const char* what) {
  if (name.empty()) throw InvalidInputError(std::string(what) + " frame name is empty");
}

void checkStamp(Stamp stamp, const std::string& body) {
  if (!std::isfinite(stamp)) {
    throw InvalidInputError("tracked sample of '" + body + "': stamp is not finite (" + fmtTime(stamp) + ")");
  }
}

}  // namespace

const char* toString(LookupStatus status) {
  switch (status) {
    case LookupStatus::Ok: return "OK";
    case LookupStatus::InvalidArgument: return "INVALID_ARGUMENT";
    case LookupStatus::UnknownFrame: return "UNKNOWN_FRAME";
    case LookupStatus::NotConnected: return "NOT_CONNECTED";
    case LookupStatus::Stale: return "STALE";
    case LookupStatus::Missing: return "MISSING";
    case LookupStatus::Extrapolation: return "EXTRAPOLATION";
    case LookupStatus::Gap: return "GAP";
  }
  return "UNKNOWN_STATUS";
}

// ---------------------------------------------------------------------------------------------------------------
// Tracked buffer: a ring of samples, oldest at head, capacity a power of two that grows up to max_samples.

struct FrameGraph::TrackedBuffer {
  mutable std::shared_mutex mutex;
  TrackedEdgeConfig config;
  std::vector<TrackedSample> ring;
  std::size_t head = 0;
  std::size_t count = 0;
  std::uint64_t repeated_stamps = 0;
  std::uint64_t dropped_out_of_order = 0;
  // The last covariance that passed checkCovariance (trackers mostly resend the same one).
  Mat6 checked_covariance = Mat6::Zero();
  bool has_checked_covariance = false;

  const TrackedSample& at(std::size_t i) const { return ring[(head + i) & (ring.size() - 1)]; }
  TrackedSample& at(std::size_t i) { return ring[(head + i) & (ring.size() - 1)]; }
  const TrackedSample& newest() const { return at(count - 1); }
  const TrackedSample& oldest() const { return at(0); }

  void clear() {
    head = 0;
    count = 0;
  }

  void popFront() {
    head = (head + 1) & (ring.size() - 1);
    --count;
  }

  void pushBack(const TrackedSample& s) {
    if (count == config.max_samples) popFront();
    if (count == ring.size()) grow();
    ring[(head + count) & (ring.size() - 1)] = s;
    ++count;
  }

  void grow() {
    const std::size_t cap = std::max<std::size_t>(16, 2 * ring.size());
    std::vector<TrackedSample> bigger(std::min(cap, nextPowerOfTwo(config.max_samples)));
    for (std::size_t i = 0; i < count; ++i) bigger[i] = at(i);
    ring.swap(bigger);
    head = 0;
  }

  void prune() {
    const Stamp keep_from = newest().stamp - config.buffer_duration;
    while (count > 1 && oldest().stamp < keep_from) popFront();
  }

  /// Index of the first sample with stamp >= t (count when none).
  std::size_t lowerBound(Stamp t) const {
    std::size_t lo = 0, hi = count;
    while (lo < hi) {
      const std::size_t mid = (lo + hi) / 2;
      if (at(mid).stamp < t) lo = mid + 1; else hi = mid;
    }
    return lo;
  }
};

struct FrameGraph::Frame {
  std::string name;
  FrameId parent = kNoFrame;
  EdgeKind kind = EdgeKind::None;
  // Static edge parent -> this frame.
  UncertainTransform T_static;
  Mat6 static_covariance = Mat6::Zero();
  std::optional<Vec6> static_bounds;
  StaticProvenance provenance;
  // Tracked edge parent -> this frame (kept across reconfiguration; reset when the edge is removed).
  std::unique_ptr<TrackedBuffer> tracked;
};

// ---------------------------------------------------------------------------------------------------------------

FrameGraph::FrameGraph(FrameGraphConfig config)
    : config_(config), serial_(g_next_graph_serial.fetch_add(1, std::memory_order_relaxed)) {
  if (!(std::isfinite(config_.time_jump_tolerance) && config_.time_jump_tolerance >= 0.0)) {
    throw InvalidInputError("time_jump_tolerance must be finite and >= 0, got " +
                            fmtTime(config_.time_jump_tolerance));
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
  checkName(name, "new");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  return getOrAddFrameLocked(name);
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

void FrameGraph::setStaticImpl(const std::string& parent, const std::string& child, const UncertainTransform& T,
                               const Mat6& covariance, const std::optional<Vec6>& bounds,
                               const StaticProvenance& prov, bool replace) {
  checkName(parent, "parent");
  checkName(child, "child");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  // Frames created for a refused edge stay as roots: harmless, and ids stay stable.
  const FrameId p = getOrAddFrameLocked(parent);
  const FrameId c = getOrAddFrameLocked(child);
  Frame& fc = *frames_[c];
  {
    if (replace) {
      if (fc.kind == EdgeKind::None) {
        throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child +
                                 "' has no parent edge (use addStatic)");
      }
      if (fc.kind == EdgeKind::Tracked) {
        throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child +
                                 "' is tracked from '" + frames_[fc.parent]->name + "' (the tracker owns it)");
      }
    } else if (fc.kind != EdgeKind::None) {
      throw TreeStructureError("edge '" + parent + "' -> '" + child + "' would give '" + child +
                               "' a second parent (it already has '" + frames_[fc.parent]->name + "')");
    }
    checkTreeEdgeLocked(p, c);
  }
  fc.parent = p;
  fc.kind = EdgeKind::Static;
  fc.T_static = T;
  fc.static_covariance = covariance;
  fc.static_bounds = bounds;
  fc.provenance = prov;
  fc.tracked.reset();
  bumpVersion();
}

namespace {
// A static edge from R, t and a message-convention covariance, validated; the error names the edge.
UncertainTransform validatedStaticEdge(const std::string& parent, const std::string& child, const Mat3& R,
                                       const Vec3& t, const Mat6& covariance, const std::optional<Vec6>& bounds) {
  try {
    return UncertainTransform::fromMessage(R, t, covariance, bounds);
  } catch (const InvalidInputError& e) {
    throw InvalidInputError("static edge '" + parent + "' -> '" + child + "': " + e.what());
  }
}
}  // namespace

void FrameGraph::addStatic(const std::string& parent, const std::string& child, const UncertainTransform& T,
                           const StaticProvenance& provenance) {
  setStaticImpl(parent, child, T, T.messageCovariance(), std::nullopt, provenance, false);
}

void FrameGraph::addStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                           const Mat6& covariance, const std::optional<Vec6>& bounds,
                           const StaticProvenance& provenance) {
  setStaticImpl(parent, child, validatedStaticEdge(parent, child, R, t, covariance, bounds), covariance, bounds,
                provenance, false);
}

void FrameGraph::replaceStatic(const std::string& parent, const std::string& child, const UncertainTransform& T,
                               const StaticProvenance& provenance) {
  setStaticImpl(parent, child, T, T.messageCovariance(), std::nullopt, provenance, true);
}

void FrameGraph::replaceStatic(const std::string& parent, const std::string& child, const Mat3& R, const Vec3& t,
                               const Mat6& covariance, const std::optional<Vec6>& bounds,
                               const StaticProvenance& provenance) {
  setStaticImpl(parent, child, validatedStaticEdge(parent, child, R, t, covariance, bounds), covariance, bounds,
                provenance, true);
}

void FrameGraph::setTracked(const std::string& tracker, const std::string& body, const TrackedEdgeConfig& config) {
  checkName(tracker, "tracker");
  checkName(body, "body");
  const std::string edge = "tracked edge '" + tracker + "' -> '" + body + "': ";
  auto positive = [&](double v, const char* field) {
    if (!(std::isfinite(v) && v > 0.0)) throw InvalidInputError(edge + field + " must be finite and > 0, got " + fmtTime(v));
  };
  positive(config.max_age, "max_age");
  positive(config.buffer_duration, "buffer_duration");
  positive(config.max_interpolation_gap, "max_interpolation_gap");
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

  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = getOrAddFrameLocked(tracker);
  const FrameId c = getOrAddFrameLocked(body);
  Frame& fc = *frames_[c];
  if (fc.kind == EdgeKind::Static) {
    throw TreeStructureError("cannot track '" + body + "' from '" + tracker + "': it has a static edge from '" +
                             frames_[fc.parent]->name + "' (remove it first)");
  }
  if (fc.kind == EdgeKind::Tracked && fc.parent != p) {
    throw TreeStructureError("tracked edge '" + tracker + "' -> '" + body + "' would give '" + body +
                             "' a second parent (it is tracked from '" + frames_[fc.parent]->name + "')");
  }
  checkTreeEdgeLocked(p, c);
  if (!fc.tracked) fc.tracked = std::make_unique<TrackedBuffer>();
  TrackedBuffer& b = *fc.tracked;
  std::unique_lock<std::shared_mutex> edge_lock(b.mutex);
  const bool shrink = config.max_samples < b.config.max_samples;
  b.config = config;
  b.has_checked_covariance = false;
  if (shrink) {
    while (b.count > config.max_samples) b.popFront();
  }
  if (b.count > 0) b.prune();
  fc.parent = p;
  fc.kind = EdgeKind::Tracked;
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
  fc.static_bounds.reset();
  fc.tracked.reset();
  bumpVersion();
}

// ---------------------------------------------------------------------------------------------------------------
// Tracker input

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

void FrameGraph::clearTrackedBuffersLocked(Stamp new_now) {
  for (auto& f : frames_) {
    if (f->tracked) {
      std::unique_lock<std::shared_mutex> edge_lock(f->tracked->mutex);
      f->tracked->clear();
    }
  }
  now_.store(new_now, std::memory_order_release);
  time_jumps_.fetch_add(1, std::memory_order_relaxed);
  bumpVersion();
}

InsertResult FrameGraph::setCurrentTime(Stamp now) {
  if (!std::isfinite(now)) throw InvalidInputError("current time is not finite (" + fmtTime(now) + ")");
  if (advanceClock(now)) return InsertResult::Inserted;
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  if (advanceClock(now)) return InsertResult::Inserted;  // someone else handled the jump
  clearTrackedBuffersLocked(now);
  return InsertResult::TimeJumpCleared;
}

InsertResult FrameGraph::insertSample(const std::string& body, TrackedSample sample, bool check_covariance) {
  auto insert = [&](TrackedBuffer& b) {
    std::unique_lock<std::shared_mutex> edge_lock(b.mutex);
    if (!check_covariance && sample.valid) sample.covariance = b.config.default_covariance;
    if (b.count > 0) {
      const Stamp newest = b.newest().stamp;
      if (std::abs(sample.stamp - newest) <= kSameStampTolerance) {
        b.at(b.count - 1) = sample;
        ++b.repeated_stamps;
        bumpVersion();
        return InsertResult::RepeatedStampReplaced;
      }
      if (sample.stamp < newest) {
        ++b.dropped_out_of_order;
        return InsertResult::DroppedOutOfOrder;
      }
    }
    b.pushBack(sample);
    b.prune();
    bumpVersion();
    return InsertResult::Inserted;
  };
  auto findBuffer = [&]() -> TrackedBuffer& {
    const FrameId c = findFrameLocked(body);
    if (c == kNoFrame) throw UnknownFrameError("tracked sample for unknown frame '" + body + "'");
    Frame& f = *frames_[c];
    if (f.kind != EdgeKind::Tracked) {
      throw TreeStructureError("tracked sample for '" + body + "', which has no tracked edge (declare it with setTracked)");
    }
    return *f.tracked;
  };
  auto validateCovariance = [&](TrackedBuffer& b) {
    if (!check_covariance || !sample.valid) return;
    {
      std::shared_lock<std::shared_mutex> edge_lock(b.mutex);
      if (b.has_checked_covariance && b.checked_covariance == sample.covariance) return;
    }
    try {
      checkCovariance(sample.covariance, "covariance");
    } catch (const InvalidInputError& e) {
      throw InvalidInputError("tracked sample of '" + body + "' at " + fmtTime(sample.stamp) + ": " + e.what());
    }
    std::unique_lock<std::shared_mutex> edge_lock(b.mutex);
    b.checked_covariance = sample.covariance;
    b.has_checked_covariance = true;
  };

  {
    std::shared_lock<std::shared_mutex> lock(topology_mutex_);
    TrackedBuffer& b = findBuffer();
    validateCovariance(b);
    if (advanceClock(sample.stamp)) return insert(b);
  }
  // Backwards time jump: clear every tracked buffer under the exclusive topology lock.
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  TrackedBuffer& b = findBuffer();
  if (advanceClock(sample.stamp)) return insert(b);
  clearTrackedBuffersLocked(sample.stamp);
  insert(b);
  return InsertResult::TimeJumpCleared;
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
    if (f->tracked) {
      std::shared_lock<std::shared_mutex> edge_lock(f->tracked->mutex);
      n += f->tracked->repeated_stamps;
    }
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

}  // namespace

void FrameGraph::tryLookup(const std::string& target, const std::string& source, Stamp time,
                           const Vec3& point_source, double confidence, LookupResult& out) const noexcept {
  out.status = LookupStatus::Ok;
  out.path.clear();
  out.stamp = 0.0;
  out.offending_child = out.offending_parent = kNoFrame;
  out.age = out.max_age = 0.0;
  out.requested_time = time;
  out.available_begin = out.available_end = 0.0;
  out.message.clear();
  try {
    auto fail = [&](LookupStatus status, std::string message) {
      out.status = status;
      out.message = std::move(message);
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
    if (config_.memoize_lookups && sc.memo_graph == serial_ && sc.memo_version == version &&
        sc.memo_time == time && sc.memo_confidence == confidence && sc.memo_point == point_source &&
        sc.memo_source == source && sc.memo_target == target) {
      out = sc.memo_result;
      return;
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
                                                  "' are not connected (their roots are '" +
                                                  frames_[ut.back()]->name + "' and '" + frames_[us.back()]->name +
                                                  "')");
    }
    std::size_t i = us.size() - 1, j = ut.size() - 1;  // us[i] == ut[j] is a common ancestor
    while (i > 0 && j > 0 && us[i - 1] == ut[j - 1]) {
      --i;
      --j;
    }
    for (std::size_t k = 0; k <= i; ++k) out.path.push_back(us[k]);
    for (std::size_t k = j; k-- > 0;) out.path.push_back(ut[k]);

    // The query time: 0 = the oldest newest sample of the tracked edges on the chain.
    const bool latest = (time == 0.0);
    Stamp t_query = time;
    bool any_tracked = false;
    auto edgeFail = [&](FrameId child, LookupStatus status) {
      out.offending_child = child;
      out.offending_parent = frames_[child]->parent;
      out.status = status;
    };
    auto edgeName = [&](FrameId child) {
      return "'" + frames_[frames_[child]->parent]->name + "' -> '" + frames_[child]->name + "'";
    };
    auto missing = [&](FrameId child, const char* why) {
      edgeFail(child, LookupStatus::Missing);
      out.message = "tracked edge " + edgeName(child) + " is MISSING: " + why;
    };
    if (latest) {
      Stamp common = std::numeric_limits<Stamp>::infinity();
      auto scan = [&](const std::vector<FrameId>& up, std::size_t n) {
        for (std::size_t k = 0; k < n; ++k) {
          const Frame& f = *frames_[up[k]];
          if (f.kind != EdgeKind::Tracked) continue;
          any_tracked = true;
          std::shared_lock<std::shared_mutex> edge_lock(f.tracked->mutex);
          if (f.tracked->count == 0) {
            missing(up[k], "no sample received yet");
            return false;
          }
          common = std::min(common, f.tracked->newest().stamp);
        }
        return true;
      };
      if (!scan(us, i) || !scan(ut, j)) return;
      t_query = any_tracked ? common : 0.0;
    }
    out.stamp = t_query;
    const Stamp now_stamp = now();

    // Evaluate one edge: T_parent_child at t_query, or a failure status.
    // Static edges are used in place (no copy): `use` points at the edge's transform or at T.
    auto evaluate = [&](FrameId child, UncertainTransform& T, const UncertainTransform*& use) -> bool {
      const Frame& f = *frames_[child];
      if (f.kind == EdgeKind::Static) {
        use = &f.T_static;
        return true;
      }
      use = &T;
      const TrackedBuffer& b = *f.tracked;
      const TrackedEdgeConfig& cfg = b.config;  // changed only under the exclusive topology lock
      TrackedSample s0, s1;
      double w = 0.0;  // weight of s1
      bool interpolate = false;
      {
        std::shared_lock<std::shared_mutex> edge_lock(b.mutex);
        if (b.count == 0) {
          missing(child, "no sample received yet");
          return false;
        }
        const TrackedSample& newest = b.newest();
        const TrackedSample& oldest = b.oldest();
        const double age = (latest ? now_stamp : t_query) - newest.stamp;
        // A lost report is the edge's current state: it makes latest queries (and any query at or after
        // it) MISSING until a newer valid sample.
        if (!newest.valid && (latest || t_query >= newest.stamp - kSameStampTolerance)) {
          missing(child, "the tracker reported the body lost");
          out.message += " at " + fmtTime(newest.stamp);
          return false;
        }
        if (age > cfg.max_age) {
          edgeFail(child, LookupStatus::Stale);
          out.age = age;
          out.max_age = cfg.max_age;
          out.available_begin = oldest.stamp;
          out.available_end = newest.stamp;
          out.message = "tracked edge " + edgeName(child) + " is STALE: newest sample " + fmtTime(newest.stamp) +
                        " is " + fmtTime(age) + " s old (max_age " + fmtTime(cfg.max_age) + " s)";
          return false;
        }
        const double tol = cfg.extrapolation_tolerance;
        if (t_query > newest.stamp + tol || t_query < oldest.stamp - tol) {
          edgeFail(child, LookupStatus::Extrapolation);
          out.available_begin = oldest.stamp;
          out.available_end = newest.stamp;
          out.message = "tracked edge " + edgeName(child) + ": time " + fmtTime(t_query) +
                        " is outside the buffered range [" + fmtTime(oldest.stamp) + ", " + fmtTime(newest.stamp) +
                        "] (tolerance " + fmtTime(tol) + " s); refusing to extrapolate";
          return false;
        }
        if (t_query >= newest.stamp - kSameStampTolerance) {
          s0 = newest;
        } else if (t_query <= oldest.stamp + kSameStampTolerance) {
          s0 = oldest;
        } else {
          const std::size_t k = b.lowerBound(t_query);  // 0 < k < count
          const TrackedSample& hi = b.at(k);
          if (hi.stamp - t_query <= kSameStampTolerance) {
            s0 = hi;
          } else {
            s0 = b.at(k - 1);
            s1 = hi;
            interpolate = true;
          }
        }
      }
      if (interpolate) {
        if (!s0.valid || !s1.valid) {
          missing(child, "the tracker reported the body lost");
          out.message += " between " + fmtTime(s0.stamp) + " and " + fmtTime(s1.stamp);
          return false;
        }
        const double gap = s1.stamp - s0.stamp;
        if (gap > cfg.max_interpolation_gap) {
          edgeFail(child, LookupStatus::Gap);
          out.available_begin = s0.stamp;
          out.available_end = s1.stamp;
          out.message = "tracked edge " + edgeName(child) + ": time " + fmtTime(t_query) +
                        " falls in a gap of " + fmtTime(gap) + " s between samples " + fmtTime(s0.stamp) + " and " +
                        fmtTime(s1.stamp) + " (max_interpolation_gap " + fmtTime(cfg.max_interpolation_gap) + " s)";
          return false;
        }
        w = (t_query - s0.stamp) / gap;
        const Quat q = s0.q.slerp(w, s1.q).normalized();
        const Vec3 t = (1.0 - w) * s0.t + w * s1.t;
        const Mat6 cov = (1.0 - w) * s0.covariance + w * s1.covariance;
        std::optional<Vec6> bounds = cfg.bounds;
        if (!bounds) {
          // Interpolate the per-sample bounds b = k sigma (exact for the interpolated bounded error).
          bounds = cfg.bound_sigmas * ((1.0 - w) * s0.covariance.diagonal().cwiseMax(0.0).cwiseSqrt() +
                                       w * s1.covariance.diagonal().cwiseMax(0.0).cwiseSqrt());
        }
        T = UncertainTransform::fromMessageUnchecked(q.toRotationMatrix(), t, cov, bounds, cfg.bound_sigmas);
      } else {
        if (!s0.valid) {
          missing(child, "the tracker reported the body lost");
          out.message += " at " + fmtTime(s0.stamp);
          return false;
        }
        T = UncertainTransform::fromMessageUnchecked(s0.R, s0.t, s0.covariance, cfg.bounds, cfg.bound_sigmas);
      }
      return true;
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
    if (!chain(us, i, T_common_source)) return;
    if (!chain(ut, j, T_common_target)) return;
    if (j == 0) {
      out.T_target_source = std::move(T_common_source);
    } else if (i == 0) {
      out.T_target_source = T_common_target.inverse();
    } else {
      out.T_target_source = T_common_target.inverseTimes(T_common_source);  // one propagation, not two
    }
    lock.unlock();
    out.point = pointErrorReport(out.T_target_source, point_source, confidence);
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
  } catch (const std::exception& e) {
    out.status = LookupStatus::InvalidArgument;
    out.message = std::string("lookup '") + target + "' <- '" + source + "' failed: " + e.what();
  } catch (...) {
    out.status = LookupStatus::InvalidArgument;
    out.message = "lookup failed with an unknown exception";
  }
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
    case LookupStatus::InvalidArgument: throw InvalidInputError(r.message);
    case LookupStatus::UnknownFrame: throw UnknownFrameError(r.message);
    case LookupStatus::NotConnected: throw NotConnectedError(r.message);
    case LookupStatus::Stale: throw StaleDataError(r.message);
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

std::vector<std::string> FrameGraph::pathNames(const LookupResult& result) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<std::string> names;
  names.reserve(result.path.size());
  for (FrameId id : result.path) {
    if (id < 0 || static_cast<std::size_t>(id) >= frames_.size()) throw UnknownFrameError("no frame with id " + std::to_string(id));
    names.push_back(frames_[id]->name);
  }
  return names;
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
    if (f->kind == EdgeKind::Static) {
      info.newest_stamp = f->provenance.time;
    } else if (f->kind == EdgeKind::Tracked) {
      std::shared_lock<std::shared_mutex> edge_lock(f->tracked->mutex);
      const TrackedBuffer& b = *f->tracked;
      info.sample_count = b.count;
      if (b.count == 0) {
        info.valid = false;
      } else {
        info.newest_stamp = b.newest().stamp;
        info.age = now_stamp - info.newest_stamp;
        info.valid = b.newest().valid && info.age <= b.config.max_age;
      }
    }
    list.push_back(std::move(info));
  }
  return list;
}

std::vector<StaticEdgeInfo> FrameGraph::staticEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<StaticEdgeInfo> edges;
  for (const auto& f : frames_) {
    if (f->kind != EdgeKind::Static) continue;
    edges.push_back(StaticEdgeInfo{frames_[f->parent]->name, f->name, f->T_static, f->static_covariance,
                                   f->static_bounds, f->provenance});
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
    std::shared_lock<std::shared_mutex> edge_lock(f->tracked->mutex);
    const TrackedBuffer& b = *f->tracked;
    info.config = b.config;
    if (b.count > 0) info.newest = b.newest();
    info.sample_count = b.count;
    info.repeated_stamps = b.repeated_stamps;
    info.dropped_out_of_order = b.dropped_out_of_order;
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

std::vector<TrackedSample> FrameGraph::trackedSamples(const std::string& body) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(body);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + body + "'");
  if (frames_[id]->kind != EdgeKind::Tracked) {
    throw TreeStructureError("frame '" + body + "' has no tracked edge");
  }
  const TrackedBuffer& b = *frames_[id]->tracked;
  std::shared_lock<std::shared_mutex> edge_lock(b.mutex);
  std::vector<TrackedSample> samples;
  samples.reserve(b.count);
  for (std::size_t k = 0; k < b.count; ++k) samples.push_back(b.at(k));
  return samples;
}

}  // namespace surgnav
