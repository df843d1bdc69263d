// Persistence of calibrations and registrations: the calibration file (doc/conventions.md section 7).
//
// A YAML file of static edges T_parent_child with covariance and provenance, written atomically and never
// lost on a crash:
//
//   # surgnav calibration file (written by surgnav; see core/include/surgnav/core/calibration_file.h)
//   format: surgnav_calibration
//   version: 1
//   saved: "2024-05-01T12:00:00Z"            # ISO 8601 UTC
//   entries:
//     - parent: pointer
//       child: pointer_tip
//       translation: [0.0012, -0.0003, -0.1601]    # t_parent_child, m
//       rotation: [0, 0, 0, 1]                      # R_parent_child, unit quaternion x y z w (|q| = 1 +- 1e-6)
//       covariance: [36 numbers]                    # row-major over [dx dy dz drx dry drz], dt and dtheta in
//                                                   # the PARENT frame (doc/conventions.md section 3); m^2, rad^2
//       bounds: [6 numbers]                         # optional worst-case bounds (m, rad), each >= 0
//       provenance:
//         date: "2024-05-01T12:00:00Z"              # ISO 8601 UTC of the calibration
//         method: pivot                             # pivot | paired_point | set_transform | manual | ...
//         samples: 412                              # poses / fiducials used (>= 0)
//         residual: 0.00031                         # RMS fit residual, m (>= 0; pivot RMS, FRE, ...)
//         note: ""                                  # optional free text
//       image: {pixel_spacing: [sx, sy], pixel_spacing_sigma: [.., ..], elevation_sigma: ..}
//                                                   # version 3, an ultrasound image frame's pixel geometry (m/pixel,
//                                                   # m): ~calibrate_us_probe stores it with the edge
//   relations:                                      # version 2: the captured relations of consistency checks
//     - name: second_reference                      # the check's name; parent = frame_a, child = frame_b
//       parent: patient_ref                         # then the same keys as an entry
//       ...
//   devices:                                        # version 3: calibrated device clocks (~calibrate_time_offset)
//     - name: tracker2                              # the scene's device
//       clock_offset: 0.0151                        # s: graph time = device stamp + clock_offset
//       clock_offset_sigma: 0.0004                  # s
//       provenance: {date, method, samples, residual, note}   # as an entry's
//   checksum: "crc32:1a2b3c4d"                      # CRC-32 of every byte before this line
//
// Doubles are written with 17 significant digits, so values round-trip exactly. The checksum line is last:
// a truncated or partially written file has none (or a wrong one) and is refused. A hand-written file may
// say `checksum: none` to skip the check (every entry is still validated). Unknown keys are refused.
//
// Saving (saveCalibrationFile): the new content is written to a temp file in the same directory, fsync'ed,
// read back and checked, then renamed over the target, and the directory is fsync'ed. The last five good files
// are kept: before the rename the current file, if it loads and validates, is copied to <file>.bak (atomically,
// same temp/fsync/rename steps) after the older backups moved up one (<file>.bak -> <file>.bak.2 ... .bak.5). A
// current file that is corrupt is NOT copied over a backup (the good backups stay); it is moved aside to
// <file>.corrupt for inspection.
// At every instant the target is either the old or the new complete file. Saves within one process are
// serialised by a mutex; concurrent writers in different processes are not supported.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/static_edge.h"
#include "surgnav/core/types.h"

namespace surgnav {

/// Newest format version this code reads; files with a higher version are refused. A file is written with the
/// lowest version that holds its content (1: entries; 2: relations; 3: device clocks or image geometry), so that a
/// file without the newer content stays readable by older builds.
constexpr int kCalibrationFormatVersion = 3;
/// How many good previous files are kept: <file>.bak (the newest), <file>.bak.2, ... <file>.bak.5.
constexpr int kCalibrationBackups = 5;

/// The captured expectation T_a_b of a consistency check (parent = frame_a, child = frame_b).
struct StoredRelation {
  std::string name;
  StaticEdge relation;
};

/// A device's calibrated clock (~calibrate_time_offset with store).
struct StoredDeviceClock {
  std::string name;
  double clock_offset = 0.0;        ///< s
  double clock_offset_sigma = 0.0;  ///< s
  Provenance provenance;
};

struct CalibrationData {
  int version = kCalibrationFormatVersion;
  std::string saved;  ///< ISO 8601 UTC time of the save that wrote the file (set by saveCalibrationFile)
  std::vector<StaticEdge> entries;
  std::vector<StoredRelation> relations;  ///< consistency checks' captured relations (version 2)
  std::vector<StoredDeviceClock> devices;  ///< calibrated device clocks (version 3)

  /// The entry whose child is `child`, or nullptr.
  const StaticEdge* find(const std::string& child) const;
  /// Replaces the entry with the same child, or appends it.
  void upsert(const StaticEdge& entry);
  const StoredRelation* findRelation(const std::string& name) const;
  void upsertRelation(const StoredRelation& relation);
  const StoredDeviceClock* findDevice(const std::string& name) const;
  void upsertDevice(const StoredDeviceClock& clock);
  /// Removes the entry with this child; returns whether there was one.
  bool remove(const std::string& child);
};

/// The file text (with its checksum line). Validates every entry first (ConfigError naming the entry).
std::string serializeCalibration(const CalibrationData& data);
/// Parses and validates file text; `name` (e.g. the path) prefixes every error message.
CalibrationData parseCalibration(const std::string& text, const std::string& name);
/// Reads and validates one file. ConfigError "calibration file '<path>': <problem> (line N)" when it is
/// missing, unreadable, truncated, corrupt (checksum) or invalid (entry named).
CalibrationData loadCalibrationFile(const std::string& path);

struct CalibrationSaveResult {
  bool backup_updated = false;  ///< the previous good file was copied to <file>.bak
  bool previous_corrupt = false;  ///< the previous file was corrupt: backup kept, file moved aside
  std::string corrupt_path;     ///< where the corrupt previous file went (<file>.corrupt), when it was
  std::string saved;            ///< ISO 8601 UTC time written into the file
};

/// Atomic save as described above; sets data.saved in the written file. Creates missing parent directories.
/// Throws ConfigError naming the file and the failing step (nothing is replaced then).
CalibrationSaveResult saveCalibrationFile(const std::string& path, const CalibrationData& data);

enum class CalibrationSource { Main, Backup, None };
std::string toString(CalibrationSource source);

struct CalibrationLoadResult {
  CalibrationData data;
  CalibrationSource source = CalibrationSource::None;  ///< None: neither file exists (first start)
  std::string path_used;   ///< file that was loaded (empty for None)
  std::string main_error;  ///< why the main file was not used, when source == Backup
};

/// Loads <path>; when it is missing or refused, falls back to the newest backup that loads (and says so).
/// Throws ConfigError with every problem when the main file is refused and no backup loads.
CalibrationLoadResult loadCalibrationWithFallback(const std::string& path);

/// Backup k (1 = the newest): <path>.bak, <path>.bak.2, ...
std::string calibrationBackupPath(const std::string& path, int k = 1);
/// <path>.corrupt
std::string calibrationCorruptPath(const std::string& path);
/// Current time as ISO 8601 UTC, "YYYY-MM-DDTHH:MM:SSZ".
std::string isoTimestampUtc();
/// CRC-32 (IEEE 802.3, reflected, as zlib) of a byte string.
uint32_t crc32(const std::string& bytes);

}  // namespace surgnav
