// The server's TCP sockets, on POSIX calls (ROS-free). OpenIGTLink 1.11's ServerSocket binds INADDR_ANY with
// listen(fd, 1) and cannot bind one address; its sockets also block without a deadline. These bind the
// configured address, wait with poll() so every thread can look at its stop flag, and send with MSG_NOSIGNAL
// (a peer that closed must not raise SIGPIPE, which would end the process).
#pragma once

#include <string>
#include <vector>

namespace surgnav {
namespace igtl_net {

/// A numeric address and port ("127.0.0.1", "::1"; IPv4-mapped IPv6 addresses are shown as IPv4).
struct Endpoint {
  std::string address;
  int port = 0;
};

/// The canonical text of a numeric IPv4 or IPv6 address; throws std::invalid_argument naming `text` when it
/// is not one (host names are not resolved: a DNS lookup at start could hang or change meaning).
std::string canonicalAddress(const std::string& text);

/// "a, b,c" -> canonical addresses (empty entries ignored; an invalid one throws std::invalid_argument).
std::vector<std::string> parseAddressList(const std::string& comma_separated);

/// Owns a file descriptor.
class Fd {
 public:
  Fd() = default;
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() { reset(); }
  Fd(Fd&& other) noexcept : fd_(other.release()) {}
  Fd& operator=(Fd&& other) noexcept;
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }
  int release();
  void reset();

 private:
  int fd_ = -1;
};

/// A listening TCP socket bound to `address` (numeric; "0.0.0.0" or "::" = every interface) and `port`
/// (0 = any free one), with SO_REUSEADDR (a restart does not wait for the old connections' TIME_WAIT; two
/// listeners on one port are still refused) and the given backlog. Throws std::runtime_error naming the
/// address, port and errno text.
Fd listenOn(const std::string& address, int port, int backlog);

/// The local address of a bound socket.
Endpoint localEndpoint(int fd);

/// Waits up to `timeout_ms` for a connection. Returns its descriptor and the peer, or -1 with `error` = 0
/// on timeout, else the errno of accept() (EMFILE, ...).
int acceptWithin(int listen_fd, int timeout_ms, Endpoint& peer, int& error);

/// poll() on one descriptor for `events` up to `timeout_ms`: >0 ready, 0 timeout, <0 error (EINTR -> 0).
int waitFor(int fd, short events, int timeout_ms);

}  // namespace igtl_net
}  // namespace surgnav
