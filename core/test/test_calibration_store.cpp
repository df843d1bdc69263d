// The write path (calibration_store.h): the rules, all-or-nothing persistence, start-up skipping, the lock, the
// audit file, backups, and concurrent writers.
#include <gtest/gtest.h>

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "surgnav/core/calibration_store.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_graph.h"

using namespace surgnav;

namespace {

class TempDir {
 public:
  TempDir() {
    char templ[] = "/tmp/surgnav_store_XXXXXX";
    path_ = ::mkdtemp(templ);
  }
  ~TempDir() { std::system(("rm -rf '" + path_ + "'").c_str()); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

SceneConfig defaultScene() { return loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/default_scene.yaml"); }

StaticEdge edge(const std::string& parent, const std::string& child, double x) {
  StaticEdge e = StaticEdge::measured(parent, child, expSO3(Vec3(0.1, -0.2, 0.3 * x)), Vec3(x, 2.0 * x, -0.5),
                                      Mat6::Identity() * 1e-8);
  e.provenance.method = "set_transform";
  e.provenance.date = "2026-12-15T00:00:00Z";
  return e;
}

/// Lines of a file (containing `part`, when given).
std::size_t lineCount(const std::string& path, const std::string& part = "") {
  std::ifstream in(path);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) n += line.find(part) != std::string::npos;
  return n;
}

std::string lastLine(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) last = line;
  return last;
}

struct Fixture {
  Fixture(const std::string& path, CalibrationStore::Saver saver = nullptr)
      : scene(defaultScene()), graph(buildFrameGraph(scene, false)), store(*graph, scene, path, std::move(saver)) {}
  WriteResult write(const StaticEdge& e, bool store_it, const std::string& service = "set_transform") {
    return store.write(WriteRequest{service, "/test_caller", e, store_it});
  }
  SceneConfig scene;
  std::unique_ptr<FrameGraph> graph;
  CalibrationStore store;
};

void expectRefused(const WriteResult& r, std::initializer_list<std::string> parts) {
  EXPECT_FALSE(r.accepted) << r.message;
  for (const std::string& p : parts) EXPECT_NE(r.message.find(p), std::string::npos) << "'" << p << "' not in: " << r.message;
}

}  // namespace

TEST(CalibrationStore, AcceptedWriteIsAppliedPersistedAnnouncedAndAudited) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  Fixture f(path);
  std::vector<StaticEdge> announced;
  f.store.setChangeCallback([&](const std::vector<StaticEdge>& edges) { announced = edges; });
  const WriteResult r = f.write(edge("pointer", "pointer_tip", 0.01), true);
  ASSERT_TRUE(r.accepted) << r.message;
  EXPECT_FALSE(r.created);  // the scene's nominal tip edge is replaced
  EXPECT_TRUE(r.persisted);
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().x(), 0.01, 1e-15);
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.find("pointer_tip"), nullptr);
  EXPECT_NEAR(file.find("pointer_tip")->translation().x(), 0.01, 1e-15);
  bool seen = false;
  for (const StaticEdge& e : announced) seen = seen || (e.child == "pointer_tip" && e.translation().x() == 0.01);
  EXPECT_TRUE(seen);
  for (const StaticEdge& e : announced) EXPECT_FALSE(e.placeholder) << e.name();  // ct's placeholder not announced
  EXPECT_TRUE(f.store.record("pointer_tip").persisted);
  const std::string audit = lastLine(path + ".audit");
  for (const char* part : {"\"caller\": \"/test_caller\"", "\"service\": \"set_transform\"", "\"result\": \"accepted\"",
                           "\"edge\": \"pointer -> pointer_tip\"", "\"old\": {", "\"new\": {"}) {
    EXPECT_NE(audit.find(part), std::string::npos) << part << " not in " << audit;
  }
}

TEST(CalibrationStore, RefusesNamesTf2Refuses) {
  TempDir dir;
  Fixture f(dir.path() + "/cal.yaml");
  expectRefused(f.write(edge("ct", "/lesion", 0.0), true), {"'/lesion'", "starts with '/'"});
  expectRefused(f.write(edge("ct", "a b", 0.0), true), {"'a b'", "white space"});
  expectRefused(f.write(edge("ct", "", 0.0), true), {"is empty"});
  EXPECT_FALSE(f.graph->hasFrame("/lesion"));
  EXPECT_FALSE(f.graph->hasFrame("a b"));
  EXPECT_EQ(lineCount(dir.path() + "/cal.yaml.audit"), 3u);  // refused writes are audited too
  EXPECT_NE(lastLine(dir.path() + "/cal.yaml.audit").find("\"result\": \"refused\""), std::string::npos);
}

