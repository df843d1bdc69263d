// The server's TCP sockets (see igtl_socket.h). POSIX only.
#include "surgnav/igtl/igtl_socket.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <stdexcept>

namespace surgnav {
namespace igtl_net {

namespace {

/// Parses a numeric address into `storage`; false when `text` is not one.
bool toSockaddr(const std::string& text, int port, sockaddr_storage& storage, socklen_t& length) {
  std::memset(&storage, 0, sizeof storage);
  auto* v4 = reinterpret_cast<sockaddr_in*>(&storage);
  if (inet_pton(AF_INET, text.c_str(), &v4->sin_addr) == 1) {
    v4->sin_family = AF_INET;
    v4->sin_port = htons(static_cast<std::uint16_t>(port));
    length = sizeof(sockaddr_in);
    return true;
  }
  auto* v6 = reinterpret_cast<sockaddr_in6*>(&storage);
  if (inet_pton(AF_INET6, text.c_str(), &v6->sin6_addr) == 1) {
    v6->sin6_family = AF_INET6;
    v6->sin6_port = htons(static_cast<std::uint16_t>(port));
    length = sizeof(sockaddr_in6);
    return true;
  }
  return false;
}

Endpoint toEndpoint(const sockaddr_storage& storage) {
  Endpoint e;
  char text[INET6_ADDRSTRLEN] = {0};
  if (storage.ss_family == AF_INET) {
    const auto* v4 = reinterpret_cast<const sockaddr_in*>(&storage);
    inet_ntop(AF_INET, &v4->sin_addr, text, sizeof text);
    e.port = ntohs(v4->sin_port);
  } else if (storage.ss_family == AF_INET6) {
    const auto* v6 = reinterpret_cast<const sockaddr_in6*>(&storage);
    if (IN6_IS_ADDR_V4MAPPED(&v6->sin6_addr)) {
      inet_ntop(AF_INET, v6->sin6_addr.s6_addr + 12, text, sizeof text);
    } else {
      inet_ntop(AF_INET6, &v6->sin6_addr, text, sizeof text);
    }
    e.port = ntohs(v6->sin6_port);
  }
  e.address = text;
  return e;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

}  // namespace

Fd& Fd::operator=(Fd&& other) noexcept {
  if (this != &other) {
    reset();
    fd_ = other.release();
  }
  return *this;
}

int Fd::release() {
  const int fd = fd_;
  fd_ = -1;
  return fd;
}

void Fd::reset() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

std::string canonicalAddress(const std::string& text) {
  sockaddr_storage storage;
  socklen_t length = 0;
  if (!toSockaddr(trim(text), 0, storage, length)) {
    throw std::invalid_argument("'" + text + "' is not a numeric IPv4 or IPv6 address");
  }
  return toEndpoint(storage).address;
}

std::vector<std::string> parseAddressList(const std::string& comma_separated) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= comma_separated.size()) {
    std::size_t end = comma_separated.find(',', start);
    if (end == std::string::npos) end = comma_separated.size();
    const std::string entry = trim(comma_separated.substr(start, end - start));
    if (!entry.empty()) out.push_back(canonicalAddress(entry));
    start = end + 1;
  }
  return out;
}

Fd listenOn(const std::string& address, int port, int backlog) {
  sockaddr_storage storage;
  socklen_t length = 0;
  const std::string where = address + " port " + std::to_string(port);
  if (!toSockaddr(address, port, storage, length)) {
    throw std::runtime_error("cannot listen on " + where + ": not a numeric IPv4 or IPv6 address");
  }
  Fd fd(::socket(storage.ss_family, SOCK_STREAM | SOCK_CLOEXEC, 0));
  if (fd.get() < 0) throw std::runtime_error("cannot listen on " + where + ": socket: " + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd.get(), SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(fd.get(), reinterpret_cast<const sockaddr*>(&storage), length) != 0) {
    throw std::runtime_error("cannot listen on " + where + ": " + std::strerror(errno) +
                             (errno == EADDRINUSE ? " (in use by another program or a previous instance?)" : ""));
  }
  if (::listen(fd.get(), backlog) != 0) {
    throw std::runtime_error("cannot listen on " + where + ": listen: " + std::strerror(errno));
  }
  return fd;
}

Endpoint localEndpoint(int fd) {
  sockaddr_storage storage;
  socklen_t length = sizeof storage;
  std::memset(&storage, 0, sizeof storage);
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&storage), &length) != 0) return {};
  return toEndpoint(storage);
}

int acceptWithin(int listen_fd, int timeout_ms, Endpoint& peer, int& error) {
  error = 0;
  const int ready = waitFor(listen_fd, POLLIN, timeout_ms);
  if (ready <= 0) {
    error = ready < 0 ? errno : 0;
    return -1;
  }
  sockaddr_storage storage;
  socklen_t length = sizeof storage;
  std::memset(&storage, 0, sizeof storage);
  const int fd = ::accept4(listen_fd, reinterpret_cast<sockaddr*>(&storage), &length, SOCK_CLOEXEC);
  if (fd < 0) {
    error = (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == ECONNABORTED) ? 0 : errno;
    return -1;
  }
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  // poses are small and latency matters
  peer = toEndpoint(storage);
  return fd;
}

int waitFor(int fd, short events, int timeout_ms) {
  pollfd p{};
  p.fd = fd;
  p.events = events;
  const int r = ::poll(&p, 1, timeout_ms);
  if (r < 0 && errno == EINTR) return 0;
  return r;
}

}  // namespace igtl_net
}  // namespace surgnav
