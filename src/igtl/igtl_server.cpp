// OpenIGTLink server (see igtl_server.h): an acceptor thread, and per client a reader and a writer thread.
#include "surgnav/igtl/igtl_server.h"

#include <igtlClientSocket.h>
#include <igtlMessageHeader.h>
#include <igtlPointMessage.h>
#include <igtlServerSocket.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>
#include <igtl_point.h>
#include <igtl_util.h>
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <iostream>
#include <mutex>
#include <thread>

namespace surgnav {

namespace {

using Bytes = std::shared_ptr<const std::vector<unsigned char>>;

constexpr std::size_t kPointElementSize = sizeof(igtl_point_element);  // 136 bytes
constexpr std::size_t kExtendedHeaderMinSize = 12;                     // header version 2 bodies

/// A write to a closed peer raises SIGPIPE, which kills the process, unless send() passes MSG_NOSIGNAL:
/// Debian's OpenIGTLink 1.11 does, upstream's Socket::Send has it commented out. Blocked in the threads that
/// send, SIGPIPE stays pending there and send() fails with EPIPE, whichever library is linked.
void blockSigpipe() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

/// The header's timestamp is 32.32 fixed point. OpenIGTLink 1.11's igtl_nanosec_to_frac / igtl_frac_to_nanosec
/// are off by up to tens of ns; these are exact to the nearest unit both ways.
std::uint32_t fracFromNanoseconds(std::uint32_t nsec) {
  return static_cast<std::uint32_t>(((std::uint64_t(nsec) << 32) + 500000000u) / 1000000000u);
}
std::uint32_t nanosecondsFromFrac(std::uint32_t frac) {
  return static_cast<std::uint32_t>(std::min<std::uint64_t>((std::uint64_t(frac) * 1000000000u + (1ull << 31)) >> 32, 999999999u));
}

Bytes packed(igtl::MessageBase* message) {
  message->Pack();
  const auto* data = static_cast<const unsigned char*>(message->GetPackPointer());
  return std::make_shared<const std::vector<unsigned char>>(data, data + message->GetPackSize());
}

void setHeader(igtl::MessageBase* message, const std::string& device_name, const IgtlStamp& stamp) {
  if (!isValidIgtlDeviceName(device_name)) {
    throw std::invalid_argument("OpenIGTLink device name '" + device_name + "' (" +
                                std::to_string(device_name.size()) +
                                " characters): expected 1..20 printable ASCII characters");
  }
  if (stamp.nsec >= 1000000000u) throw std::invalid_argument("IgtlStamp nsec must be < 1e9");
  message->SetDeviceName(device_name.c_str());
  message->SetTimeStamp(stamp.sec, fracFromNanoseconds(stamp.nsec));
}

void checkLength(const std::string& value, std::size_t max, const std::string& what) {
  if (value.size() > max) {
    throw std::invalid_argument(what + " '" + value + "' has " + std::to_string(value.size()) + " bytes (max " +
                                std::to_string(max) + ")");
  }
}

std::uint32_t bigEndian32(const unsigned char* p) {
  return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) | p[3];
}
std::uint16_t bigEndian16(const unsigned char* p) { return std::uint16_t((p[0] << 8) | p[1]); }

std::string fieldString(const char* field, std::size_t size) { return std::string(field, strnlen(field, size)); }

bool printable(const std::string& s) {
  return std::all_of(s.begin(), s.end(), [](char c) { return c >= 0x20 && c < 0x7f; });
}

}  // namespace

bool isValidIgtlDeviceName(const std::string& name) {
  return !name.empty() && name.size() <= IGTL_HEADER_NAME_SIZE && printable(name);
}

// ------------------------------------------------------------------------------------------------------
struct IgtlServer::Impl {
  enum class CloseKind { Normal, Slow, Malformed };

  struct Client {
    int id = 0;
    igtl::ClientSocket::Pointer socket;
    std::mutex mutex;  // guards queue, queued_bytes, close_reason
    std::condition_variable wake;
    std::deque<Bytes> queue;
    std::size_t queued_bytes = 0;
    std::atomic<bool> closing{false};
    std::atomic<bool> reader_done{false}, writer_done{false};
    std::thread reader, writer;
  };

  Options options;
  igtl::ServerSocket::Pointer server;
  int bound_port = 0;
  std::atomic<bool> stopping{false};

