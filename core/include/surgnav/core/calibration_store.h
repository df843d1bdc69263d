// The one write path of static edges (registrations, calibrations, set_transform): validate, persist when asked,
// apply to the frame graph, announce (the ROS layer republishes /tf_static), all under one writer lock and all or
// nothing; plus the write protection (lock), the audit file and the start-up load of the calibration file.
//
// Rules for a write of T_parent_child (the same at start-up for every stored entry):
//   - frame names valid (frame_name.h), parent != child, the transform and covariance valid;
//   - the parent exists in the graph; the child is not tracked (the tracker owns it), not a robot joint's child,
//     and not a root of the scene (a declared root such as `tracker` gets no parent);
//   - a child that already has a static or placeholder edge keeps its parent (a second parent is refused; a
//     placeholder is replaced only under its own parent); no loop;
//   - with store: a calibration file is configured, and the parent survives a restart (a scene frame or the child
//     of a stored edge, not a frame created with store: false);
//   - not while locked.
// Order of a write: validate -> audit intent line (one per edge; if it cannot be written the write is refused and
// nothing changes) -> persist (when store; a failed save changes nothing) -> apply to the graph -> on_change
// callback -> audit outcome line. If the graph refused the edge after it was persisted (it cannot, the rules
// above are the graph's), the previous file content is saved back and nothing changes.
//
// Start-up (load): every stored entry that passes the rules (with the entries applied before it; entries are
// applied in dependency order) replaces or adds its edge; an entry that does not fit (a frame the scene no
// longer has, a tracked child, a loop, ...) is skipped and reported by skipped(), the node starts, and the file is
// kept as it is (the skipped entry stays in it until a write of the same child replaces it).
//
// Audit: every write, accepted or refused, and every lock change appends one JSON line to <calibration_file>.audit
// (time, caller id, service, edge, old and new value, store, result, message); a write that passed validation has
// an "intent" line before it (result "intent"), so a crash between the save and the outcome still leaves the
// change audited. Without a calibration file there is no audit file (the node logs instead). A write whose intent
// line cannot be written is refused (disk full, a read-only directory); a failed outcome line, after the change, is
// reported in the result message and by auditErrors().
//
// Thread safety: every public member may be called from any thread; writes are serialised by one mutex, so the
// graph, the file and the announced edges always agree.
#pragma once

#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "surgnav/core/calibration_file.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/static_edge.h"

namespace surgnav {

struct WriteRequest {
  std::string service;  ///< set_transform, register_points, calibrate_pivot, ... (for the audit)
  std::string caller;   ///< the caller's ROS id (connection header); "" = unknown
  StaticEdge edge;      ///< T_parent_child, message-convention covariance, provenance (placeholder must be false)
  bool store = false;   ///< persist to the calibration file
};

struct WriteResult {
  bool accepted = false;
  bool created = false;    ///< a new edge (else a replacement)
  bool persisted = false;
  std::string message;     ///< what happened (accepted) or why not (refused), naming the frames
};

/// A stored entry that did not fit the scene at start-up.
struct SkippedEntry {
  StaticEdge edge;
  std::string reason;
};

/// The persistence state of one static edge, for list_frames.
struct EdgeRecord {
  bool persisted = false;  ///< the live edge is what the calibration file holds
  bool stored = false;     ///< the file holds an entry for this child (maybe not the live value)
  Provenance stored_provenance;
};

class CalibrationStore {
 public:
  using Saver = std::function<CalibrationSaveResult(const std::string& path, const CalibrationData& data)>;
  /// Called under the writer lock after every applied change with every static (non-placeholder) edge.
  using ChangeCallback = std::function<void(const std::vector<StaticEdge>& static_edges)>;

  /// `path` "" = no persistence. `saver` defaults to saveCalibrationFile (tests inject failures).
  CalibrationStore(FrameGraph& graph, const SceneConfig& scene, std::string path, Saver saver = nullptr);

