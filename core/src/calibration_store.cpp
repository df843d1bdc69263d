#include "surgnav/core/calibration_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/tree_rules.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

std::string jsonString(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += ch;
    }
  }
  return out + "\"";
}

std::string jsonNumbers(const double* v, int n) {
  std::ostringstream o;
  o.precision(17);
  o << "[";
  for (int i = 0; i < n; ++i) o << (i ? ", " : "") << v[i];
  o << "]";
  return o.str();
}

std::string jsonEdge(const StaticEdge* e) {
  if (!e) return "null";
  const Eigen::Vector4d q = quaternionToXyzw(quaternionFromMatrix(e->rotation()));
  const Vec6 sigma = e->covariance().diagonal().cwiseMax(0.0).cwiseSqrt();
  return "{\"parent\": " + jsonString(e->parent) + ", \"child\": " + jsonString(e->child) +
         ", \"translation\": " + jsonNumbers(e->translation().data(), 3) + ", \"rotation_xyzw\": " +
         jsonNumbers(q.data(), 4) + ", \"sigmas\": " + jsonNumbers(sigma.data(), 6) +
         ", \"method\": " + jsonString(e->provenance.method) + ", \"date\": " + jsonString(e->provenance.date) + "}";
}

/// Appends one line with O_APPEND (atomic for a line this size) and fsyncs it.
bool appendLine(const std::string& path, const std::string& line, std::string& error) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) {
    error = std::strerror(errno);
    return false;
  }
  const std::string text = line + "\n";
  std::size_t done = 0;
  bool ok = true;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      error = std::strerror(errno);
      ok = false;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (ok && ::fsync(fd) != 0) {
    error = std::strerror(errno);
    ok = false;
  }
  ::close(fd);
  return ok;
}

}  // namespace

CalibrationStore::CalibrationStore(FrameGraph& graph, const SceneConfig& scene, std::string path, Saver saver)
    : graph_(graph), scene_(scene), path_(std::move(path)), saver_(std::move(saver)), locked_(scene.locked) {
  if (!saver_) saver_ = [](const std::string& p, const CalibrationData& d) { return saveCalibrationFile(p, d); };
  for (const FrameConfig& f : scene_.frames) durable_.insert(f.name);
}

void CalibrationStore::setChangeCallback(ChangeCallback callback) {
  std::lock_guard<std::mutex> lock(mutex_);
  on_change_ = std::move(callback);
}

std::vector<std::string> CalibrationStore::load() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> log;
  if (path_.empty()) return log;
  load_result_ = loadCalibrationWithFallback(path_);
  data_ = load_result_.data;
  // Dependency order: an entry whose parent is the child of a later entry waits for it (repeat until no progress).
  std::vector<const StaticEdge*> pending;
  for (const StaticEdge& e : data_.entries) pending.push_back(&e);
  std::map<const StaticEdge*, std::string> reasons;
  for (bool progress = true; progress && !pending.empty();) {
    progress = false;
    for (auto it = pending.begin(); it != pending.end();) {
      const StaticEdge& e = **it;
      try {
        validateLocked(e, true, false);  // the lock protects against writers, not against the start-up
        const bool existed = liveEdgeLocked(e.child).has_value();
        applyLocked(e);
        persisted_[e.child] = true;
        durable_.insert(e.child);
        std::ostringstream line;
        line << e.child << " <- " << e.parent << ": " << (existed ? "replaces the scene edge" : "new static frame")
             << " (" << e.provenance.method << ", " << e.provenance.date << ", " << e.provenance.samples
             << " samples, residual " << e.provenance.residual << " m)";
        log.push_back(line.str());
        it = pending.erase(it);
        progress = true;
      } catch (const Error& ex) {
        reasons[&e] = ex.what();
        ++it;
      }
    }
  }
  for (const StaticEdge* e : pending) {
    skipped_.push_back(SkippedEntry{*e, reasons[e]});
    log.push_back("SKIPPED stored entry " + e->name() + " (it does not fit the scene; the file is kept as it is): " +
                  reasons[e]);
  }
  if (!data_.entries.empty()) announceLocked();
  return log;
}

