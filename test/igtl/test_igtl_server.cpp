// IgtlServer without ROS: clients written with the same OpenIGTLink library connect to a server on a free
// port and check what arrives on the wire (mm, stamps, order), what the server does with what they send
// (POINT in metres, STATUS and unknown types skipped, malformed headers close that client only), latched
// replay, several clients, a stalled client, disconnect/reconnect and shutdown.
#include <gtest/gtest.h>

#include <cmath>
#include <condition_variable>
#include <memory>
#include <mutex>

#include "igtl_test_client.h"
#include "igtl_test_sinks.h"
#include "surgnav/igtl/igtl_server.h"

using namespace surgnav;
using igtl_test::Client;
using igtl_test::Clock;
using igtl_test::waitFor;

namespace {

/// Collects what on_points delivers.
using PointSink = igtl_test::PointLists;

IgtlServer::Options quietOptions() {
  IgtlServer::Options o;
  o.port = 0;  // any free port: parallel runs cannot collide
  o.log = [](IgtlServer::LogLevel, const std::string&) {};
  return o;
}

/// R = rotation of 0.3 rad about (1, 2, 3)/|.|, t in metres.
IgtlRigid testRigid(double tx, double ty, double tz) {
  const double n = std::sqrt(14.0), ux = 1 / n, uy = 2 / n, uz = 3 / n, a = 0.3, c = std::cos(a), s = std::sin(a);
  IgtlRigid T;
  T.rotation = {{c + ux * ux * (1 - c), ux * uy * (1 - c) - uz * s, ux * uz * (1 - c) + uy * s,
                 uy * ux * (1 - c) + uz * s, c + uy * uy * (1 - c), uy * uz * (1 - c) - ux * s,
                 uz * ux * (1 - c) - uy * s, uz * uy * (1 - c) + ux * s, c + uz * uz * (1 - c)}};
  T.translation = {{tx, ty, tz}};
  return T;
}

void expectMatrixMm(const igtl::Matrix4x4& m, const IgtlRigid& T) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(m[r][c], T.rotation[3 * r + c], 1e-6) << "R(" << r << ", " << c << ")";
    EXPECT_NEAR(m[r][3], T.translation[r] * 1e3, 1e-4) << "t[" << r << "] (mm)";  // float: ~1e-5 mm at 300 mm
    EXPECT_EQ(m[3][r], 0.0f);
  }
  EXPECT_EQ(m[3][3], 1.0f);
}

/// A connected client the server has accepted.
std::unique_ptr<Client> connect(const IgtlServer& server, std::size_t expected_clients) {
  auto c = std::make_unique<Client>(server.port());
  EXPECT_TRUE(c->connected());
  EXPECT_TRUE(waitFor([&] { return server.clientCount() == expected_clients; })) << server.clientCount();
  return c;
}

}  // namespace

TEST(IgtlServer, SendsTransformInMillimetresWithTheStamp) {
  IgtlServer server(quietOptions());
  ASSERT_GT(server.port(), 0);
  auto client = connect(server, 1);
  const IgtlRigid T = testRigid(0.1, -0.2, 0.3);
  server.sendTransform("PointerTipToCt", T, IgtlStamp{1700000000u, 123456789u});
  const auto m = client->receive();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->type, "TRANSFORM");
  EXPECT_EQ(m->device, "PointerTipToCt");
  EXPECT_EQ(m->sec, 1700000000u);
  EXPECT_NEAR(double(m->nsec), 123456789.0, 0.5);  // 32.32 fixed point on the wire: exact to < 1 ns
  expectMatrixMm(m->matrix, T);
  // The stamp survives the 32.32 fixed point exactly at the ends of the range too.
  for (const std::uint32_t nsec : {0u, 1u, 500000000u, 999999999u}) {
    server.sendTransform("PointerTipToCt", T, IgtlStamp{1700000002u, nsec});
    const auto r = client->receive();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->sec, 1700000002u);
    EXPECT_EQ(r->nsec, nsec);
  }
}