  mutable std::mutex mutex;  // guards clients, latched, next_id; taken before a Client::mutex
  std::vector<std::shared_ptr<Client>> clients;
  std::vector<std::pair<std::string, Bytes>> latched;  // key "<type>/<device>", in order of first latching
  int next_id = 1;

  std::atomic<std::uint64_t> accepted{0}, closed{0}, dropped_slow{0}, malformed{0}, queued{0}, skipped{0},
      point_lists{0};
  std::thread acceptor;

  void log(LogLevel level, const std::string& text) const {
    if (options.log) {
      options.log(level, text);
    } else {
      std::cerr << "[igtl] " << text << std::endl;
    }
  }

  /// Flags the client for closing (its threads end, the acceptor reaps it); logs the first reason only.
  void close(Client& c, const std::string& reason, CloseKind kind) {
    if (c.closing.exchange(true)) return;
    {
      std::lock_guard<std::mutex> lock(c.mutex);
      c.queue.clear();
      c.queued_bytes = 0;
    }
    c.wake.notify_all();
    ++closed;
    if (kind == CloseKind::Slow) ++dropped_slow;
    if (kind == CloseKind::Malformed) ++malformed;
    log(kind == CloseKind::Normal ? LogLevel::Info : LogLevel::Warn,
        "client " + std::to_string(c.id) + " disconnected: " + reason);
  }

  /// Queues `message` for a client; false when that would exceed the client's queue limit.
  bool enqueue(Client& c, const Bytes& message) {
    {
      std::lock_guard<std::mutex> lock(c.mutex);
      if (c.closing) return true;
      if (c.queued_bytes + message->size() > options.max_queued_bytes) return false;
      c.queue.push_back(message);
      c.queued_bytes += message->size();
    }
    c.wake.notify_one();
    return true;
  }

