// Clients that try to exhaust the OpenIGTLink server (issue 22): idle floods, headers announcing huge bodies,
// clients that stop mid-message, mass disconnections, thread starts and accept() that fail, and a POINT
// handler that throws. The server must stay bounded (RSS, threads) and keep serving a well-behaved client.
#include <dirent.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <atomic>
#include <cstdlib>
#include <ctime>
#include <memory>
#include <system_error>
#include <thread>

#include "igtl_test_sinks.h"
#include "igtl_test_sockets.h"
#include "surgnav/igtl/igtl_server.h"
#include "surgnav/igtl/igtl_wire.h"

using namespace surgnav;
using namespace igtl_test;

namespace {

constexpr std::uint64_t k16MiB = 16u * 1024u * 1024u;

IgtlServer::Options options(LogLines& log) {
  IgtlServer::Options o;
  o.port = 0;
  o.log = std::ref(log);
  return o;
}

/// The well-behaved client gets message `i` (a TRANSFORM stamped i) within a second.
void expectStreams(IgtlServer& server, Client& client, std::uint32_t i) {
  server.sendTransform("PointerTipToCt", IgtlRigid{}, IgtlStamp{i, 0});
  const auto m = client.receive(2.0);
  ASSERT_TRUE(m) << "the well-behaved client got nothing for message " << i;
  EXPECT_EQ(m->sec, i);
}

double processCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

int highestOpenFd() {
  int highest = 2;
  if (DIR* d = opendir("/proc/self/fd")) {
    while (dirent* e = readdir(d)) highest = std::max(highest, std::atoi(e->d_name));
    closedir(d);
  }
  return highest;
}

}  // namespace

TEST(IgtlHostileClients, ThreeHundredIdleAndFortyHugeHeadersStayBoundedAndTheGoodClientStreams) {
  LogLines log;
  IgtlServer server(options(log));  // the defaults: 127.0.0.1, 8 clients
  Client good(server.port());
  ASSERT_TRUE(good.connected());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  const long rss0 = procStatus("VmRSS"), threads0 = procStatus("Threads");
  long max_threads = threads0;

  std::vector<int> fds;
  for (int i = 0; i < 340; ++i) {
    const int fd = rawConnect("127.0.0.1", server.port());
    ASSERT_GE(fd, 0) << "connection " << i << " failed: " << std::strerror(errno);
    fds.push_back(fd);
    if (i < 40) rawSend(fd, header(1, "POINT", "Huge", k16MiB, {}));  // then idle; the other 300 send nothing
    if (i % 20 == 0) {
      max_threads = std::max(max_threads, procStatus("Threads"));
      expectStreams(server, good, static_cast<std::uint32_t>(i));
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // let every header reach a reader
  max_threads = std::max(max_threads, procStatus("Threads"));
  const long rss_growth_kb = procStatus("VmRSS") - rss0;
  for (std::uint32_t i = 1000; i < 1010; ++i) expectStreams(server, good, i);
  std::printf("[ flood    ] RSS growth %ld kB, threads %ld before, at most %ld during; refused %llu, malformed %llu\n",
              rss_growth_kb, threads0, max_threads,
              static_cast<unsigned long long>(server.stats().clients_refused_full),
              static_cast<unsigned long long>(server.stats().clients_malformed));
  EXPECT_LT(rss_growth_kb, 64 * 1024) << "RSS grew by " << rss_growth_kb << " kB";
  EXPECT_LT(max_threads, 100);
  EXPECT_LE(server.clientCount(), 8u);
  EXPECT_GT(server.stats().clients_refused_full, 0u);
  EXPECT_GE(log.warningsWith("igtl_max_clients 8"), 1u);

  for (const int fd : fds) ::close(fd);  // all at once
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }, 5.0)) << server.clientCount();
  ASSERT_TRUE(waitFor([&] { return server.stats().clients_reaped + 1 == server.stats().clients_accepted; }, 5.0));
  expectStreams(server, good, 2000);
  Client late(server.port());  // and a new one gets in once the flood is gone
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 2; }));
  ASSERT_TRUE(stillServes(server, late, "after the flood"));
}

TEST(IgtlHostileClients, HeadersClaimingHugeBodiesAllocateNothingAndCloseAtOnce) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.max_clients = 45;  // every one of the 40 gets a reader: the size cap is what is tested
  IgtlServer server(o);
  const long rss0 = procStatus("VmRSS");
  long max_threads = 0;
  std::vector<int> fds;
  for (int i = 0; i < 40; ++i) {
    const int fd = rawConnect("127.0.0.1", server.port());
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(rawSend(fd, header(1, "POINT", "Huge", k16MiB, {})));
    fds.push_back(fd);
  }
  for (const int fd : fds) EXPECT_TRUE(rawClosedByPeer(fd, 2.0)) << "a 16 MiB POINT header was not refused";
  max_threads = procStatus("Threads");
  const long rss_growth_kb = procStatus("VmRSS") - rss0;
  std::printf("[ 16 MiB   ] RSS growth %ld kB with 40 headers of 16 MiB POINT bodies, threads %ld\n", rss_growth_kb,
              max_threads);
  EXPECT_LT(rss_growth_kb, 64 * 1024);
  EXPECT_LT(max_threads, 100);
  EXPECT_EQ(server.stats().clients_malformed, 40u);
  EXPECT_EQ(log.warningsWith("exceeds the limit of 262144 for POINT"), 40u) << log.allWarnings();
  for (const int fd : fds) ::close(fd);
}

