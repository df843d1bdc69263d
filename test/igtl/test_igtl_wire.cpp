// The wire format as the server reads it (igtl_wire.h): POINT text fields that fill their field without a
// NUL (the library over-reads them), UTF-8 and invalid bytes in names, the header decoder, and cutting a
// status text to what a STRING holds.
#include <gtest/gtest.h>

#include <cmath>

#include "igtl_test_sinks.h"
#include "igtl_test_sockets.h"
#include "surgnav/igtl/igtl_server.h"
#include "surgnav/igtl/igtl_wire.h"

using namespace surgnav;
using namespace igtl_test;

namespace {

const std::string kReplacement = "\xEF\xBF\xBD";

IgtlServer::Options options(LogLines& log, PointLists& points) {
  IgtlServer::Options o;
  o.port = 0;
  o.log = std::ref(log);
  o.on_points = std::ref(points);
  return o;
}

IgtlHeader v1Header(const std::string& device = "F") {
  IgtlHeader h;
  h.version = 1;
  h.type = "POINT";
  h.device_name = device;
  return h;
}

std::vector<unsigned char> concat(const std::vector<std::vector<unsigned char>>& parts) {
  std::vector<unsigned char> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

}  // namespace

TEST(IgtlWire, PointFieldsThatFillTheirFieldAreReadWithinIt) {
  const std::string name(64, 'A'), group(32, 'G'), owner(20, 'O');
  const auto body = concat({pointElement(name, group, owner, 1.5f, -2.0f, 300.0f, 4.0f),
                            pointElement("B", "Fiducial", "", 0, 0, 0)});
  // On the heap, exactly the body's size: an over-read past the last element is a heap overflow (ASan,
  // valgrind), and within the body it shows up as a longer name.
  IgtlPointList list;
  std::string error;
  std::vector<std::string> warnings;
  ASSERT_TRUE(parseIgtlPointBody(v1Header(), body.data(), body.size(), list, error, warnings)) << error;
  ASSERT_EQ(list.points.size(), 2u);
  EXPECT_EQ(list.points[0].name, name);
  EXPECT_EQ(list.points[0].group, group);
  EXPECT_EQ(list.points[0].owner, owner);
  EXPECT_NEAR(list.points[0].position[0], 0.0015, 1e-12);
  EXPECT_NEAR(list.points[0].position[2], 0.3, 1e-9);
  EXPECT_NEAR(list.points[0].radius, 0.004, 1e-12);
  EXPECT_EQ(list.points[1].name, "B");
  EXPECT_EQ(list.points[1].group, "Fiducial");
  EXPECT_TRUE(warnings.empty());

  // The same through the server, the last element's owner at the very end of the message.
  LogLines log;
  PointLists points;
  IgtlServer server(options(log, points));
  Client client(server.port());
  const auto m = message("POINT", "Full", concat({pointElement("B", "", "", 0, 0, 0),
                                                  pointElement(name, group, owner, 1, 2, 3)}));
  ASSERT_TRUE(client.send(m.data(), m.size()));
  ASSERT_TRUE(points.waitCount(1));
  const IgtlPointList l = points.at(0);
  ASSERT_EQ(l.points.size(), 2u);
  EXPECT_EQ(l.points[1].name, name) << "a 64-byte name without NUL was read past its field";
  EXPECT_EQ(l.points[1].group, group);
  EXPECT_EQ(l.points[1].owner, owner);
}

TEST(IgtlWire, Utf8NamesAreAcceptedAndTheClientStays) {
  LogLines log;
  PointLists points;
  IgtlServer server(options(log, points));
  Client client(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  const std::string node = "Fiducials-\xC3\x9C";  // "Fiducials-Ü": a Slicer node name in UTF-8
  const std::string label = "F\xC3\xA9mur-1";     // "Fémur-1"
  const auto m = message("POINT", node, pointElement(label, "Fiducial", "", 1, 2, 3));
  ASSERT_TRUE(client.send(m.data(), m.size()));
  ASSERT_TRUE(points.waitCount(1)) << log.allWarnings();
  EXPECT_EQ(points.at(0).device_name, node);
  EXPECT_EQ(points.at(0).points.at(0).name, label);
  EXPECT_EQ(server.stats().clients_malformed, 0u);
  EXPECT_EQ(server.clientCount(), 1u) << "a UTF-8 node name disconnected the client";
  EXPECT_EQ(log.warnings.size(), 0u) << log.allWarnings();
}

TEST(IgtlWire, InvalidBytesInNamesAreReplacedWithAWarningAndTheClientStays) {
  LogLines log;
  PointLists points;
  IgtlServer server(options(log, points));
  Client client(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  // A 20-byte device name cut inside a 2-byte character, and a label with a stray 0xFF and a control byte.
  const std::string device = std::string(19, 'D') + "\xC3";
  const auto m = message("POINT", device, pointElement("F\xFF-\x01", "", "", 1, 2, 3));
  ASSERT_TRUE(client.send(m.data(), m.size()));
  ASSERT_TRUE(points.waitCount(1));
  EXPECT_EQ(points.at(0).device_name, std::string(19, 'D') + kReplacement);
  EXPECT_EQ(points.at(0).points.at(0).name, "F" + kReplacement + "-" + kReplacement);
  EXPECT_EQ(log.warningsWith("replaced by U+FFFD"), 2u) << log.allWarnings();
  EXPECT_EQ(server.clientCount(), 1u);
  ASSERT_TRUE(stillServes(server, client, "still here"));
}

TEST(IgtlWire, NonFinitePositionsSkipTheListNotTheClient) {
  LogLines log;
  PointLists points;
  IgtlServer server(options(log, points));
  Client client(server.port());
  const auto bad = message("POINT", "F", pointElement("F-1", "", "", std::nanf(""), 0, 0));
  const auto good = message("POINT", "F", pointElement("F-2", "", "", 1, 0, 0));
  ASSERT_TRUE(client.send(bad.data(), bad.size()));
  ASSERT_TRUE(client.send(good.data(), good.size()));
  ASSERT_TRUE(points.waitCount(1));
  EXPECT_EQ(points.at(0).points.at(0).name, "F-2");
  EXPECT_EQ(log.warningsWith("non-finite position"), 1u) << log.allWarnings();
}

TEST(IgtlWire, SanitizeKeepsValidUtf8AndReplacesEverythingElse) {
  bool replaced = true;
  EXPECT_EQ(sanitizeIgtlText("Ct \xC3\xBC \xE2\x82\xAC \xF0\x9F\x98\x80", replaced), "Ct \xC3\xBC \xE2\x82\xAC \xF0\x9F\x98\x80");
  EXPECT_FALSE(replaced);
  EXPECT_EQ(sanitizeIgtlText("\xC0\xAF", replaced), kReplacement + kReplacement);  // overlong '/'
  EXPECT_TRUE(replaced);
  EXPECT_EQ(sanitizeIgtlText("\xED\xA0\x80", replaced), kReplacement + kReplacement + kReplacement);  // surrogate
  EXPECT_EQ(sanitizeIgtlText("\xF4\x90\x80\x80", replaced).size(), 4 * kReplacement.size());  // > U+10FFFF
  EXPECT_EQ(sanitizeIgtlText("a\tb\x7F", replaced), "a" + kReplacement + "b" + kReplacement);
  EXPECT_EQ(sanitizeIgtlText("\xE2\x82", replaced), kReplacement + kReplacement);  // cut short
}

TEST(IgtlWire, HeaderDecodesAsTheLibraryEncodes) {
  const std::vector<unsigned char> body = {1, 2, 3};
  auto raw = header(2, "POINT", std::string(20, 'N'), 123456789012ull, body);
  IgtlHeader h = parseIgtlHeader(raw.data());
  EXPECT_EQ(h.version, 2);
  EXPECT_EQ(h.type, "POINT");
  EXPECT_EQ(h.device_name, std::string(20, 'N'));  // 20 bytes without NUL: the field's end, not further
  EXPECT_EQ(h.body_size, 123456789012ull);
  EXPECT_EQ(h.crc, crc64(const_cast<unsigned char*>(body.data()), body.size(), crc64(nullptr, 0, 0ULL)));
}

TEST(IgtlWire, LongTextIsCutAtACharacterBoundaryToFitAString) {
  std::string text;
  for (int i = 0; i < 40000; ++i) text += "\xC3\xA9";  // 80 000 bytes of 'é'
  bool truncated = false;
  const std::string cut = truncateIgtlText(text, kIgtlMaxStringBytes, "... [truncated]", truncated);
  EXPECT_TRUE(truncated);
  EXPECT_LE(cut.size(), kIgtlMaxStringBytes);
  EXPECT_GT(cut.size(), kIgtlMaxStringBytes - 20);
  EXPECT_EQ(cut.substr(cut.size() - 15), "... [truncated]");
  bool replaced = true;
  EXPECT_EQ(sanitizeIgtlText(cut, replaced), cut);
  EXPECT_FALSE(replaced) << "cut inside a character";
  EXPECT_EQ(truncateIgtlText("short", 10, "...", truncated), "short");
  EXPECT_FALSE(truncated);

  // What the bridge sends: the cut text goes out as one STRING (UTF-8), the longer one is refused by name.
  LogLines log;
  PointLists points;
  IgtlServer server(options(log, points));
  Client client(server.port());
  ASSERT_TRUE(waitFor([&] { return server.clientCount() == 1; }));
  EXPECT_THROW(server.sendString("LongError", text, IgtlStamp{}), std::invalid_argument);
  server.sendString("LongError", cut, IgtlStamp{});
  const auto m = client.receive();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->text, cut);
}
