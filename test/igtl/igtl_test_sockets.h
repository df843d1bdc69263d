// Raw POSIX sockets and process figures for the hostile-client tests of the OpenIGTLink server (ROS-free):
// connections from a chosen local source address, hand-made POINT bodies, and the process's RSS and thread
// count from /proc/self/status.
#pragma once

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "igtl_test_client.h"

namespace igtl_test {

/// A TCP connection to address:port, from `source` when given (any 127.x.y.z is local on Linux); -1 when
/// refused.
inline int rawConnect(const std::string& address, int port, const std::string& source = "") {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (!source.empty()) {
    sockaddr_in local{};
    local.sin_family = AF_INET;
    inet_pton(AF_INET, source.c_str(), &local.sin_addr);
    if (::bind(fd, reinterpret_cast<sockaddr*>(&local), sizeof local) != 0) {
      ::close(fd);
      return -1;
    }
  }
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(port));
  inet_pton(AF_INET, address.c_str(), &to.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

/// The local port of a connected socket.
inline int localEndpointPort(int fd) {
  sockaddr_in local{};
  socklen_t length = sizeof local;
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &length) != 0) return -1;
  return ntohs(local.sin_port);
}

inline bool rawSend(int fd, const std::vector<unsigned char>& bytes) {
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t r = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (r <= 0) return false;
    sent += static_cast<std::size_t>(r);
  }
  return true;
}

/// True when the peer closes (EOF or reset) within the timeout; whatever it sent before is discarded.
inline bool rawClosedByPeer(int fd, double timeout_s) {
  const auto end = after(timeout_s);
  unsigned char buffer[4096];
  while (Clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    const ssize_t r = ::recv(fd, buffer, sizeof buffer, 0);
    if (r == 0 || (r < 0 && errno != EAGAIN && errno != EINTR)) return true;
  }
  return false;
}

/// A 58-byte header (big-endian), CRC of `body` unless `crc` is given.
inline std::vector<unsigned char> header(std::uint16_t version, const std::string& type, const std::string& device,
                                         std::uint64_t body_size, const std::vector<unsigned char>& body) {
  igtl_header h;
  std::memset(&h, 0, sizeof h);
  h.version = version;
  std::memcpy(h.name, type.data(), std::min<std::size_t>(type.size(), IGTL_HEADER_TYPE_SIZE));
  std::memcpy(h.device_name, device.data(), std::min<std::size_t>(device.size(), IGTL_HEADER_NAME_SIZE));
  h.body_size = body_size;
  h.crc = crc64(const_cast<unsigned char*>(body.data()), body.size(), crc64(nullptr, 0, 0ULL));
  igtl_header_convert_byte_order(&h);
  std::vector<unsigned char> out(IGTL_HEADER_SIZE);
  std::memcpy(out.data(), &h, IGTL_HEADER_SIZE);
  return out;
}

/// A whole message: header + body.
inline std::vector<unsigned char> message(const std::string& type, const std::string& device,
                                          const std::vector<unsigned char>& body) {
  const std::vector<unsigned char> h = header(1, type, device, body.size(), body);
  std::vector<unsigned char> m(h.size() + body.size());
  std::copy(h.begin(), h.end(), m.begin());
  std::copy(body.begin(), body.end(), m.begin() + static_cast<std::ptrdiff_t>(h.size()));
  return m;
}

/// One 136-byte POINT element with its text fields copied byte for byte (NOT NUL-terminated when they fill
/// the field: name 64, group 32, owner 20), position and radius in mm, big-endian.
inline std::vector<unsigned char> pointElement(const std::string& name, const std::string& group,
                                               const std::string& owner, float x, float y, float z,
                                               float radius = 1.0f) {
  std::vector<unsigned char> e(136, 0);
  std::memcpy(e.data(), name.data(), std::min<std::size_t>(name.size(), 64));
  std::memcpy(e.data() + 64, group.data(), std::min<std::size_t>(group.size(), 32));
  e[96] = 255, e[97] = 0, e[98] = 0, e[99] = 255;
  const float values[4] = {x, y, z, radius};
  for (int k = 0; k < 4; ++k) {
    std::uint32_t bits;
    std::memcpy(&bits, &values[k], 4);
    for (int b = 0; b < 4; ++b) e[100 + 4 * k + b] = static_cast<unsigned char>(bits >> (24 - 8 * b));
  }
  std::memcpy(e.data() + 116, owner.data(), std::min<std::size_t>(owner.size(), 20));
  return e;
}

/// A field of /proc/self/status as a number ("VmRSS" in kB, "Threads").
inline long procStatus(const std::string& key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::stol(line.substr(key.size() + 1));
  }
  return -1;
}

/// A local IPv4 address that is not loopback, or "" when the machine has none.
inline std::string nonLoopbackAddress() {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return "";
  std::string found;
  for (ifaddrs* i = list; i && found.empty(); i = i->ifa_next) {
    if (!i->ifa_addr || i->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(i->ifa_addr)->sin_addr, text, sizeof text);
    if (std::string(text).rfind("127.", 0) != 0) found = text;
  }
  freeifaddrs(list);
  return found;
}

}  // namespace igtl_test
