// OpenIGTLink server (see igtl_server.h): an acceptor thread, and per client a reader and a writer thread.
// Sockets are ours (igtl_socket.h), the wire format is read by our own code (igtl_wire.h); the OpenIGTLink
// library packs the messages we send and computes CRCs.
#include "surgnav/igtl/igtl_server.h"

#include <igtlPointMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>
#include <igtl_point.h>
#include <igtl_util.h>
#include <poll.h>
#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <iostream>
#include <mutex>

#include "surgnav/igtl/igtl_socket.h"
#include "surgnav/igtl/igtl_wire.h"

namespace surgnav {

namespace {

using Bytes = std::shared_ptr<const std::vector<unsigned char>>;
using Clock = std::chrono::steady_clock;

constexpr std::size_t kSkipChunk = 64 * 1024;  // bodies we do not keep are read in chunks of this size
constexpr int kMaxBackoffMs = 1000;            // longest pause after a failed accept()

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
  message->SetTimeStamp(stamp.sec, igtlFracFromNanoseconds(stamp.nsec));
}

void checkLength(const std::string& value, std::size_t max, const std::string& what) {
  if (value.size() > max) {
    throw std::invalid_argument(what + " '" + value + "' has " + std::to_string(value.size()) + " bytes (max " +
                                std::to_string(max) + ")");
  }
}

bool printable(const std::string& s) {
  return std::all_of(s.begin(), s.end(), [](char c) { return c >= 0x20 && c < 0x7f; });
}

std::string textForLog(const std::string& raw) {
  bool replaced = false;
  return sanitizeIgtlText(raw, replaced);
}

std::string describe(const igtl_net::Endpoint& e) {
  return (e.address.find(':') != std::string::npos ? "[" + e.address + "]" : e.address) + ":" +
         std::to_string(e.port);
}

/// At most one log line per `period` for a repeated event; the line says how many were not logged.
class LogThrottle {
 public:
  /// True when this occurrence is to be logged; `suffix` then counts the ones suppressed since the last.
  bool admit(std::string& suffix) {
    const auto now = Clock::now();
    if (logged_once_ && now - last_ < std::chrono::seconds(1)) {
      ++suppressed_;
      return false;
    }
    suffix = suppressed_ ? " (" + std::to_string(suppressed_) + " more since the last report)" : "";
    logged_once_ = true;
    last_ = now;
    suppressed_ = 0;
    return true;
  }

 private:
  bool logged_once_ = false;
  Clock::time_point last_{};
  std::uint64_t suppressed_ = 0;
};

/// what() of the exception being handled (call inside a catch block).
std::string currentExceptionText() {
  try {
    throw;
  } catch (const std::exception& e) {
    return e.what();
  } catch (...) {
    return "unknown exception";
  }
}

}  // namespace

bool isValidIgtlDeviceName(const std::string& name) {
  return !name.empty() && name.size() <= IGTL_HEADER_NAME_SIZE && printable(name);
}

std::vector<std::string> parseIgtlAddressList(const std::string& comma_separated) {
  return igtl_net::parseAddressList(comma_separated);
}

// ------------------------------------------------------------------------------------------------------
struct IgtlServer::Impl {
  enum class CloseKind { Normal, Slow, Malformed, TimedOut };

  struct Client {
    int id = 0;
    igtl_net::Fd fd;  // closed when the last reference goes, after both threads are joined
    igtl_net::Endpoint peer;
    std::mutex mutex;  // guards queue, queued_bytes
    std::condition_variable wake;
    std::deque<Bytes> queue;
    std::size_t queued_bytes = 0;
    std::atomic<bool> closing{false};
    std::atomic<bool> reader_done{false}, writer_done{false};
    std::thread reader, writer;
  };

  Options options;
  igtl_net::Fd listener;
  igtl_net::Endpoint bound;
  std::atomic<bool> stopping{false};

  mutable std::mutex mutex;  // guards clients, latched, next_id; taken before a Client::mutex
  std::vector<std::shared_ptr<Client>> clients;
  std::vector<std::pair<std::string, Bytes>> latched;  // key "<type>/<device>", in order of first latching
  int next_id = 1;

  std::atomic<std::uint64_t> accepted{0}, closed{0}, dropped_slow{0}, malformed{0}, queued{0}, skipped{0},
      point_lists{0}, refused_not_allowed{0}, refused_full{0}, timed_out{0}, reaped{0}, accept_errors{0},
      thread_failures{0}, callback_exceptions{0};
  LogThrottle refusal_log, accept_error_log;  // acceptor thread only
  std::thread acceptor;