TEST(CalibrationStore, RootsTrackedBodiesAndPlaceholdersKeepTheSceneStructure) {
  TempDir dir;
  Fixture f(dir.path() + "/cal.yaml");
  // The root gets no parent; a tracked body is the tracker's; a placeholder is replaced only under its parent.
  expectRefused(f.write(edge("ct", "tracker", 0.0), false), {"'tracker'", "root of the scene"});
  expectRefused(f.write(edge("ct", "pointer", 0.0), false), {"'pointer'", "tracked body"});
  expectRefused(f.write(edge("pointer", "ct", 0.0), false), {"'ct'", "second parent", "'patient_ref'", "placeholder"});
  // register_points{fixed ct, moving tracker, store} in the default scene (a loop at the next start): refused.
  expectRefused(f.write(edge("ct", "tracker", 0.0), true, "register_points"), {"root of the scene"});
  expectRefused(f.write(edge("pointer_tip", "pointer", 0.0), false), {"tracked body"});
  // pointer_tip_in_ct stays UNCALIBRATED: nothing reported valid without a registration.
  EXPECT_EQ(f.graph->edgeKind("ct"), EdgeKind::Placeholder);
  // Under its own parent the placeholder is replaced (a registration).
  ASSERT_TRUE(f.write(edge("patient_ref", "ct", 0.02), true).accepted);
  EXPECT_EQ(f.graph->edgeKind("ct"), EdgeKind::Static);
  // A loop through a new frame: ct -> lesion, then lesion -> patient_ref's ancestor ... refused by name.
  ASSERT_TRUE(f.write(edge("ct", "lesion", 0.0), true).accepted);
  expectRefused(f.write(edge("lesion", "ct", 0.0), false), {"'ct'", "second parent"});
  // A bad covariance cannot make an edge at all (StaticEdge::measured validates it), so none reaches the write path.
  Mat6 bad = Mat6::Identity() * 1e-8;
  bad(0, 0) = -1.0;
  try {
    (void)StaticEdge::measured("ct", "lesion2", Mat3::Identity(), Vec3::Zero(), bad);
    ADD_FAILURE() << "a covariance with a negative variance made an edge";
  } catch (const InvalidInputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("'ct' -> 'lesion2'"), std::string::npos) << m;
    EXPECT_NE(m.find("positive semi-definite"), std::string::npos) << m;
  }
  EXPECT_FALSE(f.graph->hasFrame("lesion2"));
}

TEST(CalibrationStore, StoredEdgeNeedsADurableParent) {
  TempDir dir;
  Fixture f(dir.path() + "/cal.yaml");
  ASSERT_TRUE(f.write(edge("ct", "plan", 0.0), false).accepted);  // lives until restart
  expectRefused(f.write(edge("plan", "target", 0.0), true), {"'plan'", "only until the node restarts", "store"});
  ASSERT_TRUE(f.write(edge("plan", "target", 0.0), false).accepted);
  ASSERT_TRUE(f.write(edge("ct", "plan", 0.1), true).accepted);  // now durable
  ASSERT_TRUE(f.write(edge("plan", "target", 0.1), true).accepted);
}

TEST(CalibrationStore, FailedSaveChangesNothing) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  bool fail = false;
  Fixture f(path, [&](const std::string& p, const CalibrationData& d) {
    if (fail) throw ConfigError("calibration file '" + p + "': write to temp file failed: No space left on device");
    return saveCalibrationFile(p, d);
  });
  int announcements = 0;
  f.store.setChangeCallback([&](const std::vector<StaticEdge>&) { ++announcements; });
  ASSERT_TRUE(f.write(edge("pointer", "pointer_tip", 0.01), true).accepted);
  const std::string before = [&] {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }();
  fail = true;
  const WriteResult r = f.write(edge("pointer", "pointer_tip", 0.05), true);
  expectRefused(r, {"NOT applied", "No space left on device", "nothing changed"});
  EXPECT_EQ(announcements, 1);
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().x(), 0.01, 1e-15);
  std::ifstream in(path);
  std::stringstream after;
  after << in.rdbuf();
  EXPECT_EQ(after.str(), before);
  EXPECT_TRUE(f.store.record("pointer_tip").persisted);
  // A real failure too: the directory of the calibration file is a regular file.
  const std::string blocker = dir.path() + "/not_a_dir";
  std::ofstream(blocker) << "x";
  Fixture g(blocker + "/cal.yaml");
  const WriteResult r2 = g.write(edge("pointer", "pointer_tip", 0.03), true);
  expectRefused(r2, {"NOT applied"});
  EXPECT_NEAR(g.graph->lookup("pointer", "pointer_tip").T_target_source.translation().z(), -0.16, 1e-15);
}