std::optional<StaticEdge> CalibrationStore::liveEdgeLocked(const std::string& child) const {
  for (const StaticEdge& e : graph_.staticEdges())
    if (e.child == child) return e;
  return std::nullopt;
}

void CalibrationStore::validateLocked(const StaticEdge& edge, bool store, bool check_lock) const {
  const std::string what = "edge " + edge.name();
  checkFrameName(edge.parent, "parent_frame");
  checkFrameName(edge.child, "child_frame");
  if (edge.parent == edge.child) throw TreeStructureError(what + ": a frame cannot be its own parent");
  if (edge.placeholder) throw InvalidInputError(what + ": a placeholder cannot be written");
  if (check_lock && locked_) {
    throw ConfigError(what + ": refused, the node is locked (write-protected; ~lock with data: false unlocks it)");
  }
  if (!graph_.hasFrame(edge.parent)) {
    throw UnknownFrameError(what + ": unknown parent frame '" + edge.parent + "' (the parent of a new edge must exist)");
  }
  if (graph_.hasFrame(edge.child)) {
    const EdgeKind kind = graph_.edgeKind(edge.child);
    if (kind == EdgeKind::Tracked) {
      throw TreeStructureError(what + ": '" + edge.child + "' is a tracked body: its edge belongs to the tracker");
    }
    if (kind == EdgeKind::Joint) {
      throw TreeStructureError(what + ": '" + edge.child + "' is a link of a robot: its edge belongs to the robot's joint");
    }
    const FrameConfig* declared = scene_.findFrame(edge.child);
    if (kind == EdgeKind::None && declared && declared->kind == FrameConfig::Kind::Root) {
      throw TreeStructureError(what + ": '" + edge.child + "' is a root of the scene: it gets no parent (declare the "
                               "edge in the scene, as a placeholder, to register it at run time)");
    }
    try {
      checkTreeEdge(edge.parent, edge.child, [this](const std::string& f) {
        return graph_.hasFrame(f) ? graph_.parentOf(f) : std::string();
      });
    } catch (const TreeStructureError& e) {
      std::string message = e.what();
      if (message.find("second parent") != std::string::npos) {
        message += std::string(kind == EdgeKind::Placeholder ? " (its edge is a placeholder)" : "") +
                   ": an edge is replaced only under its own parent";
      }
      throw TreeStructureError(message);
    }
  }
  if (store) {
    if (path_.empty()) {
      throw ConfigError(what + ": no calibration file is configured (calibration_file none or empty): nothing can be "
                        "persisted; call with store: false to apply the edge until the node restarts");
    }
    if (!durable_.count(edge.parent)) {
      throw TreeStructureError(what + ": the parent '" + edge.parent + "' exists only until the node restarts (it "
                               "was set with store: false); store that edge first");
    }
  }
}

void CalibrationStore::applyLocked(const StaticEdge& edge) {
  // As a restart loads it (calibration_file.h keeps R, t, the covariance and the bounds).
  StaticEdge e = normalized(edge, scene_.bound_sigmas);
  e.placeholder = false;
  const EdgeKind kind = graph_.hasFrame(e.child) ? graph_.edgeKind(e.child) : EdgeKind::None;
  if (kind == EdgeKind::Static || kind == EdgeKind::Placeholder) {
    graph_.replaceStatic(e);
  } else {
    graph_.addStatic(e);
  }
}

void CalibrationStore::announceLocked() {
  if (!on_change_) return;
  std::vector<StaticEdge> edges;
  for (StaticEdge& e : graph_.staticEdges())
    if (!e.placeholder) edges.push_back(std::move(e));
  on_change_(edges);
}

void CalibrationStore::auditLocked(const std::string& service, const std::string& caller, const StaticEdge* old_edge,
                                   const StaticEdge* new_edge, bool store, bool accepted, const std::string& message) {
  auditLineLocked(service, caller, new_edge ? jsonString(new_edge->parent + " -> " + new_edge->child) : "null",
                  jsonEdge(old_edge), jsonEdge(new_edge), store, accepted ? "accepted" : "refused", message);
}