  void broadcast(const Bytes& message, const std::string& latch_key) {
    ++queued;
    std::vector<std::shared_ptr<Client>> slow;
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (!latch_key.empty()) {
        auto it = std::find_if(latched.begin(), latched.end(), [&](const auto& e) { return e.first == latch_key; });
        if (it == latched.end()) {
          latched.emplace_back(latch_key, message);
        } else {
          it->second = message;
        }
      }
      for (const auto& c : clients) {
        if (!enqueue(*c, message)) slow.push_back(c);
      }
    }
    for (const auto& c : slow) {
      close(*c, "send queue full (more than " + std::to_string(options.max_queued_bytes) +
                    " bytes waiting: the client does not read fast enough)", CloseKind::Slow);
    }
  }

  // --- reading -------------------------------------------------------------------------------------
  enum class ReadResult { Ok, Eof, Stopped };

  /// Reads exactly n bytes, waking every poll interval (the receive timeout) to look at the stop flags.
  ReadResult readExact(Client& c, unsigned char* buffer, std::size_t n) {
    std::size_t got = 0;
    while (got < n) {
      if (stopping || c.closing) return ReadResult::Stopped;
      const int chunk = static_cast<int>(std::min<std::size_t>(n - got, 1 << 20));
      const int r = c.socket->Receive(buffer + got, chunk, 0);
      if (r > 0) {
        got += static_cast<std::size_t>(r);
      } else if (r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
        return ReadResult::Eof;  // closed or reset (Receive returns -1 for every error)
      }  // else the receive timeout: look at the flags again
    }
    return ReadResult::Ok;
  }

  /// Reads a body of `size` bytes (into `body` when given, else discarded) and returns its CRC-64.
  ReadResult readBody(Client& c, std::uint64_t size, std::vector<unsigned char>* body, igtl_uint64& crc) {
    crc = crc64(nullptr, 0, 0ULL);
    if (body) {
      body->resize(size);
      const ReadResult r = readExact(c, body->data(), size);
      if (r == ReadResult::Ok && options.check_crc) crc = crc64(body->data(), size, crc);
      return r;
    }
    std::vector<unsigned char> chunk(std::min<std::uint64_t>(size, 64 * 1024));
    for (std::uint64_t left = size; left > 0;) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left, chunk.size()));
      const ReadResult r = readExact(c, chunk.data(), n);
      if (r != ReadResult::Ok) return r;
      if (options.check_crc) crc = crc64(chunk.data(), n, crc);
      left -= n;
    }
    return ReadResult::Ok;
  }

  void readLoop(Client& c) {
    blockSigpipe();
    std::vector<unsigned char> body;
    while (!stopping && !c.closing) {
      unsigned char raw[IGTL_HEADER_SIZE];
      ReadResult r = readExact(c, raw, IGTL_HEADER_SIZE);
      if (r == ReadResult::Eof) close(c, "connection closed by the client", CloseKind::Normal);
      if (r != ReadResult::Ok) break;
      igtl_header h;
      std::memcpy(&h, raw, IGTL_HEADER_SIZE);
      igtl_header_convert_byte_order(&h);
      const std::string type = fieldString(h.name, IGTL_HEADER_TYPE_SIZE);
      const std::string device = fieldString(h.device_name, IGTL_HEADER_NAME_SIZE);
      if (h.version != 1 && h.version != 2) {
        close(c, "malformed header: version " + std::to_string(h.version) + " (expected 1 or 2)", CloseKind::Malformed);
        break;
      }
      if (type.empty() || !printable(type) || !printable(device)) {
        close(c, "malformed header: message type is not printable ASCII", CloseKind::Malformed);
        break;
      }
      if (h.body_size > options.max_body_size) {
        close(c, "malformed header: " + type + " '" + device + "' body size " + std::to_string(h.body_size) +
                     " bytes exceeds the limit of " + std::to_string(options.max_body_size),
              CloseKind::Malformed);
        break;
      }
      const bool keep = type == "POINT";
      igtl_uint64 crc = 0;
      r = readBody(c, h.body_size, keep ? &body : nullptr, crc);
      if (r == ReadResult::Eof) close(c, "connection closed by the client inside a message", CloseKind::Normal);
      if (r != ReadResult::Ok) break;
      if (options.check_crc && crc != h.crc) {
        close(c, "bad CRC in " + type + " '" + device + "'", CloseKind::Malformed);
        break;
      }
      if (!keep) {
        ++skipped;  // STATUS, GET_*, CAPABILITY, IMAGE, ...: not for us
        continue;
      }
      std::string error;
      IgtlPointList list;
      if (parsePoints(raw, h, body, list, error)) {
        list.client_id = c.id;
        ++point_lists;
        if (options.on_points) options.on_points(list);
      } else {
        ++skipped;
        log(LogLevel::Warn, "client " + std::to_string(c.id) + ": POINT '" + device + "' skipped: " + error);
      }
    }
    c.reader_done = true;
  }

  /// Decodes a POINT body with OpenIGTLink's PointMessage; header version 2 bodies (OpenIGTLink 3) carry an
  /// extended header before and metadata after the content, which are stripped.
  static bool parsePoints(const unsigned char* raw_header, const igtl_header& h, const std::vector<unsigned char>& body,
                          IgtlPointList& list, std::string& error) {
    std::size_t offset = 0, size = body.size();
    if (h.version == 2) {
      if (size < kExtendedHeaderMinSize) return (error = "header version 2 body shorter than its extended header", false);
      const std::size_t ext = bigEndian16(&body[0]), meta_header = bigEndian16(&body[2]), meta = bigEndian32(&body[4]);
      if (ext < kExtendedHeaderMinSize || ext + meta_header + meta > size) {
        return (error = "inconsistent extended header (sizes " + std::to_string(ext) + ", " +
                        std::to_string(meta_header) + ", " + std::to_string(meta) + " in a body of " +
                        std::to_string(size) + " bytes)",
                false);
      }
      offset = ext;
      size -= ext + meta_header + meta;
    }
    if (size % kPointElementSize != 0) {
      return (error = "body of " + std::to_string(size) + " bytes is not a whole number of " +
                      std::to_string(kPointElementSize) + "-byte point elements",
              false);
    }
    // A version 1 header for the content alone: PointMessage unpacks the body the header announces.
    igtl_header v1;
    std::memcpy(&v1, raw_header, IGTL_HEADER_SIZE);
    igtl_header_convert_byte_order(&v1);
    v1.version = 1;
    v1.body_size = size;
    igtl_header_convert_byte_order(&v1);

    igtl::MessageHeader::Pointer header = igtl::MessageHeader::New();
    header->InitPack();
    std::memcpy(header->GetPackPointer(), &v1, IGTL_HEADER_SIZE);
    header->Unpack();
    igtl::PointMessage::Pointer message = igtl::PointMessage::New();
    message->SetMessageHeader(header);
    message->AllocatePack();
    if (size > 0) std::memcpy(message->GetPackBodyPointer(), body.data() + offset, size);
    // The CRC of the whole body was checked on receipt (when enabled); 0 = do not check it again.
    if (size > 0 && !(message->Unpack(0) & igtl::MessageHeader::UNPACK_BODY)) return (error = "cannot unpack", false);

    list.device_name = fieldString(h.device_name, IGTL_HEADER_NAME_SIZE);
    list.stamp.sec = static_cast<std::uint32_t>(h.timestamp >> 32);
    list.stamp.nsec = nanosecondsFromFrac(static_cast<std::uint32_t>(h.timestamp & 0xffffffffu));
    list.points.clear();
    const int n = size > 0 ? message->GetNumberOfPointElement() : 0;
    for (int i = 0; i < n; ++i) {
      igtl::PointElement::Pointer e;
      message->GetPointElement(i, e);
      IgtlPoint p;
      p.name = e->GetName();
      p.group = e->GetGroupName();
      p.owner = e->GetOwner();
      igtlFloat32 x, y, z;
      e->GetPosition(x, y, z);
      p.position = {{x * 1e-3, y * 1e-3, z * 1e-3}};  // mm on the wire -> m
      p.radius = e->GetRadius() * 1e-3;
      e->GetRGBA(p.rgba.data());
      list.points.push_back(std::move(p));
    }
    return true;
  }

  // --- writing -------------------------------------------------------------------------------------
  void writeLoop(Client& c) {
    blockSigpipe();
    while (true) {
      Bytes next;
      {
        std::unique_lock<std::mutex> lock(c.mutex);
        c.wake.wait_for(lock, std::chrono::milliseconds(options.poll_interval_ms),
                        [&] { return stopping || c.closing || !c.queue.empty(); });
        if (stopping || c.closing) break;
        if (c.queue.empty()) continue;
        next = c.queue.front();
        c.queue.pop_front();
        c.queued_bytes -= next->size();
      }
      if (!c.socket->Send(next->data(), static_cast<int>(next->size()))) {
        const int error = errno;
        if (error == EAGAIN || error == EWOULDBLOCK) {
          close(c, "send timed out (nothing accepted for " + std::to_string(options.send_timeout_ms) +
                       " ms: the client does not read)", CloseKind::Slow);
        } else {
          close(c, std::string("send failed (") + std::strerror(error) + ")", CloseKind::Normal);
        }
        break;
      }
    }
    c.writer_done = true;
  }

  // --- accepting and reaping -----------------------------------------------------------------------
  void addClient(const igtl::ClientSocket::Pointer& socket) {
    socket->SetReceiveTimeout(options.poll_interval_ms);
    socket->SetSendTimeout(options.send_timeout_ms);
    auto c = std::make_shared<Client>();
    c->socket = socket;
    std::size_t count = 0, replayed = 0;
    {
      std::lock_guard<std::mutex> lock(mutex);
      c->id = next_id++;
      replayed = latched.size();
      for (const auto& entry : latched) {  // before anything else, so a new client sees the static edges
        c->queue.push_back(entry.second);
        c->queued_bytes += entry.second->size();
      }
      clients.push_back(c);
      Client* raw = c.get();
      c->reader = std::thread([this, raw] { readLoop(*raw); });
      c->writer = std::thread([this, raw] { writeLoop(*raw); });
      for (const auto& other : clients) count += other->closing ? 0 : 1;
    }
    ++accepted;
    log(LogLevel::Info, "client " + std::to_string(c->id) + " connected (" + std::to_string(count) + " connected, " +
                            std::to_string(replayed) + " latched messages replayed)");
  }

  /// Joins and closes clients whose threads ended (all of them when stopping).
  void reap(bool all) {
    std::vector<std::shared_ptr<Client>> done;
    {
      std::lock_guard<std::mutex> lock(mutex);
      auto finished = [&](const std::shared_ptr<Client>& c) { return all || (c->reader_done && c->writer_done); };
      for (const auto& c : clients)
        if (finished(c)) done.push_back(c);
      clients.erase(std::remove_if(clients.begin(), clients.end(), finished), clients.end());
    }
    for (const auto& c : done) {
      if (all) close(*c, "server shutting down", CloseKind::Normal);
      c->wake.notify_all();
      if (c->reader.joinable()) c->reader.join();
      if (c->writer.joinable()) c->writer.join();
      c->socket->CloseSocket();
    }
  }

  void acceptLoop() {
    blockSigpipe();
    while (!stopping) {
      igtl::ClientSocket::Pointer socket = server->WaitForConnection(static_cast<unsigned long>(options.poll_interval_ms));
      if (socket.IsNotNull() && socket->GetConnected()) addClient(socket);
      reap(false);
    }
    reap(true);
  }
};