TEST(CalibrationStore, NoCalibrationFileRefusesStoreAndChangesNothing) {
  Fixture f("");
  expectRefused(f.write(edge("pointer", "pointer_tip", 0.05), true), {"no calibration file", "store: false"});
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().z(), -0.16, 1e-15);
  const WriteResult r = f.write(edge("pointer", "pointer_tip", 0.05), false);
  ASSERT_TRUE(r.accepted) << r.message;
  EXPECT_FALSE(r.persisted);
  EXPECT_FALSE(f.store.record("pointer_tip").persisted);
}

TEST(CalibrationStore, LockRefusesWritesAndIsAudited) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  Fixture f(path);
  EXPECT_FALSE(f.store.locked());
  f.store.setLocked(true, "/surgeon_console");
  expectRefused(f.write(edge("pointer", "pointer_tip", 0.05), true), {"locked"});
  expectRefused(f.write(edge("pointer", "pointer_tip", 0.05), false), {"locked"});
  EXPECT_THROW(f.store.saveNow("/x"), ConfigError);
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().z(), -0.16, 1e-15);
  f.store.setLocked(false, "/surgeon_console");
  EXPECT_TRUE(f.write(edge("pointer", "pointer_tip", 0.05), true).accepted);
  std::ifstream in(path + ".audit");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\"service\": \"lock\""), std::string::npos);
  EXPECT_NE(text.find("/surgeon_console"), std::string::npos);
  // The scene key `locked: true` starts locked.
  SceneConfig locked_scene = defaultScene();
  locked_scene.locked = true;
  auto graph = buildFrameGraph(locked_scene, false);
  CalibrationStore locked_store(*graph, locked_scene, "");
  EXPECT_TRUE(locked_store.locked());
}

TEST(CalibrationStore, StartUpSkipsEntriesThatDoNotFitAndKeepsTheFile) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  // A file written by an older build (or by hand): a good tip, a registration to a root, a bad name, an entry whose
  // parent is unknown, and an entry whose parent comes later in the file.
  CalibrationData d;
  d.entries.push_back(edge("pointer", "pointer_tip", 0.01));
  d.entries.push_back(edge("ct", "tracker", 0.0));
  d.entries.push_back(edge("nowhere", "lost", 0.0));
  d.entries.push_back(edge("plan", "target", 0.0));
  d.entries.push_back(edge("ct", "plan", 0.0));
  d.entries.push_back(edge("pointer", "ct", 0.0));  // a placeholder under another parent
  saveCalibrationFile(path, d);
  std::ifstream in0(path);
  const std::string before((std::istreambuf_iterator<char>(in0)), std::istreambuf_iterator<char>());
  Fixture f(path);
  const std::vector<std::string> log = f.store.load();
  const std::vector<SkippedEntry> skipped = f.store.skipped();
  ASSERT_EQ(skipped.size(), 3u);
  EXPECT_EQ(skipped[0].edge.child, "tracker");
  EXPECT_NE(skipped[0].reason.find("root of the scene"), std::string::npos) << skipped[0].reason;
  EXPECT_EQ(skipped[1].edge.child, "lost");
  EXPECT_NE(skipped[1].reason.find("unknown parent frame 'nowhere'"), std::string::npos) << skipped[1].reason;
  EXPECT_EQ(skipped[2].edge.child, "ct");
  EXPECT_NE(skipped[2].reason.find("second parent"), std::string::npos) << skipped[2].reason;
  // The fitting entries are applied (target after its parent plan, though it comes first in the file).
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().x(), 0.01, 1e-15);
  EXPECT_EQ(f.graph->parentOf("target"), "plan");
  EXPECT_EQ(f.graph->edgeKind("ct"), EdgeKind::Placeholder);
  EXPECT_EQ(f.graph->parentOf("tracker"), "");
  std::ifstream in1(path);
  const std::string after((std::istreambuf_iterator<char>(in1)), std::istreambuf_iterator<char>());
  EXPECT_EQ(after, before);  // the file is kept as it is
  std::size_t skipped_lines = 0;
  for (const std::string& l : log) skipped_lines += l.rfind("SKIPPED", 0) == 0;
  EXPECT_EQ(skipped_lines, 3u);
  // A later write of a skipped child replaces it in the file.
  ASSERT_TRUE(f.write(edge("patient_ref", "ct", 0.02), true).accepted);
  EXPECT_EQ(f.store.skipped().size(), 2u);
  EXPECT_EQ(loadCalibrationFile(path).find("ct")->parent, "patient_ref");
}

