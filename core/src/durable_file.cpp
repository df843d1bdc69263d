// Durable file writes for the calibration file (see durable_file.h).
#include "durable_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "surgnav/core/errors.h"

namespace surgnav {
namespace durable_file {

std::string errnoText() { return std::strerror(errno); }

std::string dirName(const std::string& path) {
  const auto pos = path.find_last_of('/');
  if (pos == std::string::npos) return ".";
  if (pos == 0) return "/";
  return path.substr(0, pos);
}

std::string baseName(const std::string& path) {
  const auto pos = path.find_last_of('/');
  return pos == std::string::npos ? path : path.substr(pos + 1);
}

bool fileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

/// Reads a whole file; false when it cannot be opened.
bool readFile(const std::string& path, std::string& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream buf;
  buf << in.rdbuf();
  out = buf.str();
  return !in.bad();
}

void mkdirs(const std::string& dir, const std::string& file) {
  if (dir.empty() || dir == "." || dir == "/" || fileExists(dir)) return;
  mkdirs(dirName(dir), file);
  if (::mkdir(dir.c_str(), 0755) != 0 && errno != EEXIST) {
    throw ConfigError("calibration file '" + file + "': cannot create directory '" + dir + "': " + errnoText());
  }
}

void fsyncDir(const std::string& dir, const std::string& file) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) throw ConfigError("calibration file '" + file + "': cannot open directory '" + dir + "': " + errnoText());
  const int rc = ::fsync(fd);
  const std::string err = errnoText();
  ::close(fd);
  if (rc != 0) throw ConfigError("calibration file '" + file + "': fsync of directory '" + dir + "' failed: " + err);
}

/// Writes `bytes` to a new temp file next to `target`, fsyncs it and returns its path.
std::string writeTemp(const std::string& target, const std::string& bytes, const std::string& file) {
  std::string templ = dirName(target) + "/." + baseName(target) + ".tmp.XXXXXX";
  std::vector<char> buf(templ.begin(), templ.end());
  buf.push_back('\0');
  const int fd = ::mkstemp(buf.data());
  if (fd < 0) throw ConfigError("calibration file '" + file + "': cannot create temp file '" + templ + "': " + errnoText());
  const std::string tmp(buf.data());
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string err = errnoText();
      ::close(fd);
      ::unlink(tmp.c_str());
      throw ConfigError("calibration file '" + file + "': write to temp file '" + tmp + "' failed: " + err);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const std::string err = errnoText();
    ::close(fd);
    ::unlink(tmp.c_str());
    throw ConfigError("calibration file '" + file + "': fsync of temp file '" + tmp + "' failed: " + err);
  }
  if (::close(fd) != 0) {
    const std::string err = errnoText();
    ::unlink(tmp.c_str());
    throw ConfigError("calibration file '" + file + "': close of temp file '" + tmp + "' failed: " + err);
  }
  return tmp;
}

void renameOver(const std::string& from, const std::string& to, const std::string& file) {
  if (::rename(from.c_str(), to.c_str()) != 0) {
    const std::string err = errnoText();
    ::unlink(from.c_str());
    throw ConfigError("calibration file '" + file + "': rename '" + from + "' -> '" + to + "' failed: " + err);
  }
}

}  // namespace durable_file
}  // namespace surgnav