// ------------------------------------------------------------------------------------------------------
IgtlServer::IgtlServer(Options options) : impl_(std::make_unique<Impl>()) {
  if (options.port < 0 || options.port > 65535) throw IgtlServerError("port " + std::to_string(options.port) + " out of range");
  if (options.send_timeout_ms <= 0) throw IgtlServerError("send_timeout_ms must be > 0");
  if (options.poll_interval_ms <= 0) throw IgtlServerError("poll_interval_ms must be > 0");
  impl_->options = std::move(options);
  impl_->server = igtl::ServerSocket::New();
  if (impl_->server->CreateServer(impl_->options.port) != 0) {
    throw IgtlServerError("cannot listen on TCP port " + std::to_string(impl_->options.port) +
                          " (in use by another program or a previous instance?)");
  }
  impl_->bound_port = impl_->server->GetServerPort();
  impl_->acceptor = std::thread([this] { impl_->acceptLoop(); });
}

IgtlServer::~IgtlServer() {
  impl_->stopping = true;
  if (impl_->acceptor.joinable()) impl_->acceptor.join();
  impl_->server->CloseSocket();
}

int IgtlServer::port() const { return impl_->bound_port; }

std::size_t IgtlServer::clientCount() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return static_cast<std::size_t>(std::count_if(impl_->clients.begin(), impl_->clients.end(),
                                                [](const auto& c) { return !c->closing; }));
}