void CalibrationStore::auditLineLocked(const std::string& service, const std::string& caller, const std::string& what,
                                       const std::string& old_json, const std::string& new_json, bool store,
                                       const char* result, const std::string& message) {
  if (path_.empty()) return;
  const std::string line = "{\"time\": " + jsonString(isoTimestampUtc()) + ", \"caller\": " + jsonString(caller) +
                           ", \"service\": " + jsonString(service) + ", \"edge\": " + what + ", \"old\": " + old_json +
                           ", \"new\": " + new_json + ", \"store\": " + (store ? "true" : "false") + ", \"result\": " +
                           jsonString(result) + ", \"message\": " + jsonString(message) + "}";
  std::string error;
  if (!appendLine(auditPath(), line, error)) ++audit_errors_;
}

WriteResult CalibrationStore::write(const WriteRequest& request) { return writeAll({request}); }

WriteResult CalibrationStore::writeAll(const std::vector<WriteRequest>& requests) {
  std::lock_guard<std::mutex> lock(mutex_);
  WriteResult result;
  if (requests.empty()) {
    result.message = "nothing to write";
    return result;
  }
  const bool store = requests.front().store;
  std::vector<std::optional<StaticEdge>> old;
  for (const WriteRequest& r : requests) old.push_back(liveEdgeLocked(r.edge.child));
  const std::uint64_t audit_errors_before = audit_errors_;
  auto finish = [&](bool accepted, const std::string& message) {
    result.accepted = accepted;
    result.message = message;
    for (std::size_t k = 0; k < requests.size(); ++k) {
      auditLocked(requests[k].service, requests[k].caller, old[k] ? &*old[k] : nullptr, &requests[k].edge,
                  requests[k].store, accepted, message);
    }
    if (audit_errors_ != audit_errors_before) {
      result.message += "; WARNING: the audit line could not be written to '" + auditPath() + "'";
    }
    return result;
  };
  std::string names;
  for (const WriteRequest& r : requests) {
    if (r.store != store) return finish(false, "a write of several edges stores all or none of them");
    names += (names.empty() ? "" : " and ") + ("edge " + r.edge.name());
    try {
      validateLocked(r.edge, r.store, true);
    } catch (const Error& e) {
      return finish(false, e.what());
    }
  }
  // The audit first: the intent of every edge, before anything changes. A write that cannot be audited is not made
  // (a crash after the save then still leaves its line; the outcome line follows in finish()).
  if (!path_.empty()) {
    const std::uint64_t before_intent = audit_errors_;
    for (std::size_t k = 0; k < requests.size(); ++k) {
      auditLineLocked(requests[k].service, requests[k].caller,
                      jsonString(requests[k].edge.parent + " -> " + requests[k].edge.child),
                      jsonEdge(old[k] ? &*old[k] : nullptr), jsonEdge(&requests[k].edge), requests[k].store, "intent",
                      "");
    }
    if (audit_errors_ != before_intent) {
      return finish(false, names + " NOT applied: the audit line could not be written to '" + auditPath() +
                               "' (a write that cannot be audited is not made); nothing changed");
    }
  }
  CalibrationData before = data_;
  std::string note;
  if (store) {
    CalibrationData candidate = data_;
    for (const WriteRequest& r : requests) {
      StaticEdge stored = r.edge;
      stored.placeholder = false;
      candidate.upsert(stored);
    }
    try {
      const CalibrationSaveResult saved = saver_(path_, candidate);
      note = "; saved " + std::to_string(candidate.entries.size()) + " calibration(s) to '" + path_ + "'";
      if (saved.previous_corrupt) {
        note += " (the previous file was corrupt and was moved to '" + saved.corrupt_path + "')";
      }
    } catch (const std::exception& e) {
      return finish(false, names + " NOT applied: the calibration file could not be saved (" + e.what() +
                               "); nothing changed");
    }
    data_ = std::move(candidate);
    for (const WriteRequest& r : requests) {
      for (auto it = skipped_.begin(); it != skipped_.end();) it = it->edge.child == r.edge.child ? skipped_.erase(it) : it + 1;
    }
  }
  std::size_t applied = 0;
  try {
    for (; applied < requests.size(); ++applied) applyLocked(requests[applied].edge);
  } catch (const std::exception& e) {
    // All or nothing: the edges applied so far go back, and the file.
    std::string restore;
    for (std::size_t k = applied; k-- > 0;) {
      try {
        if (old[k]) applyLocked(*old[k]);
      } catch (const std::exception& e2) {
        restore += "; restoring " + requests[k].edge.name() + " failed: " + e2.what();
      }
    }
    if (store) {
      try {
        saver_(path_, before);
        data_ = before;
      } catch (const std::exception& e2) {
        restore += "; restoring the previous calibration file failed too: " + std::string(e2.what());
      }
    }
    return finish(false, "edge " + requests[applied].edge.name() + " refused by the frame graph: " + e.what() + restore);
  }
  bool any_old = false;
  for (std::size_t k = 0; k < requests.size(); ++k) {
    persisted_[requests[k].edge.child] = store;
    if (store) durable_.insert(requests[k].edge.child);
    any_old = any_old || old[k].has_value();
  }
  result.created = !any_old;
  result.persisted = store;
  announceLocked();
  return finish(true, names + " " + (requests.size() == 1 ? (any_old ? "replaced" : "created") : "written") +
                          (store ? note : " (not persisted: lost when the node restarts)"));
}

