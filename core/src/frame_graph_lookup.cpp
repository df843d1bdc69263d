// Chained queries of the frame graph: the path walk, the edge evaluations at the query time, the composition
// and the per-thread memo (frame_graph.h has the rules).
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>

#include "frame_graph_frame.h"
#include "surgnav/core/errors.h"

namespace surgnav {

namespace {

/// A latest query redone this often at most when the data moved under it (see the header).
constexpr int kLookupAttempts = 3;

/// Scratch for the ancestor walks and the last successful lookup of this thread (the memo): one per thread,
/// so the happy path does not allocate after warm-up and readers share nothing.
struct Scratch {
  std::vector<FrameId> up_source, up_target;
  std::vector<FrameId> new_path;
  std::uint64_t memo_graph = 0;    // serial of the graph the memo belongs to (0 = none)
  std::uint64_t memo_version = 0;  // the graph's version when it was computed
  std::string memo_target, memo_source;
  Stamp memo_time;
  Vec3 memo_point = Vec3::Zero();
  double memo_confidence = 0.0;
  LookupResult memo_result;
};

Scratch& scratch() {
  // initial-exec: the library is loaded with the program, so its thread-locals are static TLS and read without a
  // __tls_get_addr call (~300 instructions per tracker message of the node, doc/scaling.md).
  thread_local Scratch s __attribute__((tls_model("initial-exec")));
  return s;
}

bool finiteReport(const LookupResult& r) {
  const ErrorFigures& p = r.point.position;
  const ErrorFigures& o = r.point.orientation;
  return r.point.point.position.allFinite() && r.point.point.covariance.allFinite() && std::isfinite(p.rms) &&
         std::isfinite(p.bound) && std::isfinite(p.worst_case) && std::isfinite(o.rms) && std::isfinite(o.bound) &&
         std::isfinite(o.worst_case) && r.T_target_source.covariance().allFinite();
}

// The path and its names are kept (lookupOnce replaces them only when the walk finds another path; a failure
// before the walk clears them, clearPath).
void resetResult(LookupResult& out, Stamp time) {
  out.status = LookupStatus::Ok;
  out.stamp = Stamp();
  out.max_interpolated_rotation = 0.0;
  out.sample_distance = 0.0;
  out.warning.clear();
  out.offending_child = out.offending_parent = kNoFrame;
  out.age = out.max_age = 0.0;
  out.requested_time = time;
  out.available_begin = out.available_end = Stamp();
  out.message.clear();
}

void clearPath(LookupResult& out) {
  out.path.clear();
  out.path_names.clear();
}

}  // namespace

std::string FrameGraph::edgeNameLocked(FrameId child) const {
  return "'" + frames_[frames_[child]->parent]->name + "' -> '" + frames_[child]->name + "'";
}

bool FrameGraph::failLookup(LookupResult& out, LookupStatus status, std::string message, FrameId child) const {
  out.status = status;
  out.message = std::move(message);
  out.stamp = out.requested_time.isZero() ? now() : out.requested_time;
  if (child != kNoFrame) {
    out.offending_child = child;
    out.offending_parent = frames_[child]->parent;
  }
  return true;
}

bool FrameGraph::evaluateEdgeLocked(FrameId child, Stamp t_query, bool latest, Stamp now_stamp,
                                    UncertainTransform& scratch, const UncertainTransform*& T, LookupResult& out,
                                    bool& moved) const {
  const Frame& f = *frames_[child];
  BufferFailure bf;
  double rotation = 0.0;
  const BufferStatus st = f.edge->evaluate(t_query, latest, now_stamp, scratch, T, bf, rotation);
  if (st == BufferStatus::Ok) {
    if (rotation > out.max_interpolated_rotation) {
      out.max_interpolated_rotation = rotation;
      const double limit = f.edge->maxRotationWarning();
      if (rotation > limit) {
        out.warning = "interpolated across " + fmtTime(rotation * 180.0 / M_PI) + " deg of rotation on " +
                      edgeNameLocked(child) + " (max_rotation_warning " + fmtTime(limit * 180.0 / M_PI) + " deg)";
      }
    }
    return true;
  }
  if (latest && st == BufferStatus::Extrapolation && t_query < bf.begin) {
    moved = true;  // pruned since the common time was read: redo the lookup
    return false;
  }
  const std::string edge = std::string(toString(f.kind())) + " edge " + edgeNameLocked(child);
  std::string message;
  switch (st) {
    case BufferStatus::NoData: message = edge + " has NO_DATA: no sample received yet"; break;
    case BufferStatus::Missing:
      message = edge + " is MISSING: " + f.edge->missingReason() +
                (bf.between ? " between " + fmtTime(bf.begin) + " and " + fmtTime(bf.end) : " at " + fmtTime(bf.lost_at));
      break;
    case BufferStatus::OutOfLimits:
      message = edge + " is OUT_OF_LIMITS at " + fmtTime(bf.lost_at) + ": " + f.edge->outOfLimitsReason();
      break;
    case BufferStatus::Stale:
      out.age = bf.age;
      out.max_age = bf.max_age;
      message = edge + " is STALE: newest sample " + fmtTime(bf.end) + " is " + fmtTime(bf.age) + " s old (max_age " +
                fmtTime(bf.max_age) + " s)";
      break;
    case BufferStatus::Extrapolation:
      message = edge + ": time " + fmtTime(t_query) + " is outside the buffered range [" + fmtTime(bf.begin) + ", " +
                fmtTime(bf.end) + "]; refusing to extrapolate";
      break;
    case BufferStatus::Gap:
      message = edge + ": time " + fmtTime(t_query) + " falls in a gap of " + fmtTime(bf.end - bf.begin) +
                " s between samples " + fmtTime(bf.begin) + " and " + fmtTime(bf.end) +
                " (larger than max_interpolation_gap)";
      break;
    case BufferStatus::Ok: break;
  }
  out.available_begin = bf.begin;
  out.available_end = bf.end;
  failLookup(out, toLookupStatus(st), std::move(message), child);
  return false;
}

void FrameGraph::tryLookup(const std::string& target, const std::string& source, Stamp time,
                           const Vec3& point_source, double confidence, LookupResult& out,
                           const Mat3* point_covariance) const noexcept {
  try {
    for (int attempt = 0; attempt < kLookupAttempts; ++attempt) {
      if (lookupOnce(target, source, time, point_source, confidence, out, point_covariance)) return;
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

// One attempt: checks the query, the memo, the path, placeholders and the common time, then evaluates and
// composes the two half-chains (source up to the common ancestor, target up to it). Each step is a few lines
// here and its own helper where it grows; the whole stays one function because every step fills `out` and
// returns early on the first failure, which reads best in order. Returns false only when a latest query must
// be redone (the data moved under it).
bool FrameGraph::lookupOnce(const std::string& target, const std::string& source, Stamp time,
                            const Vec3& point_source, double confidence, LookupResult& out,
                            const Mat3* point_covariance) const {
  resetResult(out, time);
  // A failure before the walk has no path.
  if (target.empty() || source.empty() || !time.valid() || !point_source.allFinite()) clearPath(out);
  if (target.empty() || source.empty()) {
    return failLookup(out, LookupStatus::InvalidArgument,
                      std::string(target.empty() ? "target" : "source") + " frame name is empty");
  }
  if (!time.valid()) return failLookup(out, LookupStatus::InvalidArgument, "query time is not finite or out of range");
  if (!point_source.allFinite()) {
    std::ostringstream s;
    s << "query point in '" << source << "' is not finite: [" << point_source.transpose() << "]";
    return failLookup(out, LookupStatus::InvalidArgument, s.str());
  }
  if (confidence == 0.0) confidence = kDefaultConfidence;
  if (!(confidence > 0.0 && confidence < 1.0)) {
    clearPath(out);
    return failLookup(out, LookupStatus::InvalidArgument, "confidence must be in (0, 1), got " + fmtTime(confidence));
  }

  // The memo: the same query on an unchanged graph returns the same answer. The version is read before
  // computing and bumped after every mutation, so a result is tagged with a version no newer than its data.
  Scratch& sc = scratch();
  const std::uint64_t version = version_.load(std::memory_order_acquire);
  const bool memoize = config_.memoize_lookups && !point_covariance;  // the memo keys no point covariance
  if (memoize && sc.memo_graph == serial_ && sc.memo_version == version && sc.memo_time == time &&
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
    clearPath(out);
    return failLookup(out, LookupStatus::UnknownFrame,
                      "unknown frame '" + name + "' (" + (t_id == kNoFrame ? "target" : "source") + " of the query '" +
                          target + "' <- '" + source + "')");
  }
  // Ancestor chains, each ending at its root; us[i] == ut[j] is the lowest common ancestor.
  std::vector<FrameId>& us = sc.up_source;
  std::vector<FrameId>& ut = sc.up_target;
  us.clear();
  ut.clear();
  for (FrameId a = s_id; a != kNoFrame; a = frames_[a]->parent) us.push_back(a);
  for (FrameId a = t_id; a != kNoFrame; a = frames_[a]->parent) ut.push_back(a);
  if (us.back() != ut.back()) {
    clearPath(out);
    failLookup(out, LookupStatus::NotConnected,
               "frames '" + target + "' and '" + source + "' are not connected (their roots are '" +
                   frames_[ut.back()]->name + "' and '" + frames_[us.back()]->name + "')");
    out.offending_child = s_id;
    out.offending_parent = t_id;
    return true;
  }
  std::size_t i = us.size() - 1, j = ut.size() - 1;
  while (i > 0 && j > 0 && us[i - 1] == ut[j - 1]) {
    --i;
    --j;
  }
  std::vector<FrameId>& path = sc.new_path;
  path.clear();
  for (std::size_t k = 0; k <= i; ++k) path.push_back(us[k]);
  for (std::size_t k = j; k-- > 0;) path.push_back(ut[k]);
  // The names only when the path changed: a reused result (a watch asks for the same chain at every sample) keeps
  // them, and path_names always belongs to path (see resetResult).
  if (sc.new_path != out.path) {
    out.path = sc.new_path;
    out.path_names.resize(out.path.size());
    for (std::size_t k = 0; k < out.path.size(); ++k) out.path_names[k] = frames_[out.path[k]]->name;
  }

  // Placeholders first, on both half-chains: whatever the data, a chain through one is not calibrated.
  const std::pair<const std::vector<FrameId>*, std::size_t> halves[2] = {{&us, i}, {&ut, j}};
  for (const auto& [up, n] : halves) {
    for (std::size_t k = 0; k < n; ++k) {
      const FrameId c = (*up)[k];
      if (frames_[c]->kind() == EdgeKind::Placeholder) {
        return failLookup(out, LookupStatus::Uncalibrated,
                          "edge " + edgeNameLocked(c) + " is only a placeholder (UNCALIBRATED): register or calibrate "
                          "it first (register_points / calibrate_pivot / set_transform)", c);
      }
    }
  }
  // The query time: 0 = the oldest newest sample of the buffered edges on the chain.
  const bool latest = time.isZero();
  Stamp t_query = latest ? Stamp::max() : time;
  bool any_buffered = false;
  for (const auto& [up, n] : halves) {
    for (std::size_t k = 0; latest && k < n; ++k) {
      const FrameId c = (*up)[k];
      const Frame& f = *frames_[c];
      if (!f.buffered()) continue;
      any_buffered = true;
      Stamp newest;
      if (!f.edge->newestStamp(newest)) {
        return failLookup(out, LookupStatus::NoData,
                          std::string(toString(f.kind())) + " edge " + edgeNameLocked(c) +
                              " has NO_DATA: no sample received yet", c);
      }
      t_query = std::min(t_query, newest);
    }
  }
  if (latest && !any_buffered) t_query = Stamp();

  // T_common_source = T(us[i-1]) ... T(us[0]); T_common_target likewise; then T_target_source.
  const Stamp now_stamp = now();
  bool moved = false;
  UncertainTransform scratch, T_common_source, T_common_target;
  const UncertainTransform* edge_T = nullptr;
  auto chain = [&](const std::vector<FrameId>& up, std::size_t n, UncertainTransform& T) -> bool {
    for (std::size_t k = n; k-- > 0;) {
      if (!evaluateEdgeLocked(up[k], t_query, latest, now_stamp, scratch, edge_T, out, moved)) return false;
      if (k == n - 1) T = *edge_T; else T = T * *edge_T;
    }
    return true;
  };
  if (!chain(us, i, T_common_source) || !chain(ut, j, T_common_target)) return !moved;
  if (!latest) {
    for (const auto& [up, n] : halves) {
      for (std::size_t k = 0; k < n; ++k) {
        const Frame& f = *frames_[(*up)[k]];
        if (f.buffered()) out.sample_distance = std::max(out.sample_distance, f.edge->nearestSampleDistance(t_query));
      }
    }
  }
  if (j == 0) {
    out.T_target_source = std::move(T_common_source);
  } else if (i == 0) {
    out.T_target_source = T_common_target.inverse();
  } else {
    out.T_target_source = T_common_target.inverseTimes(T_common_source);  // one propagation, not two
  }
  lock.unlock();
  out.stamp = t_query;
  out.point = point_covariance ? pointErrorReport(out.T_target_source, point_source, *point_covariance,
                                                  config_.bound_sigmas, confidence)
                               : pointErrorReport(out.T_target_source, point_source, confidence);
  if (!finiteReport(out)) {
    return failLookup(out, LookupStatus::NonFinite,
                      "lookup '" + target + "' <- '" + source + "': the propagated covariance or a figure is not "
                      "finite (a covariance on the chain is too large); refusing to report it");
  }
  if (memoize) {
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
    case LookupStatus::NonFinite:
    case LookupStatus::Inconsistent: throw InvalidInputError(r.message);
    case LookupStatus::UnknownFrame: throw UnknownFrameError(r.message);
    case LookupStatus::NotConnected: throw NotConnectedError(r.message);
    case LookupStatus::Uncalibrated: throw UncalibratedError(r.message);
    case LookupStatus::Stale: throw StaleDataError(r.message);
    case LookupStatus::NoData:
    case LookupStatus::Missing: throw MissingDataError(r.message);
    case LookupStatus::Extrapolation:
    case LookupStatus::Gap: throw ExtrapolationError(r.message);
    case LookupStatus::OutOfLimits: throw InvalidInputError(r.message);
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

}  // namespace surgnav
