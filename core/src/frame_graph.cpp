#include "surgnav/core/frame_graph.h"

#include "frame_graph_frame.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/motion.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/tree_rules.h"

namespace surgnav {

namespace {

/// Serial numbers of graphs (for the per-thread lookup memo; never reused, unlike addresses).
std::atomic<std::uint64_t> g_next_graph_serial{1};


void checkStamp(Stamp stamp, const std::string& body) {
  if (!stamp.valid()) {
    throw InvalidInputError("tracked sample of '" + body + "': stamp is not finite or out of range");
  }
}

void checkTrackedConfig(const std::string& edge, const TrackedEdgeConfig& config) {
  auto positive = [&](double v, const char* field) {
    if (!(std::isfinite(v) && v > 0.0)) {
      throw InvalidInputError(edge + field + " must be finite and > 0, got " + fmtTime(v));
    }
  };
  const BufferRules& r = config.rules;
  positive(r.max_age, "max_age");
  positive(r.buffer_duration, "buffer_duration");
  positive(r.max_interpolation_gap, "max_interpolation_gap");
  positive(config.max_rotation_warning, "max_rotation_warning");
  if (!(std::isfinite(r.extrapolation_tolerance) && r.extrapolation_tolerance >= 0.0)) {
    throw InvalidInputError(edge + "extrapolation_tolerance must be finite and >= 0, got " +
                            fmtTime(r.extrapolation_tolerance));
  }
  if (r.max_samples < 2 || r.max_samples > kMaxBufferSamples) {
    // The upper limit: the ring's storage is reserved in one block at the first sample (tracked_buffer.h).
    throw InvalidInputError(edge + "max_samples must be in [2, " + std::to_string(kMaxBufferSamples) + "], got " +
                            std::to_string(r.max_samples));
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
    case LookupStatus::OutOfLimits: return "OUT_OF_LIMITS";
    case LookupStatus::NonFinite: return "NON_FINITE";
    case LookupStatus::Inconsistent: return "INCONSISTENT";
  }
  return "UNKNOWN_STATUS";
}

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

std::size_t FrameGraph::frameCount() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  return frames_.size();
}

std::string FrameGraph::frameName(FrameId id) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  if (id < 0 || static_cast<std::size_t>(id) >= frames_.size()) {
    throw UnknownFrameError("no frame with id " + std::to_string(id));
  }
  return frames_[id]->name;
}

void FrameGraph::checkTreeEdgeLocked(FrameId parent, FrameId child) const {
  checkTreeEdge(frames_[parent]->name, frames_[child]->name, [this](const std::string& name) {
    const FrameId id = findFrameLocked(name);
    return id == kNoFrame || frames_[id]->parent == kNoFrame ? std::string() : frames_[frames_[id]->parent]->name;
  });
}

void FrameGraph::setStaticImpl(const StaticEdge& edge, bool replace) {
  const std::string& parent = edge.parent;
  const std::string& child = edge.child;
  checkFrameName(parent, "parent");
  checkFrameName(child, "child");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  // Frames created for a refused edge stay as roots: harmless, and ids stay stable.
  const FrameId p = getOrAddFrameLocked(parent);
  const FrameId c = getOrAddFrameLocked(child);
  Frame& fc = *frames_[c];
  const EdgeKind kind = fc.kind();
  if (replace) {
    if (kind == EdgeKind::None) {
      throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child +
                               "' has no parent edge (use addStatic)");
    }
    if (kind == EdgeKind::Tracked || kind == EdgeKind::Joint) {
      throw TreeStructureError("cannot replace the edge '" + parent + "' -> '" + child + "': '" + child + "' is " +
                               (kind == EdgeKind::Tracked ? "tracked" : "a robot joint's child") + " from '" +
                               frames_[fc.parent]->name + "' (the " +
                               (kind == EdgeKind::Tracked ? "tracker" : "robot") + " owns it)");
    }
    // A replacement may move the edge under another parent: only the loop rule applies.
    const FrameId previous = fc.parent;
    fc.parent = kNoFrame;
    try {
      checkTreeEdgeLocked(p, c);
    } catch (...) {
      fc.parent = previous;
      throw;
    }
  } else {
    if (kind != EdgeKind::None) {
      throw TreeStructureError("edge '" + parent + "' -> '" + child + "' would give '" + child +
                               "' a second parent (frame '" + child + "' already has parent '" +
                               frames_[fc.parent]->name + "')");
    }
    checkTreeEdgeLocked(p, c);
  }
  fc.parent = p;
  fc.edge = std::make_unique<StaticEdgeSource>(edge);
  fc.tracked = nullptr;
  bumpVersion();
}