WriteResult CalibrationStore::writeRelation(const std::string& caller, const StoredRelation& relation,
                                            const std::vector<std::string>& allowed_names) {
  std::lock_guard<std::mutex> lock(mutex_);
  WriteResult result;
  const StoredRelation* previous = data_.findRelation(relation.name);
  const std::optional<StaticEdge> old = previous ? std::optional<StaticEdge>(previous->relation) : std::nullopt;
  auto finish = [&](bool accepted, const std::string& message) {
    result.accepted = accepted;
    result.message = message;
    auditLocked("capture_relation", caller, old ? &*old : nullptr, &relation.relation, true, accepted, message);
    return result;
  };
  const std::string what = "relation '" + relation.name + "' " + relation.relation.name();
  if (std::find(allowed_names.begin(), allowed_names.end(), relation.name) == allowed_names.end()) {
    return finish(false, what + ": no consistency check of that name in the scene");
  }
  if (locked_) return finish(false, what + ": refused, the node is locked (write-protected)");
  if (path_.empty()) {
    return finish(false, what + ": no calibration file is configured: a relation is only kept when it is persisted");
  }
  CalibrationData candidate = data_;
  candidate.upsertRelation(relation);
  try {
    saver_(path_, candidate);
  } catch (const std::exception& e) {
    return finish(false, what + " NOT captured: the calibration file could not be saved (" + e.what() + ")");
  }
  data_ = std::move(candidate);
  result.created = !old;
  result.persisted = true;
  return finish(true, what + (old ? " replaced" : " captured") + "; saved to '" + path_ + "'");
}

namespace {
std::string jsonClock(const StoredDeviceClock* d) {
  if (!d) return "null";
  return "{\"device\": " + jsonString(d->name) + ", \"clock_offset\": " + jsonNumbers(&d->clock_offset, 1) +
         ", \"clock_offset_sigma\": " + jsonNumbers(&d->clock_offset_sigma, 1) + ", \"method\": " +
         jsonString(d->provenance.method) + ", \"date\": " + jsonString(d->provenance.date) + "}";
}
}  // namespace