  void setChangeCallback(ChangeCallback callback);

  /// Loads the file (with the backup fallback of calibration_file.h) and applies what fits. Returns one line per
  /// applied entry and per skipped one, for the log. Throws ConfigError only when neither the file nor any backup
  /// loads (a corrupt file is never silently ignored).
  std::vector<std::string> load();
  /// Where the loaded data came from (after load()).
  const CalibrationLoadResult& loadResult() const { return load_result_; }

  WriteResult write(const WriteRequest& request);
  /// Several edges in one write, all or nothing (the hand-eye calibration's two): validated, persisted in one save,
  /// applied, announced once; each audited. Every request must have the same `store`.
  WriteResult writeAll(const std::vector<WriteRequest>& requests);

  /// The captured relation of a consistency check (not an edge of the graph): persisted (always; refused without a
  /// calibration file, while locked, or for a name `allowed_names` does not hold), then announced through the
  /// relation callback. Audited like a write.
  WriteResult writeRelation(const std::string& caller, const StoredRelation& relation,
                            const std::vector<std::string>& allowed_names);
  /// The relations the calibration file holds (after load()).
  std::vector<StoredRelation> relations() const;

  /// A device's calibrated clock (~calibrate_time_offset with store): persisted (always; refused without a
  /// calibration file, while locked, or for a device `known_devices` does not hold), audited. The caller applies it
  /// to the device once accepted.
  WriteResult writeDeviceClock(const std::string& caller, const StoredDeviceClock& clock,
                               const std::vector<std::string>& known_devices);
  /// The device clocks the calibration file holds (after load()).
  std::vector<StoredDeviceClock> deviceClocks() const;

  /// Write protection; audited. Returns a message for the service reply.
  std::string setLocked(bool locked, const std::string& caller);
  bool locked() const;

  /// Writes the stored entries to the file again (save_calibration); throws ConfigError when there is no file or
  /// the save fails.
  std::string saveNow(const std::string& caller);

  bool persistent() const { return !path_.empty(); }
  const std::string& path() const { return path_; }
  std::string auditPath() const { return path_.empty() ? "" : path_ + ".audit"; }

  std::vector<SkippedEntry> skipped() const;
  EdgeRecord record(const std::string& child) const;
  /// Audit lines that could not be written (since start).
  std::uint64_t auditErrors() const;
  /// A copy of what the calibration file holds.
  CalibrationData stored() const;

 private:
  /// Throws InvalidInputError / TreeStructureError / ConfigError naming the problem (the rules of the header).
  void validateLocked(const StaticEdge& edge, bool store, bool check_lock) const;
  void applyLocked(const StaticEdge& edge);
  void announceLocked();
  void auditLocked(const std::string& service, const std::string& caller, const StaticEdge* old_edge,
                   const StaticEdge* new_edge, bool store, bool accepted, const std::string& message);
  /// One audit line; `what`, `old_json`, `new_json` are JSON values; result "intent" (written before a write
  /// changes anything: its failure refuses the write), "accepted" or "refused".
  void auditLineLocked(const std::string& service, const std::string& caller, const std::string& what,
                       const std::string& old_json, const std::string& new_json, bool store, const char* result,
                       const std::string& message);
  std::optional<StaticEdge> liveEdgeLocked(const std::string& child) const;

  FrameGraph& graph_;
  const SceneConfig scene_;
  const std::string path_;
  Saver saver_;
  ChangeCallback on_change_;
  mutable std::mutex mutex_;
  CalibrationData data_;               // what the file holds
  CalibrationLoadResult load_result_;
  std::set<std::string> durable_;      // scene frames and stored children
  std::map<std::string, bool> persisted_;  // per child written at run time or loaded: live == stored
  std::vector<SkippedEntry> skipped_;
  bool locked_ = false;
  std::uint64_t audit_errors_ = 0;
};

}  // namespace surgnav