IgtlServer::Stats IgtlServer::stats() const {
  Stats s;
  s.clients_accepted = impl_->accepted;
  s.clients_closed = impl_->closed;
  s.clients_dropped_slow = impl_->dropped_slow;
  s.clients_malformed = impl_->malformed;
  s.messages_queued = impl_->queued;
  s.messages_skipped = impl_->skipped;
  s.point_lists_received = impl_->point_lists;
  return s;
}

void IgtlServer::sendTransform(const std::string& device_name, const IgtlRigid& T, const IgtlStamp& stamp, bool latch) {
  igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
  setHeader(m, device_name, stamp);
  igtl::Matrix4x4 matrix;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) matrix[r][c] = static_cast<float>(T.rotation[3 * r + c]);
    matrix[r][3] = static_cast<float>(T.translation[r] * 1e3);  // m -> mm
    matrix[3][r] = 0.0f;
  }
  matrix[3][3] = 1.0f;
  m->SetMatrix(matrix);
  impl_->broadcast(packed(m), latch ? "TRANSFORM/" + device_name : "");
}

void IgtlServer::sendString(const std::string& device_name, const std::string& text, const IgtlStamp& stamp, bool latch) {
  if (text.size() > 65535) throw std::invalid_argument("STRING of " + std::to_string(text.size()) + " bytes (max 65535)");
  igtl::StringMessage::Pointer m = igtl::StringMessage::New();
  setHeader(m, device_name, stamp);
  m->SetString(text.c_str());
  impl_->broadcast(packed(m), latch ? "STRING/" + device_name : "");
}

void IgtlServer::sendPoints(const std::string& device_name, const std::vector<IgtlPoint>& points, const IgtlStamp& stamp,
                            bool latch) {
  igtl::PointMessage::Pointer m = igtl::PointMessage::New();
  setHeader(m, device_name, stamp);
  for (const IgtlPoint& p : points) {
    checkLength(p.name, IGTL_POINT_LEN_NAME, "point name");
    checkLength(p.group, IGTL_POINT_LEN_GROUP_NAME, "point group");
    checkLength(p.owner, IGTL_POINT_LEN_OWNER, "point owner");
    igtl::PointElement::Pointer e = igtl::PointElement::New();
    e->SetName(p.name.c_str());
    e->SetGroupName(p.group.c_str());
    e->SetOwner(p.owner.c_str());
    e->SetPosition(static_cast<igtlFloat32>(p.position[0] * 1e3), static_cast<igtlFloat32>(p.position[1] * 1e3),
                   static_cast<igtlFloat32>(p.position[2] * 1e3));  // m -> mm
    e->SetRadius(static_cast<igtlFloat32>(p.radius * 1e3));
    e->SetRGBA(p.rgba[0], p.rgba[1], p.rgba[2], p.rgba[3]);
    m->AddPointElement(e);
  }
  impl_->broadcast(packed(m), latch ? "POINT/" + device_name : "");
}

}  // namespace surgnav