WriteResult CalibrationStore::writeDeviceClock(const std::string& caller, const StoredDeviceClock& clock,
                                               const std::vector<std::string>& known_devices) {
  std::lock_guard<std::mutex> lock(mutex_);
  WriteResult result;
  const StoredDeviceClock* previous = data_.findDevice(clock.name);
  const std::optional<StoredDeviceClock> old = previous ? std::optional<StoredDeviceClock>(*previous) : std::nullopt;
  auto finish = [&](bool accepted, const std::string& message) {
    result.accepted = accepted;
    result.message = message;
    auditLineLocked("calibrate_time_offset", caller, jsonString("device " + clock.name), jsonClock(old ? &*old : nullptr),
                    jsonClock(&clock), true, accepted ? "accepted" : "refused", message);
    return result;
  };
  const std::string what = "clock of device '" + clock.name + "'";
  if (std::find(known_devices.begin(), known_devices.end(), clock.name) == known_devices.end()) {
    return finish(false, what + ": no device of that name in the scene");
  }
  if (locked_) return finish(false, what + ": refused, the node is locked (write-protected)");
  if (path_.empty()) return finish(false, what + ": no calibration file is configured: nothing can be persisted");
  const std::uint64_t before_intent = audit_errors_;
  auditLineLocked("calibrate_time_offset", caller, jsonString("device " + clock.name), jsonClock(old ? &*old : nullptr),
                  jsonClock(&clock), true, "intent", "");
  if (audit_errors_ != before_intent) {
    return finish(false, what + " NOT stored: the audit line could not be written to '" + auditPath() +
                             "' (a write that cannot be audited is not made)");
  }
  CalibrationData candidate = data_;
  candidate.upsertDevice(clock);
  try {
    saver_(path_, candidate);
  } catch (const std::exception& e) {
    return finish(false, what + " NOT stored: the calibration file could not be saved (" + e.what() + ")");
  }
  data_ = std::move(candidate);
  result.created = !old;
  result.persisted = true;
  return finish(true, what + " " + (old ? "replaced" : "stored") + " (offset " + fmt(clock.clock_offset * 1e3) +
                          " ms, sigma " + fmt(clock.clock_offset_sigma * 1e3) + " ms); saved to '" + path_ + "'");
}

std::vector<StoredDeviceClock> CalibrationStore::deviceClocks() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return data_.devices;
}

std::vector<StoredRelation> CalibrationStore::relations() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return data_.relations;
}

std::string CalibrationStore::setLocked(bool locked, const std::string& caller) {
  std::lock_guard<std::mutex> lock(mutex_);
  const bool was = locked_;
  locked_ = locked;
  const std::string message = std::string(locked ? "locked" : "unlocked") +
                              (was == locked ? " (unchanged)" : "") +
                              (locked ? ": every service that changes the graph or the calibration file refuses"
                                      : ": writes are accepted");
  auditLocked("lock", caller, nullptr, nullptr, false, true, message);
  return message;
}

bool CalibrationStore::locked() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return locked_;
}

std::string CalibrationStore::saveNow(const std::string& caller) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (path_.empty()) throw ConfigError("no calibration file configured: nothing can be persisted");
  if (locked_) {
    auditLocked("save_calibration", caller, nullptr, nullptr, true, false, "locked");
    throw ConfigError("save_calibration refused: the node is locked (write-protected)");
  }
  const CalibrationSaveResult r = saver_(path_, data_);
  std::string note = "saved " + std::to_string(data_.entries.size()) + " calibration(s) to '" + path_ + "'";
  if (r.previous_corrupt) note += " (the previous file was corrupt and was moved to '" + r.corrupt_path + "')";
  auditLocked("save_calibration", caller, nullptr, nullptr, true, true, note);
  return note;
}

std::vector<SkippedEntry> CalibrationStore::skipped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return skipped_;
}

EdgeRecord CalibrationStore::record(const std::string& child) const {
  std::lock_guard<std::mutex> lock(mutex_);
  EdgeRecord r;
  if (const StaticEdge* e = data_.find(child)) {
    r.stored = true;
    r.stored_provenance = e->provenance;
  }
  const auto it = persisted_.find(child);
  r.persisted = it != persisted_.end() && it->second;
  return r;
}

std::uint64_t CalibrationStore::auditErrors() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return audit_errors_;
}

CalibrationData CalibrationStore::stored() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return data_;
}

}  // namespace surgnav
