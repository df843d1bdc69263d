// Who can reach the OpenIGTLink server (CONVENTIONS.md section 9): the bound address (127.0.0.1 by default),
// the allow-list, the client cap, and the sender's address on every POINT list.
#include <gtest/gtest.h>

#include <memory>

#include "igtl_test_sinks.h"
#include "igtl_test_sockets.h"
#include "surgnav/igtl/igtl_server.h"

using namespace surgnav;
using namespace igtl_test;

namespace {

IgtlServer::Options options(LogLines& log) {
  IgtlServer::Options o;
  o.port = 0;
  o.log = std::ref(log);
  return o;
}

std::vector<unsigned char> onePointMessage() {
  return message("POINT", "F", pointElement("F-1", "Fiducial", "", 1.0f, 2.0f, 3.0f));
}

}  // namespace

TEST(IgtlExposure, BindsLoopbackOnlyByDefault) {
  LogLines log;
  IgtlServer server(options(log));
  EXPECT_EQ(server.boundAddress(), "127.0.0.1");
  const int local = rawConnect("127.0.0.1", server.port());
  EXPECT_GE(local, 0);
  // Every 127.x.y.z is this machine's, but a socket bound to 127.0.0.1 answers that address only.
  const int other_loopback = rawConnect("127.0.0.2", server.port());
  EXPECT_LT(other_loopback, 0) << "the default server is reachable through 127.0.0.2: it is not bound to 127.0.0.1";
  const std::string lan = nonLoopbackAddress();
  if (!lan.empty()) {
    const int via_lan = rawConnect(lan, server.port());
    EXPECT_LT(via_lan, 0) << "the default server is reachable on " << lan;
    if (via_lan >= 0) ::close(via_lan);
  }
  if (local >= 0) ::close(local);
  if (other_loopback >= 0) ::close(other_loopback);
}

TEST(IgtlExposure, WildcardBindIsReachableThroughOtherAddresses) {
  // The probe of the test above can see an open server: bound to every interface, 127.0.0.2 connects.
  LogLines log;
  IgtlServer::Options o = options(log);
  o.bind_address = "0.0.0.0";
  o.allow = {"127.0.0.2"};  // nobody else is served while this test runs
  IgtlServer server(o);
  EXPECT_EQ(server.boundAddress(), "0.0.0.0");
  const int fd = rawConnect("127.0.0.2", server.port(), "127.0.0.2");
  EXPECT_GE(fd, 0);
  EXPECT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  if (fd >= 0) ::close(fd);
}

TEST(IgtlExposure, BadAddressesAreRefusedAtStart) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.bind_address = "slicer-host";
  EXPECT_THROW(IgtlServer{o}, IgtlServerError);
  o = options(log);
  o.allow = {"127.0.0.1", "not-an-address"};
  try {
    IgtlServer server(o);
    ADD_FAILURE() << "an allow-list entry that is not an address was accepted";
  } catch (const IgtlServerError& e) {
    EXPECT_NE(std::string(e.what()).find("not-an-address"), std::string::npos) << e.what();
  }
  EXPECT_EQ(parseIgtlAddressList(" 127.0.0.1, ::1 ,,::ffff:10.0.0.7"),
            (std::vector<std::string>{"127.0.0.1", "::1", "10.0.0.7"}));
  EXPECT_TRUE(parseIgtlAddressList("").empty());
  EXPECT_THROW(parseIgtlAddressList("10.0.0.0/8"), std::invalid_argument);
}

TEST(IgtlExposure, AllowListRefusesOtherAddressesAndTheSenderIsOnEveryList) {
  LogLines log;
  PointLists points;
  IgtlServer::Options o = options(log);
  o.allow = {"127.0.0.2"};
  o.on_points = std::ref(points);
  IgtlServer server(o);

  const int refused = rawConnect("127.0.0.1", server.port());  // from 127.0.0.1: not on the list
  ASSERT_GE(refused, 0);
  rawSend(refused, onePointMessage());
  EXPECT_TRUE(rawClosedByPeer(refused, 2.0)) << "a client outside the allow-list was not closed";
  ::close(refused);
  EXPECT_EQ(server.stats().clients_refused_not_allowed, 1u);
  EXPECT_EQ(server.stats().point_lists_received, 0u);
  EXPECT_EQ(log.warningsWith("refused a connection from 127.0.0.1"), 1u) << log.allWarnings();

  const int allowed = rawConnect("127.0.0.1", server.port(), "127.0.0.2");
  ASSERT_GE(allowed, 0);
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  ASSERT_TRUE(rawSend(allowed, onePointMessage()));
  ASSERT_TRUE(points.waitCount(1));
  const IgtlPointList l = points.at(0);
  EXPECT_EQ(l.sender, "127.0.0.2");
  EXPECT_EQ(l.sender_port, localEndpointPort(allowed));
  ASSERT_EQ(l.points.size(), 1u);
  EXPECT_EQ(l.points[0].name, "F-1");
  ::close(allowed);
}

TEST(IgtlExposure, SenderOfAPlainClientIsItsAddress) {
  LogLines log;
  PointLists points;
  IgtlServer::Options o = options(log);
  o.on_points = std::ref(points);
  IgtlServer server(o);
  Client client(server.port());
  ASSERT_TRUE(client.connected());
  const auto m = onePointMessage();
  ASSERT_TRUE(client.send(m.data(), m.size()));
  ASSERT_TRUE(points.waitCount(1));
  EXPECT_EQ(points.at(0).sender, "127.0.0.1");
  EXPECT_GT(points.at(0).sender_port, 0);
}

TEST(IgtlExposure, MaxClientsRefusesTheExtraOneAtOnceAndLogsIt) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.max_clients = 2;
  IgtlServer server(o);
  auto a = std::make_unique<Client>(server.port());
  auto b = std::make_unique<Client>(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 2; }));

  const auto t0 = Clock::now();
  const int extra = rawConnect("127.0.0.1", server.port());
  ASSERT_GE(extra, 0);  // the kernel completes the handshake; the server closes it at once
  EXPECT_TRUE(rawClosedByPeer(extra, 2.0)) << "the third client was kept";
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 1.0);
  ::close(extra);
  EXPECT_EQ(server.stats().clients_refused_full, 1u);
  EXPECT_EQ(server.clientCount(), 2u);
  EXPECT_EQ(log.warningsWith("igtl_max_clients 2"), 1u) << log.allWarnings();

  server.sendString("Alive", "both served", IgtlStamp{});
  for (Client* c : {a.get(), b.get()}) {
    const auto m = c->receive();
    ASSERT_TRUE(m);
    EXPECT_EQ(m->text, "both served");
  }
  // A slot that frees up is served again.
  a.reset();
  ASSERT_TRUE(waitFor([&] { return server.stats().clients_reaped == 1; }));
  Client c(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 2; }));
  ASSERT_TRUE(stillServes(server, c, "new one"));
  EXPECT_EQ(server.stats().clients_refused_full, 1u);
}
