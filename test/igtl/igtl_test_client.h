// A test client acting as 3D Slicer, written with the same OpenIGTLink library as the server (ROS-free):
// shared by test/igtl/test_igtl_server.cpp and the rostest test/ros/igtl_bridge.cpp.
#pragma once

#include <igtlClientSocket.h>
#include <igtlMessageHeader.h>
#include <igtlPointMessage.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>
#include <igtl_util.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace igtl_test {

using Clock = std::chrono::steady_clock;

/// Now + `seconds`.
inline Clock::time_point after(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

/// Polls `done` every 2 ms until it holds or `timeout_s` passes.
inline bool waitFor(const std::function<bool()>& done, double timeout_s = 5.0) {
  const auto end = after(timeout_s);
  while (!done()) {
    if (Clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

/// The 32.32 fixed-point fraction of a second, by the protocol's definition (frac = nsec 2^32 / 1e9).
inline std::uint32_t fracOf(std::uint32_t nsec) {
  return static_cast<std::uint32_t>(((std::uint64_t(nsec) << 32) + 500000000u) / 1000000000u);
}
inline std::uint32_t nsecOf(std::uint32_t frac) {
  return static_cast<std::uint32_t>((std::uint64_t(frac) * 1000000000u + (1ull << 31)) >> 32);
}

/// A received message, decoded with the library's own message classes.
struct Received {
  std::string type, device;
  std::uint32_t sec = 0, nsec = 0;
  igtl::Matrix4x4 matrix{};   // TRANSFORM, as on the wire (mm)
  std::string text;           // STRING
  std::vector<std::array<float, 3>> positions_mm;  // POINT
  std::vector<std::string> names;
};

/// A client acting as Slicer.
class Client {
 public:
  explicit Client(int port) : socket_(igtl::ClientSocket::New()) {
    connected_ = socket_->ConnectToServer("127.0.0.1", port) == 0;
    if (connected_) socket_->SetReceiveTimeout(20);
  }
  ~Client() { socket_->CloseSocket(); }
  bool connected() const { return connected_; }
  void close() { socket_->CloseSocket(); }

  /// Reads exactly n bytes before the deadline. 0 = ok, 1 = timeout, 2 = connection closed.
  int read(unsigned char* data, std::size_t n, Clock::time_point deadline) {
    std::size_t got = 0;
    while (got < n) {
      const int r = socket_->Receive(data + got, static_cast<int>(n - got), 0);
      if (r > 0) {
        got += static_cast<std::size_t>(r);
      } else if (r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
        return 2;
      } else if (Clock::now() > deadline) {
        return 1;
      }
    }
    return 0;
  }

  /// A message whose body did not decode (or failed its CRC) is returned with type "BAD <type>".
  static std::optional<Received> bad(Received m) {
    m.type = "BAD " + m.type;
    return m;
  }

  std::optional<Received> receive(double timeout_s = 3.0) {
    const auto deadline = after(timeout_s);
    igtl::MessageHeader::Pointer header = igtl::MessageHeader::New();
    header->InitPack();
    if (read(static_cast<unsigned char*>(header->GetPackPointer()), header->GetPackSize(), deadline) != 0) return {};
    header->Unpack();
    Received m;
    m.type = header->GetDeviceType();
    m.device = header->GetDeviceName();
    unsigned int sec = 0, frac = 0;
    header->GetTimeStamp(&sec, &frac);
    m.sec = sec;
    m.nsec = nsecOf(frac);
    auto body = [&](igtl::MessageBase* msg) {
      msg->SetMessageHeader(header);
      msg->AllocatePack();
      if (read(static_cast<unsigned char*>(msg->GetPackBodyPointer()), msg->GetPackBodySize(), deadline) != 0) return false;
      return (msg->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) != 0;  // 1 = check the CRC
    };
    if (m.type == "TRANSFORM") {
      igtl::TransformMessage::Pointer t = igtl::TransformMessage::New();
      if (!body(t)) return bad(m);
      t->GetMatrix(m.matrix);
    } else if (m.type == "STRING") {
      igtl::StringMessage::Pointer s = igtl::StringMessage::New();
      if (!body(s)) return bad(m);
      m.text = s->GetString();
    } else if (m.type == "POINT") {
      igtl::PointMessage::Pointer p = igtl::PointMessage::New();
      if (!body(p)) return bad(m);
      for (int i = 0; i < p->GetNumberOfPointElement(); ++i) {
        igtl::PointElement::Pointer e;
        p->GetPointElement(i, e);
        std::array<float, 3> x{};
        e->GetPosition(x[0], x[1], x[2]);
        m.positions_mm.push_back(x);
        m.names.push_back(e->GetName());
      }
    } else {  // not ours: skip the body to stay in step
      std::vector<unsigned char> skip(static_cast<std::size_t>(header->GetBodySizeToRead()));
      if (read(skip.data(), skip.size(), deadline) != 0) return {};
    }
    return m;
  }

  /// True when the server closes the connection within the timeout (whatever it still had queued is read).
  bool closedByServer(double timeout_s = 3.0) {
    const auto deadline = after(timeout_s);
    unsigned char buffer[4096];
    while (Clock::now() < deadline) {
      const int r = socket_->Receive(buffer, sizeof buffer, 0);
      if (r == 0 || (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) return true;
    }
    return false;
  }

  bool send(const void* data, std::size_t size) { return socket_->Send(data, static_cast<int>(size)) == 1; }
  bool send(igtl::MessageBase* m) {
    m->Pack();
    return send(m->GetPackPointer(), static_cast<std::size_t>(m->GetPackSize()));
  }

  /// A hand-made message: header fields as given, CRC of the body unless `crc` is set.
  bool sendRaw(std::uint16_t version, const std::string& type, std::uint64_t body_size,
               const std::vector<unsigned char>& body, std::optional<std::uint64_t> crc = std::nullopt) {
    igtl_header h;
    std::memset(&h, 0, sizeof h);
    h.version = version;
    std::memcpy(h.name, type.data(), std::min<std::size_t>(type.size(), IGTL_HEADER_TYPE_SIZE));  // NUL-padded
    std::memcpy(h.device_name, "TestDevice", 10);
    h.timestamp = 0;
    h.body_size = body_size;
    h.crc = crc ? *crc : crc64(const_cast<unsigned char*>(body.data()), body.size(), crc64(nullptr, 0, 0ULL));
    igtl_header_convert_byte_order(&h);
    std::vector<unsigned char> bytes(reinterpret_cast<unsigned char*>(&h), reinterpret_cast<unsigned char*>(&h) + IGTL_HEADER_SIZE);
    bytes.insert(bytes.end(), body.begin(), body.end());
    return send(bytes.data(), bytes.size());
  }

 private:
  igtl::ClientSocket::Pointer socket_;
  bool connected_ = false;
};

}  // namespace igtl_test