TEST(IgtlServer, SendsStringAndPoints) {
  IgtlServer server(quietOptions());
  auto client = connect(server, 1);
  server.sendString("PointerTipToCtError", "status=OK rms_mm=0.712 bound_mm=1.630 worst_mm=2.954", IgtlStamp{5, 0});
  IgtlPoint a, b;
  a.name = "F-1";
  a.position = {{0.01, -0.02, 0.125}};
  b.name = "F-2";
  b.position = {{-0.3, 0.0, 1.5}};
  server.sendPoints("Fiducials", {a, b}, IgtlStamp{6, 0});
  const auto s = client->receive();
  ASSERT_TRUE(s);
  EXPECT_EQ(s->type, "STRING");
  EXPECT_EQ(s->device, "PointerTipToCtError");
  EXPECT_EQ(s->text, "status=OK rms_mm=0.712 bound_mm=1.630 worst_mm=2.954");
  const auto p = client->receive();
  ASSERT_TRUE(p);
  EXPECT_EQ(p->type, "POINT");
  ASSERT_EQ(p->positions_mm.size(), 2u);
  EXPECT_EQ(p->names[0], "F-1");
  EXPECT_NEAR(p->positions_mm[0][0], 10.0f, 1e-4);
  EXPECT_NEAR(p->positions_mm[0][1], -20.0f, 1e-4);
  EXPECT_NEAR(p->positions_mm[0][2], 125.0f, 1e-4);
  EXPECT_NEAR(p->positions_mm[1][0], -300.0f, 1e-3);
  EXPECT_NEAR(p->positions_mm[1][2], 1500.0f, 1e-3);
}

TEST(IgtlServer, RefusesDeviceNamesLongerThanTwentyCharacters) {
  IgtlServer server(quietOptions());
  EXPECT_NO_THROW(server.sendString(std::string(20, 'A'), "x", IgtlStamp{}));
  EXPECT_THROW(server.sendString(std::string(21, 'A'), "x", IgtlStamp{}), std::invalid_argument);
  EXPECT_THROW(server.sendTransform("", IgtlRigid{}, IgtlStamp{}), std::invalid_argument);
  EXPECT_FALSE(isValidIgtlDeviceName("PointerTipToPatientRef"));  // 22: never truncated
  EXPECT_TRUE(isValidIgtlDeviceName("PointerTipToCt"));
}

TEST(IgtlServer, PortInUseIsRefused) {
  IgtlServer first(quietOptions());
  IgtlServer::Options o = quietOptions();
  o.port = first.port();
  EXPECT_THROW(IgtlServer second(o), IgtlServerError);
}

TEST(IgtlServer, SkipsStatusAndUnknownTypesAndDispatchesPointsInMetres) {
  PointSink sink;
  IgtlServer::Options o = quietOptions();
  o.on_points = std::ref(sink);
  IgtlServer server(o);
  auto client = connect(server, 1);

  // What Slicer sends on connect, and a type nobody knows, with a body of its own.
  igtl::StatusMessage::Pointer status = igtl::StatusMessage::New();
  status->SetDeviceName("Slicer");
  status->SetCode(igtl::StatusMessage::STATUS_OK);
  status->SetErrorName("");
  status->SetStatusString("connected");
  ASSERT_TRUE(client->send(status));
  std::vector<unsigned char> junk(1000);
  for (std::size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<unsigned char>(i * 7);
  ASSERT_TRUE(client->sendRaw(1, "FOO_BAR", junk.size(), junk));
  ASSERT_TRUE(client->sendRaw(1, "GET_CAPABIL", 0, {}));

  igtl::PointMessage::Pointer points = igtl::PointMessage::New();
  points->SetDeviceName("F");
  points->SetTimeStamp(1700000001u, 1u << 30);  // 0.25 s exactly
  for (int i = 0; i < 3; ++i) {
    igtl::PointElement::Pointer e = igtl::PointElement::New();
    e->SetName(("F-" + std::to_string(i + 1)).c_str());
    e->SetGroupName("Fiducial");
    e->SetPosition(10.0f * (i + 1), -25.5f, 100.0f);  // mm on the wire
    e->SetRadius(2.0f);
    points->AddPointElement(e);
  }
  ASSERT_TRUE(client->send(points));

  ASSERT_TRUE(sink.waitCount(1)) << "the POINT after the skipped messages never arrived (stream out of sync?)";
  const IgtlPointList& l = sink.lists.front();
  EXPECT_EQ(l.device_name, "F");
  EXPECT_EQ(l.client_id, 1);
  EXPECT_EQ(l.stamp.sec, 1700000001u);
  EXPECT_EQ(l.stamp.nsec, 250000000u);
  ASSERT_EQ(l.points.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(l.points[i].name, "F-" + std::to_string(i + 1));
    EXPECT_EQ(l.points[i].group, "Fiducial");
    EXPECT_NEAR(l.points[i].position[0], 0.010 * (i + 1), 1e-9);  // metres
    EXPECT_NEAR(l.points[i].position[1], -0.0255, 1e-9);
    EXPECT_NEAR(l.points[i].position[2], 0.1, 1e-9);
    EXPECT_NEAR(l.points[i].radius, 0.002, 1e-9);
  }
  EXPECT_EQ(server.stats().messages_skipped, 3u);
  EXPECT_EQ(server.stats().point_lists_received, 1u);
  EXPECT_EQ(server.clientCount(), 1u);
  // Still served after all that.
  server.sendString("Still", "there", IgtlStamp{});
  const auto m = client->receive();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->text, "there");
}