  /// Never throws: it is called from the catch blocks of the threads.
  void log(LogLevel level, const std::string& text) const noexcept {
    try {
      if (options.log) {
        options.log(level, text);
      } else {
        std::cerr << "[igtl] " << text << std::endl;
      }
    } catch (...) {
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
    if (kind == CloseKind::TimedOut) ++timed_out;
    log(kind == CloseKind::Normal ? LogLevel::Info : LogLevel::Warn,
        "client " + std::to_string(c.id) + " (" + describe(c.peer) + ") disconnected: " + reason);
    ::shutdown(c.fd.get(), SHUT_RDWR);  // last (counted and logged first): the peer sees the close now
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
  enum class ReadResult { Ok, Eof, Stopped, TimedOut };

  /// The deadline of one message: armed by its first byte (a client idle between messages has none).
  struct Deadline {
    bool armed = false;
    Clock::time_point at{};
  };

  /// Reads exactly n bytes, waking every poll interval to look at the stop flags and the deadline.
  ReadResult readExact(Client& c, unsigned char* buffer, std::size_t n, Deadline& deadline) {
    std::size_t got = 0;
    while (got < n) {
      if (stopping || c.closing) return ReadResult::Stopped;
      int wait_ms = options.poll_interval_ms;
      if (deadline.armed) {
        const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline.at - Clock::now()).count();
        if (left <= 0) return ReadResult::TimedOut;
        wait_ms = static_cast<int>(std::min<long long>(wait_ms, left));
      }
      const int ready = igtl_net::waitFor(c.fd.get(), POLLIN, wait_ms);
      if (ready < 0) return ReadResult::Eof;
      if (ready == 0) continue;
      const ssize_t r = ::recv(c.fd.get(), buffer + got, std::min<std::size_t>(n - got, 1 << 20), MSG_DONTWAIT);
      if (r > 0) {
        got += static_cast<std::size_t>(r);
        if (!deadline.armed) {
          deadline.armed = true;
          deadline.at = Clock::now() + std::chrono::milliseconds(options.message_timeout_ms);
        }
      } else if (r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
        return ReadResult::Eof;  // closed or reset
      }
    }
    return ReadResult::Ok;
  }

  /// Reads a body of `size` bytes, into `body` when given (its size is capped before this is called), else
  /// through `chunk` and discarded; returns its CRC-64 in `crc`.
  ReadResult readBody(Client& c, std::uint64_t size, std::vector<unsigned char>* body,
                      std::vector<unsigned char>& chunk, Deadline& deadline, igtl_uint64& crc) {
    crc = crc64(nullptr, 0, 0ULL);
    if (body) {
      body->resize(static_cast<std::size_t>(size));
      const ReadResult r = readExact(c, body->data(), body->size(), deadline);
      if (r == ReadResult::Ok && options.check_crc) crc = crc64(body->data(), body->size(), crc);
      return r;
    }
    if (chunk.empty()) chunk.resize(kSkipChunk);
    for (std::uint64_t left = size; left > 0;) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left, chunk.size()));
      const ReadResult r = readExact(c, chunk.data(), n, deadline);
      if (r != ReadResult::Ok) return r;
      if (options.check_crc) crc = crc64(chunk.data(), n, crc);
      left -= n;
    }
    return ReadResult::Ok;
  }

  /// Closes the client for a read that did not complete; false when the read did complete.
  bool closeOnFailedRead(Client& c, ReadResult r, const Deadline& deadline, const std::string& what) {
    if (r == ReadResult::Ok) return false;
    if (r == ReadResult::Eof) {
      close(c, deadline.armed ? "connection closed by the client inside " + what : "connection closed by the client",
            CloseKind::Normal);
    } else if (r == ReadResult::TimedOut) {
      close(c, what + " not complete within " + std::to_string(options.message_timeout_ms) +
                   " ms of its first byte (message_timeout_ms)", CloseKind::TimedOut);
    }
    return true;
  }

  /// A header that cannot be served; empty when it is acceptable.
  std::string headerProblem(const IgtlHeader& h, const std::string& device) const {
    if (h.version != 1 && h.version != 2) {
      return "malformed header: version " + std::to_string(h.version) + " (expected 1 or 2)";
    }
    if (h.type.empty() || !printable(h.type)) return "malformed header: message type is not printable ASCII";
    const std::uint64_t cap = igtlBodySizeCap(h.type, options.max_body_size);
    if (h.body_size > cap) {
      return "malformed header: " + h.type + " '" + device + "' body size " + std::to_string(h.body_size) +
             " bytes exceeds the limit of " + std::to_string(cap) + " for " + h.type;
    }
    return "";
  }

  void readMessages(Client& c) {
    std::vector<unsigned char> body, chunk;
    while (!stopping && !c.closing) {
      Deadline deadline;
      unsigned char raw[kIgtlHeaderSize];
      if (closeOnFailedRead(c, readExact(c, raw, kIgtlHeaderSize, deadline), deadline, "a message header")) break;
      const IgtlHeader h = parseIgtlHeader(raw);
      const std::string device = textForLog(h.device_name);
      const std::string problem = headerProblem(h, device);
      if (!problem.empty()) {
        close(c, problem, CloseKind::Malformed);
        break;
      }
      const bool keep = h.type == "POINT";
      igtl_uint64 crc = 0;
      const ReadResult r = readBody(c, h.body_size, keep ? &body : nullptr, chunk, deadline, crc);
      if (closeOnFailedRead(c, r, deadline, h.type + " '" + device + "'")) break;
      if (options.check_crc && crc != h.crc) {
        close(c, "bad CRC in " + h.type + " '" + device + "'", CloseKind::Malformed);
        break;
      }
      if (!keep) {
        ++skipped;  // STATUS, GET_*, CAPABILITY, IMAGE, ...: not for us
        continue;
      }
      receivePoints(c, h, body);
      if (body.capacity() > kSkipChunk) std::vector<unsigned char>().swap(body);  // hold no big buffer idle
    }
  }

  void receivePoints(Client& c, const IgtlHeader& h, const std::vector<unsigned char>& body) {
    const std::string who = "client " + std::to_string(c.id) + " (" + describe(c.peer) + ")";
    std::string error;
    std::vector<std::string> warnings;
    IgtlPointList list;
    const bool ok = parseIgtlPointBody(h, body.data(), body.size(), list, error, warnings);
    for (const std::string& w : warnings) log(LogLevel::Warn, who + ": POINT '" + list.device_name + "': " + w);
    if (!ok) {
      ++skipped;
      log(LogLevel::Warn, who + ": POINT '" + textForLog(h.device_name) + "' skipped: " + error);
      return;
    }
    list.client_id = c.id;
    list.sender = c.peer.address;
    list.sender_port = c.peer.port;
    ++point_lists;
    if (!options.on_points) return;
    try {
      options.on_points(list);
    } catch (...) {
      ++callback_exceptions;
      log(LogLevel::Error, who + ": POINT '" + list.device_name + "' handler failed: " + currentExceptionText());
    }
  }

  /// A thread's body: whatever it throws closes that client, never the process.
  void guarded(Client& c, const char* what, void (Impl::*body)(Client&)) {
    std::string failure;
    try {
      (this->*body)(c);
      return;
    } catch (...) {
      failure = std::string(what) + " failed: " + currentExceptionText();
    }
    log(LogLevel::Error, "client " + std::to_string(c.id) + ": " + failure);
    close(c, failure, CloseKind::Normal);
  }

  void readLoop(Client& c) {
    guarded(c, "reader", &Impl::readMessages);
    c.reader_done = true;
  }

  // --- writing -------------------------------------------------------------------------------------
  enum class SendResult { Ok, Stopped, TimedOut, Failed };

  /// Sends all n bytes; TimedOut when nothing is accepted for send_timeout_ms.
  SendResult sendAll(Client& c, const unsigned char* data, std::size_t n, int& error) {
    std::size_t sent = 0;
    auto progress = Clock::now();
    while (sent < n) {
      if (stopping || c.closing) return SendResult::Stopped;
      const int ready = igtl_net::waitFor(c.fd.get(), POLLOUT, options.poll_interval_ms);
      if (ready < 0) return (error = errno, SendResult::Failed);
      if (ready > 0) {
        const ssize_t r = ::send(c.fd.get(), data + sent, n - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (r > 0) {
          sent += static_cast<std::size_t>(r);
          progress = Clock::now();
          continue;
        }
        if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return (error = errno, SendResult::Failed);
      }
      if (Clock::now() - progress > std::chrono::milliseconds(options.send_timeout_ms)) return SendResult::TimedOut;
    }
    return SendResult::Ok;
  }

  void writeMessages(Client& c) {
    while (true) {
      Bytes next;
      {
        std::unique_lock<std::mutex> lock(c.mutex);
        c.wake.wait_for(lock, std::chrono::milliseconds(options.poll_interval_ms),
                        [&] { return stopping || c.closing || !c.queue.empty(); });
        if (stopping || c.closing) return;
        if (c.queue.empty()) continue;
        next = c.queue.front();
        c.queue.pop_front();
        c.queued_bytes -= next->size();
      }
      int error = 0;
      const SendResult r = sendAll(c, next->data(), next->size(), error);
      if (r == SendResult::Stopped) return;
      if (r == SendResult::TimedOut) {
        close(c, "send timed out (nothing accepted for " + std::to_string(options.send_timeout_ms) +
                     " ms: the client does not read)", CloseKind::Slow);
        return;
      }
      if (r == SendResult::Failed) {
        close(c, std::string("send failed (") + std::strerror(error) + ")", CloseKind::Normal);
        return;
      }
    }
  }

  void writeLoop(Client& c) {
    guarded(c, "writer", &Impl::writeMessages);
    c.writer_done = true;
  }

  // --- accepting and reaping -----------------------------------------------------------------------
  std::thread startThread(std::function<void()> body) {
    return options.start_thread ? options.start_thread(std::move(body)) : std::thread(std::move(body));
  }

  void logRefusal(const std::string& text) {
    std::string suffix;
    if (refusal_log.admit(suffix)) log(LogLevel::Warn, text + suffix);
  }

  /// Applies the allow-list and the client cap, then starts the client; `fd` is closed at once if refused.
  void admit(igtl_net::Fd fd, const igtl_net::Endpoint& peer) {
    if (!options.allow.empty() && std::find(options.allow.begin(), options.allow.end(), peer.address) == options.allow.end()) {
      ++refused_not_allowed;
      logRefusal("refused a connection from " + describe(peer) + ": address not in the allow-list (igtl_allow)");
      return;
    }
    std::size_t active = 0, total = 0;
    {
      std::lock_guard<std::mutex> lock(mutex);
      total = clients.size();
      for (const auto& c : clients) active += c->closing ? 0 : 1;
    }
    // The cap counts clients being served; closing ones (threads ending, not yet reaped) do not keep a
    // reconnecting Slicer out, but they count against a hard bound of 2 max_clients, so threads stay bounded.
    if (active >= options.max_clients || total >= 2 * options.max_clients) {
      ++refused_full;
      logRefusal("refused a connection from " + describe(peer) + ": " + std::to_string(active) +
                 " clients connected, the most allowed (igtl_max_clients " + std::to_string(options.max_clients) +
                 ")" + (active < options.max_clients ? ", " + std::to_string(total - active) + " still closing" : ""));
      return;
    }
    addClient(std::move(fd), peer);
  }

  void addClient(igtl_net::Fd fd, const igtl_net::Endpoint& peer) {
    auto c = std::make_shared<Client>();
    c->fd = std::move(fd);
    c->peer = peer;
    std::size_t count = 0, replayed = 0;
    {
      std::lock_guard<std::mutex> lock(mutex);
      c->id = next_id++;
      replayed = latched.size();
      for (const auto& entry : latched) {  // before anything else, so a new client sees the static edges
        c->queue.push_back(entry.second);
        c->queued_bytes += entry.second->size();
      }
      clients.push_back(c);  // from here on reap() owns it, whatever happens below
      count = clients.size();
    }
    ++accepted;
    Client* raw = c.get();
    if (!startClientThread(*c, c->reader, c->reader_done, [this, raw] { readLoop(*raw); }, "reader")) {
      c->writer_done = true;  // never started
      return;
    }
    if (!startClientThread(*c, c->writer, c->writer_done, [this, raw] { writeLoop(*raw); }, "writer")) return;
    log(LogLevel::Info, "client " + std::to_string(c->id) + " connected from " + describe(peer) + " (" +
                            std::to_string(count) + " connected, " + std::to_string(replayed) +
                            " latched messages replayed)");
  }

  /// Starts one of a client's threads; on failure the client is closed and that thread's `done` flag set.
  bool startClientThread(Client& c, std::thread& slot, std::atomic<bool>& done, std::function<void()> body,
                         const char* what) {
    try {
      slot = startThread(std::move(body));
      return true;
    } catch (...) {
      ++thread_failures;
      done = true;
      const std::string failure = std::string("its ") + what + " thread could not start (" + currentExceptionText() + ")";
      log(LogLevel::Error, "client " + std::to_string(c.id) + " (" + describe(c.peer) + "): " + failure);
      close(c, failure, CloseKind::Normal);
      return false;
    }
  }

  /// Joins and drops clients whose threads ended (all of them when stopping). Each client is taken out of
  /// the list and joined exactly once: the test "finished" is evaluated once per client.
  void reap(bool all) {
    std::vector<std::shared_ptr<Client>> done, remaining;
    {
      std::lock_guard<std::mutex> lock(mutex);
      for (auto& c : clients) {
        ((all || (c->reader_done && c->writer_done)) ? done : remaining).push_back(std::move(c));
      }
      clients.swap(remaining);
    }
    for (const auto& c : done) {
      if (all) close(*c, "server shutting down", CloseKind::Normal);
      c->wake.notify_all();
      if (c->reader.joinable()) c->reader.join();
      if (c->writer.joinable()) c->writer.join();
      ++reaped;
    }
  }

  /// Sleeps `ms`, in poll intervals so that stopping is not delayed.
  void pause(int ms) {
    for (auto end = Clock::now() + std::chrono::milliseconds(ms); !stopping && Clock::now() < end;) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::min(ms, options.poll_interval_ms)));
    }
  }

  /// One round: reap, then wait for and admit one connection. An accept() error pauses, doubling up to 1 s:
  /// EMFILE leaves the connection pending, so poll() would report it at once again (a busy loop).
  void acceptOnce(int& backoff_ms) {
    reap(false);
    igtl_net::Endpoint peer;
    int error = 0;
    const int fd = igtl_net::acceptWithin(listener.get(), options.poll_interval_ms, peer, error);
    if (fd >= 0) {
      backoff_ms = 0;
      admit(igtl_net::Fd(fd), peer);
      return;
    }
    if (error == 0) return;  // timeout
    ++accept_errors;
    backoff_ms = std::min(backoff_ms > 0 ? 2 * backoff_ms : 50, kMaxBackoffMs);
    std::string suffix;
    if (accept_error_log.admit(suffix)) {
      log(LogLevel::Error, std::string("accepting a connection failed: ") + std::strerror(error) + "; retrying in " +
                               std::to_string(backoff_ms) + " ms" + suffix);
    }
    pause(backoff_ms);
  }

  void acceptLoop() {
    int backoff_ms = 0;
    while (!stopping) {
      try {
        acceptOnce(backoff_ms);
      } catch (...) {  // e.g. bad_alloc: the server goes on
        log(LogLevel::Error, "acceptor: " + currentExceptionText());
        pause(options.poll_interval_ms);
      }
    }
    try {
      reap(true);
    } catch (...) {
      log(LogLevel::Error, "acceptor: shutting the clients down failed");
    }
  }
};