void FrameGraph::addStatic(const StaticEdge& edge) { setStaticImpl(edge, false); }

void FrameGraph::replaceStatic(const StaticEdge& edge) { setStaticImpl(edge, true); }

void FrameGraph::setTracked(const std::string& tracker, const std::string& body, const TrackedEdgeConfig& config) {
  checkFrameName(tracker, "tracker");
  checkFrameName(body, "body");
  checkTrackedConfig("tracked edge '" + tracker + "' -> '" + body + "': ", config);
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = getOrAddFrameLocked(tracker);
  const FrameId c = getOrAddFrameLocked(body);
  Frame& fc = *frames_[c];
  const EdgeKind kind = fc.kind();
  if (kind == EdgeKind::Static || kind == EdgeKind::Placeholder || kind == EdgeKind::Joint) {
    throw TreeStructureError("cannot track '" + body + "' from '" + tracker + "': it has a " +
                             (kind == EdgeKind::Joint ? "joint" : "static") + " edge from '" +
                             frames_[fc.parent]->name + "' (remove it first)");
  }
  checkTreeEdgeLocked(p, c);
  if (fc.tracked) {
    fc.tracked->buffer().reconfigure(config);  // the samples are kept
  } else {
    auto source = std::make_unique<TrackedEdgeSource>(config);
    fc.tracked = source.get();
    fc.edge = std::move(source);
  }
  fc.parent = p;
  bumpVersion();
}

void FrameGraph::setJoint(const std::string& parent, const std::string& child, std::shared_ptr<JointReadings> readings,
                          std::size_t index) {
  checkFrameName(parent, "joint parent link");
  checkFrameName(child, "joint child link");
  if (!readings) throw InvalidInputError("joint edge '" + parent + "' -> '" + child + "': no joint readings");
  std::unique_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId p = getOrAddFrameLocked(parent);
  const FrameId c = getOrAddFrameLocked(child);
  Frame& fc = *frames_[c];
  if (fc.kind() != EdgeKind::None && fc.kind() != EdgeKind::Joint) {
    throw TreeStructureError("joint edge '" + parent + "' -> '" + child + "' would give '" + child +
                             "' a second parent (it already has '" + frames_[fc.parent]->name + "')");
  }
  checkTreeEdgeLocked(p, c);
  fc.parent = p;
  fc.edge = std::make_unique<JointEdgeSource>(std::move(readings), index);
  fc.tracked = nullptr;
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
  fc.edge.reset();
  fc.tracked = nullptr;
  bumpVersion();
}

// ---------------------------------------------------------------------------------------------------------------
// Tracker input and the clock

bool FrameGraph::advanceClock(Stamp stamp) {
  Stamp current = now_.load(std::memory_order_acquire);
  while (true) {
    if (current - stamp > config_.time_jump_tolerance) return false;
    if (stamp <= current) return true;
    if (now_.compare_exchange_weak(current, stamp, std::memory_order_acq_rel)) {
      bumpVersion();
      return true;
    }
  }
}

void FrameGraph::clearBuffersLocked(Stamp new_now) {
  for (auto& f : frames_) {
    if (f->edge) f->edge->clear();
  }
  now_.store(new_now, std::memory_order_release);
  time_jumps_.fetch_add(1, std::memory_order_relaxed);
  bumpVersion();
}