TEST(IgtlHostileClients, EachTypeHasItsCapCheckedBeforeTheBody) {
  EXPECT_EQ(igtlBodySizeCap("POINT", k16MiB), 256u * 1024u);
  EXPECT_EQ(igtlBodySizeCap("STRING", k16MiB), 128u * 1024u);
  for (const char* small : {"TRANSFORM", "STATUS", "CAPABILITY", "GET_TRANS", "STT_TDATA", "STP_TDATA", "RTS_TDATA"}) {
    EXPECT_EQ(igtlBodySizeCap(small, k16MiB), 64u * 1024u) << small;
  }
  EXPECT_EQ(igtlBodySizeCap("IMAGE", k16MiB), k16MiB);
  EXPECT_EQ(igtlBodySizeCap("POINT", 1000), 1000u);  // never above max_body_size

  LogLines log;
  PointLists points;
  IgtlServer::Options o = options(log);
  o.on_points = std::ref(points);
  IgtlServer server(o);
  struct Case {
    std::string type;
    std::uint64_t size;
    bool closes;
  };
  const std::vector<Case> cases = {{"POINT", 256 * 1024 + 1, true},   {"STRING", 128 * 1024 + 1, true},
                                   {"STATUS", 64 * 1024 + 1, true},   {"TRANSFORM", 64 * 1024 + 1, true},
                                   {"IMAGE", k16MiB + 1, true},       {"IMAGE", 1024 * 1024, false},
                                   {"STRING", 70000, false}};
  for (const Case& c : cases) {
    const int fd = rawConnect("127.0.0.1", server.port());
    ASSERT_GE(fd, 0);
    if (c.closes) {
      ASSERT_TRUE(rawSend(fd, header(1, c.type, "Cap", c.size, {})));
      EXPECT_TRUE(rawClosedByPeer(fd, 2.0)) << c.type << " of " << c.size << " bytes was accepted";
    } else {  // under the cap: read (and skipped), and the stream stays in step
      const std::vector<unsigned char> body(c.size, 0x5a);
      const std::size_t before = points.size();
      ASSERT_TRUE(rawSend(fd, message(c.type, "Cap", body)));
      ASSERT_TRUE(rawSend(fd, message("POINT", "After", pointElement("P", "", "", 1, 2, 3))));
      EXPECT_TRUE(points.waitCount(before + 1)) << c.type << " of " << c.size << " bytes";
      EXPECT_FALSE(rawClosedByPeer(fd, 0.1));
    }
    ::close(fd);
  }
  // The largest POINT under its cap: 1927 points of 136 bytes.
  std::vector<unsigned char> body;
  for (int i = 0; i < 1927; ++i) {
    const auto e = pointElement("P" + std::to_string(i), "", "", float(i), 0, 0);
    body.insert(body.end(), e.begin(), e.end());
  }
  const std::size_t before = points.size();
  const int fd = rawConnect("127.0.0.1", server.port());
  ASSERT_TRUE(rawSend(fd, message("POINT", "Big", body)));
  ASSERT_TRUE(points.waitCount(before + 1));
  EXPECT_EQ(points.at(before).points.size(), 1927u);
  ::close(fd);
}

TEST(IgtlHostileClients, AClientStoppingMidMessageIsClosedAtTheDeadlineAnIdleOneIsNot) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.message_timeout_ms = 300;
  IgtlServer server(o);
  Client idle(server.port());  // connected, sends nothing: Slicer that only receives
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));

  const int half_header = rawConnect("127.0.0.1", server.port());
  auto h = header(1, "STATUS", "Half", 30, {});
  h.resize(20);
  ASSERT_TRUE(rawSend(half_header, h));
  const int half_body = rawConnect("127.0.0.1", server.port());
  auto m = message("POINT", "Half", pointElement("P", "", "", 1, 2, 3));
  m.resize(kIgtlHeaderSize + 50);
  ASSERT_TRUE(rawSend(half_body, m));

  const auto t0 = Clock::now();
  EXPECT_TRUE(rawClosedByPeer(half_header, 3.0)) << "a client idle inside a header pins its reader";
  EXPECT_TRUE(rawClosedByPeer(half_body, 3.0)) << "a client idle inside a body pins its reader";
  const double waited = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_GT(waited, 0.2);
  EXPECT_LT(waited, 1.5);
  EXPECT_EQ(server.stats().clients_timed_out, 2u);
  EXPECT_EQ(log.warningsWith("message_timeout_ms"), 2u) << log.allWarnings();

  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // well past the deadline
  EXPECT_EQ(server.clientCount(), 1u) << "a client idle between messages was closed";
  ASSERT_TRUE(stillServes(server, idle, "idle is fine"));
  ::close(half_header);
  ::close(half_body);
}