// ------------------------------------------------------------------------------------------------------
IgtlServer::IgtlServer(Options options) : impl_(std::make_unique<Impl>()) {
  if (options.port < 0 || options.port > 65535) throw IgtlServerError("port " + std::to_string(options.port) + " out of range");
  if (options.send_timeout_ms <= 0) throw IgtlServerError("send_timeout_ms must be > 0");
  if (options.poll_interval_ms <= 0) throw IgtlServerError("poll_interval_ms must be > 0");
  if (options.message_timeout_ms <= 0) throw IgtlServerError("message_timeout_ms must be > 0");
  if (options.max_clients < 1) throw IgtlServerError("max_clients must be >= 1");
  if (options.listen_backlog < 1) throw IgtlServerError("listen_backlog must be >= 1");
  try {
    for (std::string& a : options.allow) a = igtl_net::canonicalAddress(a);
    impl_->listener = igtl_net::listenOn(options.bind_address, options.port, options.listen_backlog);
  } catch (const std::exception& e) {
    throw IgtlServerError(e.what());
  }
  impl_->options = std::move(options);
  impl_->bound = igtl_net::localEndpoint(impl_->listener.get());
  impl_->acceptor = std::thread([this] { impl_->acceptLoop(); });
}

IgtlServer::~IgtlServer() {
  impl_->stopping = true;
  if (impl_->acceptor.joinable()) impl_->acceptor.join();
}

int IgtlServer::port() const { return impl_->bound.port; }

std::string IgtlServer::boundAddress() const { return impl_->bound.address; }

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
  s.clients_refused_not_allowed = impl_->refused_not_allowed;
  s.clients_refused_full = impl_->refused_full;
  s.clients_timed_out = impl_->timed_out;
  s.clients_reaped = impl_->reaped;
  s.accept_errors = impl_->accept_errors;
  s.thread_start_failures = impl_->thread_failures;
  s.callback_exceptions = impl_->callback_exceptions;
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
  if (text.size() > kIgtlMaxStringBytes) {
    throw std::invalid_argument("STRING of " + std::to_string(text.size()) + " bytes (max 65535)");
  }
  igtl::StringMessage::Pointer m = igtl::StringMessage::New();
  setHeader(m, device_name, stamp);
  if (!printable(text)) m->SetEncoding(106);  // MIBenum UTF-8 (the default, 3, is US-ASCII)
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