InsertResult FrameGraph::setCurrentTime(Stamp now) {
  if (!now.valid()) throw InvalidInputError("current time is not finite or out of range");
  if (config_.external_clock) {
    // The clock is the caller's: it may move back by less than the tolerance (a slower clock source).
    const Stamp current = now_.load(std::memory_order_acquire);
    if (current - now <= config_.time_jump_tolerance) {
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
  if (now_.load(std::memory_order_acquire) - now <= config_.time_jump_tolerance) {
    return InsertResult::Inserted;  // someone else handled the jump
  }
  clearBuffersLocked(now);
  return InsertResult::TimeJumpCleared;
}

InsertResult FrameGraph::admitStamp(Stamp stamp) {
  if (config_.external_clock) {
    const Stamp current = now();
    return (current > Stamp() && stamp - current > config_.future_tolerance) ? InsertResult::RejectedFuture
                                                                         : InsertResult::Inserted;
  }
  advanceClock(stamp);  // a lagging sample never clears the others: only setCurrentTime decides a jump
  return InsertResult::Inserted;
}

InsertResult FrameGraph::insertSample(const std::string& body, TrackedSample& sample, bool check_covariance,
                                      bool validated, double time_sigma) {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId c = findFrameLocked(body);
  if (c == kNoFrame) throw UnknownFrameError("tracked sample for unknown frame '" + body + "'");
  Frame& f = *frames_[c];
  if (!f.tracked) {
    throw TreeStructureError("tracked sample for '" + body + "', which has no tracked edge (declare it with setTracked)");
  }
  TrackedPoseBuffer& b = f.tracked->buffer();
  if (sample.valid) {
    if (!check_covariance) {
      sample.covariance = b.config().default_covariance;
    } else if (!validated && !b.covarianceAlreadyChecked(sample.covariance)) {
      try {
        checkCovariance(sample.covariance, "covariance");
      } catch (const InvalidInputError& e) {
        throw InvalidInputError("tracked sample of '" + body + "' at " + fmtTime(sample.stamp) + ": " + e.what());
      }
      b.rememberCheckedCovariance(sample.covariance);
    }
    sample.noise = sample.covariance.diagonal();
  }
  if (admitStamp(sample.stamp) == InsertResult::RejectedFuture) {
    if (!sample.valid) {
      sample.stamp = now();  // a lost report is never refused: the body is lost now
    } else {
      f.tracked->rejected_future.fetch_add(1, std::memory_order_relaxed);
      return InsertResult::RejectedFuture;
    }
  }
  const InsertResult r = b.insert(sample, time_sigma);
  if (r != InsertResult::DroppedOutOfOrder) bumpVersion();
  return r;
}

InsertResult FrameGraph::addTrackedSample(const std::string& body, Stamp stamp, const Mat3& R, const Vec3& t,
                                          const std::optional<Mat6>& covariance, bool covariance_validated) {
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
  s.pose = RigidPose{R, t};
  s.q = Quat(R).normalized();
  if (covariance) s.covariance = *covariance;
  return insertSample(body, s, covariance.has_value(), covariance_validated);
}

InsertResult FrameGraph::addTrackedSample(const std::string& body, Stamp stamp, const Quat& q, const Vec3& t,
                                          const std::optional<Mat6>& covariance, bool covariance_validated) {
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
  s.pose = RigidPose{s.q.toRotationMatrix(), t};
  if (covariance) s.covariance = *covariance;
  return insertSample(body, s, covariance.has_value(), covariance_validated);
}

InsertResult FrameGraph::addCheckedSample(const std::string& body, TrackedSample& sample, bool covariance_given,
                                          bool covariance_validated, double time_sigma) {
  checkStamp(sample.stamp, body);
  sample.valid = true;
  return insertSample(body, sample, covariance_given, covariance_validated, time_sigma);
}

InsertResult FrameGraph::markMissing(const std::string& body, Stamp stamp) {
  checkStamp(stamp, body);
  TrackedSample s;
  s.stamp = stamp;
  s.valid = false;
  return insertSample(body, s, false);
}

VelocityEstimate FrameGraph::trackedVelocity(const std::string& body) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId c = findFrameLocked(body);
  if (c == kNoFrame || !frames_[c]->tracked) throw UnknownFrameError("no tracked body '" + body + "'");
  return frames_[c]->tracked->buffer().velocity();
}

void FrameGraph::shiftTracked(const std::string& body, double seconds) {
  {
    std::shared_lock<std::shared_mutex> lock(topology_mutex_);
    const FrameId c = findFrameLocked(body);
    if (c == kNoFrame || !frames_[c]->tracked) throw UnknownFrameError("no tracked body '" + body + "'");
    frames_[c]->tracked->buffer().shift(seconds);
  }
  bumpVersion();
}

std::uint64_t FrameGraph::repeatedStamps() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::uint64_t n = 0;
  for (const auto& f : frames_) {
    if (f->tracked) n += f->tracked->buffer().buffer().counters().repeated_stamps;
  }
  return n;
}

}  // namespace surgnav