TEST(IgtlServer, AcceptsHeaderVersion2PointWithExtendedHeaderAndMetadata) {
  PointSink sink;
  IgtlServer::Options o = quietOptions();
  o.on_points = std::ref(sink);
  IgtlServer server(o);
  auto client = connect(server, 1);
  igtl::PointMessage::Pointer points = igtl::PointMessage::New();
  igtl::PointElement::Pointer e = igtl::PointElement::New();
  e->SetName("T");
  e->SetPosition(1.0f, 2.0f, 3.0f);
  points->AddPointElement(e);
  points->Pack();
  const auto* content = static_cast<const unsigned char*>(points->GetPackBodyPointer());
  // Extended header (12 bytes: its size, metadata header size, metadata size, message id), content, one
  // metadata entry: header (count 1; key size 1, encoding 3, value size 1) and "k" "v".
  std::vector<unsigned char> body = {0, 12, 0, 10, 0, 0, 0, 2, 0, 0, 0, 7};
  body.insert(body.end(), content, content + points->GetPackBodySize());
  const std::vector<unsigned char> metadata = {0, 1, 0, 1, 0, 3, 0, 0, 0, 1, 'k', 'v'};
  body.insert(body.end(), metadata.begin(), metadata.end());
  ASSERT_TRUE(client->sendRaw(2, "POINT", body.size(), body));
  ASSERT_TRUE(sink.waitCount(1));
  ASSERT_EQ(sink.lists[0].points.size(), 1u);
  EXPECT_EQ(sink.lists[0].points[0].name, "T");
  EXPECT_NEAR(sink.lists[0].points[0].position[2], 0.003, 1e-9);
  EXPECT_EQ(server.clientCount(), 1u);
}

TEST(IgtlServer, MalformedHeadersCloseOnlyThatClient) {
  IgtlServer::Options o = quietOptions();
  o.max_body_size = 16u * 1024u * 1024u;
  IgtlServer server(o);
  auto good = connect(server, 1);
  const std::vector<std::function<void(Client&)>> offences = {
      [](Client& c) { c.sendRaw(99, "STATUS", 0, {}); },                          // bad version
      [](Client& c) { c.sendRaw(1, "IMAGE", 16u * 1024u * 1024u + 1u, {}); },    // body past the cap
      [](Client& c) { c.sendRaw(1, "STATUS", 4, {1, 2, 3, 4}, 12345u); },       // bad CRC
  };
  for (std::size_t i = 0; i < offences.size(); ++i) {
    auto bad = connect(server, 2);
    offences[i](*bad);
    EXPECT_TRUE(bad->closedByServer()) << "offence " << i << " did not close the offending client";
    EXPECT_TRUE(waitFor([&] { return server.clientCount() == 1; })) << "offence " << i;
    EXPECT_EQ(server.stats().clients_malformed, i + 1);
    server.sendString("Alive", "after offence " + std::to_string(i), IgtlStamp{});
    const auto m = good->receive();
    ASSERT_TRUE(m) << "the other client was not served after offence " << i;
    EXPECT_EQ(m->text, "after offence " + std::to_string(i));
  }
}

TEST(IgtlServer, DisconnectAndReconnect) {
  IgtlServer server(quietOptions());
  for (int round = 0; round < 3; ++round) {
    auto client = connect(server, 1);
    server.sendString("Round", std::to_string(round), IgtlStamp{});
    const auto m = client->receive();
    ASSERT_TRUE(m);
    EXPECT_EQ(m->text, std::to_string(round));
    client->close();
    ASSERT_TRUE(waitFor([&] { return server.clientCount() == 0; })) << "round " << round;
    server.sendString("Round", "nobody listens", IgtlStamp{});  // must not fail or block
  }
  EXPECT_EQ(server.stats().clients_accepted, 3u);
  EXPECT_TRUE(waitFor([&] { return server.stats().clients_closed == 3u; })) << server.stats().clients_closed;
}

