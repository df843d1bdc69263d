// An OpenIGTLink (protocol v1 messages, the OpenIGTLink 1.11 library) TCP server for 3D Slicer and other
// clients: ROS-free (OpenIGTLink and the standard library only).
//
// - Several clients may connect and leave at any time. Each has a reader and a writer thread; an acceptor
//   thread accepts and reaps. The send*() calls pack the message once, queue it for every client and return:
//   a slow client never blocks the caller. A client whose queue grows past Options::max_queued_bytes, or
//   whose socket accepts nothing for Options::send_timeout_ms, is disconnected (and logged).
// - Latched messages (static edges) are replayed to every new client before anything else it receives.
// - From clients: POINT lists go to Options::on_points in METRES; STATUS, GET_*, CAPABILITY and every other
//   type are read and skipped by their body size. A malformed header (version other than 1 or 2, a body
//   larger than Options::max_body_size, a bad CRC) closes that client only.
//
// Units: the API is SI (metres, seconds); millimetres exist only on the wire (TRANSFORM translation, POINT
// positions and radii), as OpenIGTLink and Slicer expect. Device names are 1..20 characters (the header's
// field); a longer name is refused (std::invalid_argument), never truncated.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace surgnav {

/// Time of a message: seconds and nanoseconds since the Unix epoch (as ros::Time). The header's 32.32
/// fixed-point timestamp carries it to within 1 ns.
struct IgtlStamp {
  std::uint32_t sec = 0;
  std::uint32_t nsec = 0;
};

/// A transform T_a_b (p_a = R p_b + t): the 3x3 block R row-major (a rotation; for an ultrasound image, PLUS's
/// ImageToProbe style, the rotation times the pixel scale in mm/pixel), t in METRES (sent in mm).
struct IgtlRigid {
  std::array<double, 9> rotation{{1, 0, 0, 0, 1, 0, 0, 0, 1}};
  std::array<double, 3> translation{{0, 0, 0}};
};

/// One element of a POINT message (positions in METRES in this API).
struct IgtlPoint {
  std::string name;                      ///< the element's name/label (<= 64 bytes on the wire)
  std::string group;                     ///< group name, e.g. "Fiducial" (<= 32 bytes)
  std::array<double, 3> position{{0, 0, 0}};  ///< m
  double radius = 0.0;                   ///< m
  std::array<std::uint8_t, 4> rgba{{255, 255, 0, 255}};
  std::string owner;                     ///< device name of the owner image (<= 20 bytes)
};

/// A POINT message received from a client.
struct IgtlPointList {
  int client_id = 0;         ///< IgtlServer's number of the client (1, 2, ... in order of connection)
  std::string device_name;   ///< the message's device name (Slicer: the markups node's name)
  IgtlStamp stamp;           ///< the message's own header timestamp
  std::vector<IgtlPoint> points;
};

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
    /// Largest body accepted from a client (bytes); a larger body size closes the client.
    std::uint64_t max_body_size = 16u * 1024u * 1024u;
    bool check_crc = true;     ///< verify the CRC-64 of every received body (a bad one closes the client)
    int poll_interval_ms = 50; ///< how often the threads look at the stop flag (bounds destruction time)
    /// POINT lists received; called from a client's reader thread (keep it short, it must be thread-safe).
    std::function<void(const IgtlPointList&)> on_points;
    /// Connections, disconnections and their reasons; called from the server's threads. Default: stderr.
    std::function<void(LogLevel, const std::string&)> log;
  };

  struct Stats {
    std::uint64_t clients_accepted = 0;
    std::uint64_t clients_closed = 0;       ///< every disconnection, whatever the reason
    std::uint64_t clients_dropped_slow = 0; ///< queue full or send timed out
    std::uint64_t clients_malformed = 0;    ///< closed for a bad header or CRC
    std::uint64_t messages_queued = 0;      ///< messages handed to send*() (each counted once)
    std::uint64_t messages_skipped = 0;     ///< received and skipped (STATUS, unknown types, bad POINT bodies)
    std::uint64_t point_lists_received = 0;
  };

  /// Binds the port and starts the acceptor thread. Throws IgtlServerError when the port cannot be bound.
  explicit IgtlServer(Options options);
  /// Stops and joins every thread and closes every socket (bounded by a few poll intervals and, for a
  /// client stuck in a send, send_timeout_ms).
  ~IgtlServer();
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;

  /// The bound port (the chosen one when Options::port was 0).
  int port() const;
  std::size_t clientCount() const;
  Stats stats() const;

  /// TRANSFORM: T (translation in m, sent in mm), header timestamp `stamp`. With `latch`, it also replaces the
  /// latched TRANSFORM of that device name, replayed to every client that connects later.
  void sendTransform(const std::string& device_name, const IgtlRigid& T, const IgtlStamp& stamp, bool latch = false);
  /// STRING (US-ASCII, at most 65535 bytes).
  void sendString(const std::string& device_name, const std::string& text, const IgtlStamp& stamp,
                  bool latch = false);
  /// POINT: positions and radii in m (sent in mm).
  void sendPoints(const std::string& device_name, const std::vector<IgtlPoint>& points, const IgtlStamp& stamp,
                  bool latch = false);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Whether `name` can be an OpenIGTLink device name as this server sends it: 1..20 printable ASCII characters.
bool isValidIgtlDeviceName(const std::string& name);

}  // namespace surgnav