TEST(IgtlHostileClients, ManyClientsLeavingAtOnceAreEachJoinedOnce) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.max_clients = 40;
  IgtlServer server(o);
  for (int round = 0; round < 5; ++round) {
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < 40; ++i) clients.push_back(std::make_unique<Client>(server.port()));
    ASSERT_TRUE(waitFor([&] { return server.clientCount() == 40; })) << "round " << round;
    server.sendString("Bye", "x", IgtlStamp{});
    clients.clear();  // all at once
    ASSERT_TRUE(waitFor([&] { return server.clientCount() == 0; })) << "round " << round;
  }
  ASSERT_TRUE(waitFor([&] { return server.stats().clients_reaped == 200; }));
  EXPECT_EQ(server.stats().clients_accepted, 200u);
  EXPECT_EQ(server.stats().clients_closed, 200u);
  EXPECT_LT(procStatus("Threads"), 10);
}

TEST(IgtlHostileClients, AThreadThatCannotStartClosesOnlyThatClient) {
  LogLines log;
  IgtlServer::Options o = options(log);
  std::atomic<int> calls{0};
  // The 2nd thread (client 1's writer) and the 3rd (client 2's reader) fail as std::thread does at the limit.
  o.start_thread = [&](std::function<void()> body) {
    const int n = ++calls;
    if (n == 2 || n == 3) throw std::system_error(std::make_error_code(std::errc::resource_unavailable_try_again));
    return std::thread(std::move(body));
  };
  IgtlServer server(o);
  for (int i = 0; i < 2; ++i) {
    const int fd = rawConnect("127.0.0.1", server.port());
    ASSERT_GE(fd, 0);
    EXPECT_TRUE(rawClosedByPeer(fd, 2.0)) << "client " << i + 1 << " without its threads was kept";
    ::close(fd);
  }
  ASSERT_TRUE(waitFor([&] { return server.stats().clients_reaped == 2; }));
  EXPECT_EQ(server.stats().thread_start_failures, 2u);
  EXPECT_EQ(log.warningsWith("thread could not start"), 2u) << log.allWarnings();
  Client ok(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  expectStreams(server, ok, 7);
}

TEST(IgtlHostileClients, AcceptFailingWithEmfileBacksOffInsteadOfSpinning) {
  LogLines log;
  IgtlServer server(options(log));
  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &saved), 0);
  // Leave exactly one descriptor free, take it with a client: the server's accept() then fails with EMFILE.
  rlimit tight = saved;
  tight.rlim_cur = static_cast<rlim_t>(highestOpenFd() + 1);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &tight), 0);
  std::vector<int> fillers;
  for (int fd; (fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC)) >= 0;) fillers.push_back(fd);
  ASSERT_FALSE(fillers.empty());
  ::close(fillers.back());
  fillers.pop_back();
  const int client = rawConnect("127.0.0.1", server.port());
  const int client_errno = errno;

  const double cpu0 = processCpuSeconds();
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const double cpu = processCpuSeconds() - cpu0;
  const auto errors = server.stats().accept_errors;

  for (const int fd : fillers) ::close(fd);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &saved), 0);
  ASSERT_GE(client, 0) << std::strerror(client_errno);
  std::printf("[ EMFILE   ] 1 s of accept() failing: %.3f s CPU, %llu accept errors\n", cpu,
              static_cast<unsigned long long>(errors));
  EXPECT_LT(cpu, 0.3) << "the acceptor spins on EMFILE";
  EXPECT_GE(errors, 1u);
  EXPECT_LE(errors, 30u);
  EXPECT_GE(log.warningsWith("Too many open files"), 1u) << log.allWarnings();
  // Descriptors are back: the pending connection is served.
  EXPECT_TRUE(waitFor([&] { return server.clientCount() == 1; }, 3.0));
  ::close(client);
}

TEST(IgtlHostileClients, APointHandlerThatThrowsDoesNotEndTheProcessOrTheClient) {
  LogLines log;
  IgtlServer::Options o = options(log);
  o.on_points = [](const IgtlPointList&) { throw std::runtime_error("publisher gone"); };
  IgtlServer server(o);
  Client client(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  const auto m = message("POINT", "F", pointElement("F-1", "", "", 1, 2, 3));
  for (int i = 0; i < 2; ++i) ASSERT_TRUE(client.send(m.data(), m.size()));
  ASSERT_TRUE(waitFor([&] { return server.stats().callback_exceptions == 2; }));
  EXPECT_EQ(log.warningsWith("handler failed: publisher gone"), 2u);
  expectStreams(server, client, 3);
}