TEST(CalibrationStore, EveryAcceptedStoredWriteSurvivesARestart) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  {
    Fixture f(path);
    ASSERT_TRUE(f.write(edge("patient_ref", "ct", 0.02), true, "register_points").accepted);
    ASSERT_TRUE(f.write(edge("ct", "lesion", 0.03), true).accepted);
    ASSERT_TRUE(f.write(edge("pointer", "pointer_tip", 0.04), true, "calibrate_pivot").accepted);
    ASSERT_TRUE(f.write(edge("ct", "scratch", 0.05), false).accepted);  // not stored: gone after a restart
  }
  Fixture f(path);
  f.store.load();
  EXPECT_TRUE(f.store.skipped().empty());
  EXPECT_EQ(f.graph->edgeKind("ct"), EdgeKind::Static);
  EXPECT_NEAR(f.graph->lookup("ct", "lesion").T_target_source.translation().x(), 0.03, 1e-15);
  EXPECT_NEAR(f.graph->lookup("pointer", "pointer_tip").T_target_source.translation().x(), 0.04, 1e-15);
  EXPECT_FALSE(f.graph->hasFrame("scratch"));
}

TEST(CalibrationStore, FiveGoodBackupsAreKept) {
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  Fixture f(path);
  for (int k = 1; k <= 8; ++k) ASSERT_TRUE(f.write(edge("pointer", "pointer_tip", 0.001 * k), true).accepted);
  for (int k = 1; k <= kCalibrationBackups; ++k) {
    const CalibrationData b = loadCalibrationFile(calibrationBackupPath(path, k));
    EXPECT_NEAR(b.find("pointer_tip")->translation().x(), 0.001 * (8 - k), 1e-15) << "backup " << k;
  }
  struct stat st;
  EXPECT_NE(::stat(calibrationBackupPath(path, kCalibrationBackups + 1).c_str(), &st), 0);
}

TEST(CalibrationStore, ConcurrentWritersLeaveGraphFileAndAnnouncementInAgreement) {
  // Two clients, 500 stored writes each on the same child: afterwards the graph, the file and the last
  // announcement (what /tf_static carries) hold the same value, and no write was refused as a "second parent".
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  Fixture f(path);
  std::mutex m;
  StaticEdge last_announced;
  f.store.setChangeCallback([&](const std::vector<StaticEdge>& edges) {
    std::lock_guard<std::mutex> lock(m);
    for (const StaticEdge& e : edges)
      if (e.child == "lesion") last_announced = e;
  });
  std::atomic<int> refused{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 2; ++c) {
    clients.emplace_back([&, c] {
      for (int k = 0; k < 500; ++k) {
        const WriteResult r = f.write(edge("ct", "lesion", 1e-3 * (1000 * c + k)), true);
        if (!r.accepted) ++refused;
      }
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(refused.load(), 0);
  const double graph_x = f.graph->lookup("ct", "lesion").T_target_source.translation().x();
  EXPECT_NEAR(loadCalibrationFile(path).find("lesion")->translation().x(), graph_x, 0.0);
  EXPECT_NEAR(last_announced.translation().x(), graph_x, 0.0);
  EXPECT_EQ(lineCount(path + ".audit", "\"result\": \"accepted\""), 1000u);
  EXPECT_EQ(lineCount(path + ".audit", "\"result\": \"intent\""), 1000u);  // each written before its change
}

TEST(CalibrationStore, AWriteThatCannotBeAuditedIsNotMade) {
  // A full disk or a read-only audit: here the audit path is a directory, so no line can be appended.
  TempDir dir;
  const std::string path = dir.path() + "/cal.yaml";
  Fixture f(path);
  ASSERT_TRUE(f.write(edge("ct", "lesion", 0.01), true).accepted);
  ASSERT_EQ(std::remove((path + ".audit").c_str()), 0);
  ASSERT_EQ(mkdir((path + ".audit").c_str(), 0755), 0);
  for (bool store : {true, false}) {
    const WriteResult r = f.write(edge("ct", "lesion", 0.02), store);
    EXPECT_FALSE(r.accepted);
    EXPECT_NE(r.message.find("audit line could not be written"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("nothing changed"), std::string::npos) << r.message;
  }
  EXPECT_NEAR(f.graph->lookup("ct", "lesion").T_target_source.translation().x(), 0.01, 0.0);  // not applied
  EXPECT_NEAR(loadCalibrationFile(path).find("lesion")->translation().x(), 0.01, 0.0);      // not saved
  EXPECT_GE(f.store.auditErrors(), 2u);
}