TEST(IgtlServer, TwoClientsReceiveTheSameSequence) {
  IgtlServer server(quietOptions());
  auto a = connect(server, 1);
  auto b = connect(server, 2);
  for (int i = 0; i < 50; ++i) server.sendTransform("T", testRigid(0.001 * i, 0, 0), IgtlStamp{100u + i, 0});
  for (Client* c : {a.get(), b.get()}) {
    for (int i = 0; i < 50; ++i) {
      const auto m = c->receive();
      ASSERT_TRUE(m) << "message " << i;
      EXPECT_EQ(m->sec, 100u + i);
      EXPECT_NEAR(m->matrix[0][3], float(i), 1e-4);  // 0.001 i m = i mm
    }
  }
}

TEST(IgtlServer, LatchedMessagesAreReplayedToNewClients) {
  IgtlServer server(quietOptions());
  auto early = connect(server, 1);
  server.sendTransform("CtToPatientRef", testRigid(0.01, 0, 0), IgtlStamp{1, 0}, true);
  server.sendTransform("TipToPointer", testRigid(0, 0, -0.16), IgtlStamp{2, 0}, true);
  server.sendTransform("CtToPatientRef", testRigid(0.02, 0, 0), IgtlStamp{3, 0}, true);  // a new registration
  server.sendString("Live", "not latched", IgtlStamp{4, 0});
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(early->receive()) << "live message " << i;

  auto late = connect(server, 2);
  const auto first = late->receive();
  const auto second = late->receive();
  ASSERT_TRUE(first && second);
  EXPECT_EQ(first->device, "CtToPatientRef");  // in order of first latching, with the latest value
  EXPECT_EQ(first->sec, 3u);
  EXPECT_NEAR(first->matrix[0][3], 20.0f, 1e-4);
  EXPECT_EQ(second->device, "TipToPointer");
  EXPECT_NEAR(second->matrix[2][3], -160.0f, 1e-4);
  server.sendString("Live", "next", IgtlStamp{5, 0});
  const auto next = late->receive();
  ASSERT_TRUE(next);
  EXPECT_EQ(next->text, "next") << "the late client got something else after the latched messages";
}

TEST(IgtlServer, StalledClientIsDroppedWithoutBlockingTheCallerOrOthers) {
  std::mutex log_mutex;
  std::vector<std::string> warnings;
  IgtlServer::Options o = quietOptions();
  o.max_queued_bytes = 256 * 1024;
  o.log = [&](IgtlServer::LogLevel level, const std::string& text) {
    std::lock_guard<std::mutex> lock(log_mutex);
    if (level != IgtlServer::LogLevel::Info) warnings.push_back(text);
  };
  IgtlServer server(o);
  auto stalled = connect(server, 1);  // never reads
  auto reader = connect(server, 2);
  const std::string big(60000, 'x');
  double slowest_call = 0.0;
  int sent = 0;
  // Paced by the reading client, so only the stalled one can fall behind: kernel buffers fill, then its queue.
  while (server.stats().clients_dropped_slow == 0 && sent < 2000) {
    const auto t0 = Clock::now();
    server.sendString("Big", big, IgtlStamp{static_cast<std::uint32_t>(sent), 0});
    slowest_call = std::max(slowest_call, std::chrono::duration<double>(Clock::now() - t0).count());
    const auto m = reader->receive(5.0);
    ASSERT_TRUE(m) << "the reading client starved after " << sent << " messages";
    ASSERT_EQ(m->sec, static_cast<std::uint32_t>(sent));
    ++sent;
  }
  EXPECT_EQ(server.stats().clients_dropped_slow, 1u) << "stalled client never dropped after " << sent << " messages";
  EXPECT_LT(slowest_call, 0.1) << "a send call blocked";
  EXPECT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  {
    std::lock_guard<std::mutex> lock(log_mutex);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("client 1"), std::string::npos) << warnings[0];
    // Normally the queue overflows first; a send making no progress for send_timeout_ms also drops it.
    EXPECT_TRUE(warnings[0].find("send queue full") != std::string::npos ||
                warnings[0].find("send timed out") != std::string::npos)
        << warnings[0];
  }
  server.sendString("Small", "still served", IgtlStamp{});
  const auto m = reader->receive();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->text, "still served");
}

TEST(IgtlServer, DestructionWithConnectedClientsIsPrompt) {
  auto server = std::make_unique<IgtlServer>(quietOptions());
  auto a = connect(*server, 1);
  auto b = connect(*server, 2);
  server->sendString("Bye", "x", IgtlStamp{});
  const auto t0 = Clock::now();
  server.reset();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 1.0);
  EXPECT_TRUE(a->closedByServer(1.0));
  EXPECT_TRUE(b->closedByServer(1.0));
}
