// Durable file writes (POSIX): the steps of an atomic replace that survives a crash or a power cut at any point.
// A new content goes to a temp file in the target's directory (writeTemp: write, fsync, close), is renamed over the
// target (renameOver) and the directory is fsync'ed (fsyncDir), so that a reader sees the old file or the new
// one, never a mix. Errors throw ConfigError "calibration file '<file>': <step> failed: <errno text>"; a failed
// step removes its temp file. Internal to surgnav_core (calibration_file.cpp).
#pragma once

#include <string>

namespace surgnav {
namespace durable_file {

std::string errnoText();
/// The directory part of a path ("." for a bare name, "/" for a file at the root).
std::string dirName(const std::string& path);
std::string baseName(const std::string& path);
bool fileExists(const std::string& path);
/// Reads a whole file; false when it cannot be opened.
bool readFile(const std::string& path, std::string& out);
/// Creates `dir` and its missing parents (0755); `file` names the calibration file in errors.
void mkdirs(const std::string& dir, const std::string& file);
void fsyncDir(const std::string& dir, const std::string& file);
/// Writes `bytes` to a new temp file next to `target`, fsyncs and closes it; returns its path.
std::string writeTemp(const std::string& target, const std::string& bytes, const std::string& file);
/// rename(2) of `from` over `to`; on failure `from` is removed.
void renameOver(const std::string& from, const std::string& to, const std::string& file);

}  // namespace durable_file
}  // namespace surgnav
