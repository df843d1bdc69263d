// An OpenIGTLink (protocol v1 messages, the OpenIGTLink 1.11 library to pack them) TCP server for 3D Slicer
// and other clients: ROS-free (OpenIGTLink, POSIX sockets and the standard library only).
//
// - Exposure: the server listens on Options::bind_address only (default 127.0.0.1: this computer alone),
//   admits only the addresses of Options::allow (empty = any that reaches the bind address) and at most
//   Options::max_clients at once; a connection refused for either reason is closed at once and logged.
// - Several clients may connect and leave at any time. Each has a reader and a writer thread (at most
//   max_clients served, 2 max_clients counting those whose threads are still ending); an acceptor thread
//   accepts and reaps, and survives every failure (a thread that cannot start closes that client; EMFILE
//   backs off instead of spinning). The send*() calls pack the message once, queue it for every client and
//   return: a slow client never blocks the caller. A client whose queue grows past
//   Options::max_queued_bytes, or whose socket accepts nothing for Options::send_timeout_ms, is
//   disconnected (and logged).
// - Latched messages (static edges) are replayed to every new client before anything else it receives.
// - From clients: POINT lists go to Options::on_points in METRES; STATUS, GET_*, CAPABILITY and every other
//   type are read and skipped by their body size. A malformed header (version other than 1 or 2, a type that
//   is not printable ASCII, a body larger than its type's cap (igtlBodySizeCap, checked before anything is
//   allocated), a bad CRC) closes that client only, as does a message not complete within
//   Options::message_timeout_ms of its first byte (a client idle between messages is not limited).
//   Device names and point labels that are not valid UTF-8 are repaired (U+FFFD) with a warning.
//
// Units: the API is SI (metres, seconds); millimetres exist only on the wire (TRANSFORM translation, POINT
// positions and radii), as OpenIGTLink and Slicer expect. Device names are 1..20 characters (the header's
// field); a longer name is refused (std::invalid_argument), never truncated.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "surgnav/igtl/igtl_types.h"

namespace surgnav {

/// The server cannot start (port in use, ...).
class IgtlServerError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class IgtlServer {
 public:
  enum class LogLevel { Info, Warn, Error };

  struct Options {
    int port = 18944;  ///< TCP port; 0 = any free port (see port())
    /// Per client: bytes queued and not yet sent beyond which the client is disconnected (stale navigation
    /// data is worse than none: a client that cannot keep up reconnects and starts fresh).
    std::size_t max_queued_bytes = 256 * 1024;
    /// A send that makes no progress for this long disconnects the client (ms, > 0).
    int send_timeout_ms = 2000;
    /// Numeric address to listen on: "127.0.0.1" (this computer only), "0.0.0.0" or "::" (every interface).
    std::string bind_address = "127.0.0.1";
    /// Numeric client addresses admitted (parseIgtlAddressList); empty = any that can reach bind_address.
    std::vector<std::string> allow;
    /// Clients at once (>= 1); one more is closed at once, with a warning.
    std::size_t max_clients = 8;
    /// Pending connections the kernel holds for the acceptor (listen backlog).
    int listen_backlog = 128;
    /// Largest body accepted from a client (bytes) for types that are skipped unread (IMAGE, unknown ones);
    /// POINT, STRING and the small types have their own lower caps (igtlBodySizeCap in igtl_wire.h).
    std::uint64_t max_body_size = 16u * 1024u * 1024u;
    /// A message (header and body) must arrive within this long of its first byte (ms, > 0), or the client is
    /// closed: a peer that stops mid-message cannot pin a reader thread.
    int message_timeout_ms = 10000;
    bool check_crc = true;     ///< verify the CRC-64 of every received body (a bad one closes the client)
    int poll_interval_ms = 50; ///< how often the threads look at the stop flag (bounds destruction time)
    /// POINT lists received; called from a client's reader thread (keep it short, it must be thread-safe).
    std::function<void(const IgtlPointList&)> on_points;
    /// Connections, disconnections and their reasons; called from the server's threads. Default: stderr.
    std::function<void(LogLevel, const std::string&)> log;
    /// Starts a client's reader or writer thread; a test seam (default: std::thread). It may throw, as
    /// std::thread does when the system has no threads left: the client is then closed and logged.
    std::function<std::thread(std::function<void()>)> start_thread;
  };

  struct Stats {
    std::uint64_t clients_accepted = 0;
    std::uint64_t clients_closed = 0;       ///< every disconnection, whatever the reason
    std::uint64_t clients_dropped_slow = 0; ///< queue full or send timed out
    std::uint64_t clients_malformed = 0;    ///< closed for a bad header or CRC
    std::uint64_t messages_queued = 0;      ///< messages handed to send*() (each counted once)
    std::uint64_t messages_skipped = 0;     ///< received and skipped (STATUS, unknown types, bad POINT bodies)
    std::uint64_t point_lists_received = 0;
    std::uint64_t clients_refused_not_allowed = 0;  ///< closed at once: address not in Options::allow
    std::uint64_t clients_refused_full = 0;         ///< closed at once: max_clients already connected
    std::uint64_t clients_timed_out = 0;            ///< a message not complete within message_timeout_ms
    std::uint64_t clients_reaped = 0;               ///< clients whose threads were joined (each once)
    std::uint64_t accept_errors = 0;                ///< accept() failures (EMFILE, ...), each followed by a pause
    std::uint64_t thread_start_failures = 0;        ///< client threads that could not start
    std::uint64_t callback_exceptions = 0;          ///< exceptions thrown by on_points (caught and logged)
  };

  /// Binds bind_address:port and starts the acceptor thread. Throws IgtlServerError when it cannot (port in
  /// use, an address that is not numeric or not local, an invalid option).
  explicit IgtlServer(Options options);
  /// Stops and joins every thread and closes every socket (bounded by a few poll intervals and, for a
  /// client stuck in a send, send_timeout_ms).
  ~IgtlServer();
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;

  /// The bound port (the chosen one when Options::port was 0).
  int port() const;
  /// The bound address as the socket reports it (getsockname), e.g. "127.0.0.1".
  std::string boundAddress() const;
  std::size_t clientCount() const;
  Stats stats() const;

  /// TRANSFORM: T (translation in m, sent in mm), header timestamp `stamp`. With `latch`, it also replaces the
  /// latched TRANSFORM of that device name, replayed to every client that connects later.
  void sendTransform(const std::string& device_name, const IgtlRigid& T, const IgtlStamp& stamp, bool latch = false);
  /// STRING (at most 65535 bytes; sent as US-ASCII, or as UTF-8 (MIBenum 106) when it has other bytes).
  /// Throws std::invalid_argument when longer (truncateIgtlText in igtl_wire.h cuts a text to fit).
  void sendString(const std::string& device_name, const std::string& text, const IgtlStamp& stamp,
                  bool latch = false);
  /// POINT: positions and radii in m (sent in mm).
  void sendPoints(const std::string& device_name, const std::vector<IgtlPoint>& points, const IgtlStamp& stamp,
                  bool latch = false);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// "a, b,c" -> canonical numeric addresses for Options::allow; throws std::invalid_argument naming the first
/// entry that is not a numeric IPv4 or IPv6 address.
std::vector<std::string> parseIgtlAddressList(const std::string& comma_separated);

/// Whether `name` can be an OpenIGTLink device name as this server sends it: 1..20 printable ASCII characters.
bool isValidIgtlDeviceName(const std::string& name);

}  // namespace surgnav
