// Live consistency checks (consistency_check.h) on a frame graph: armed by a captured relation, consistent under
// noise, failing on a bump, guarding watches; relations persisted through the write path.
#include <gtest/gtest.h>

#include <random>

#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency_check.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_graph.h"

using namespace surgnav;

namespace {

const char* kScene = R"(
frames: [tracker]
tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /a, max_age: 1.0,
     error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
  - {frame: patient_ref2, parent: tracker, topic: /b, max_age: 1.0,
     error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}}
watches:
  - {name: guarded, target: patient_ref, source: patient_ref2}
  - {name: free, target: tracker, source: patient_ref}
consistency_checks:
  - {name: second_reference, frame_a: patient_ref, frame_b: patient_ref2, confidence: 0.99, guards: [guarded]}
)";

const Vec3 kT2(0.12, 0.03, 0.01);

}  // namespace

TEST(ConsistencyCheck, ArmedByACaptureConsistentUntilABump) {
  const SceneConfig scene = parseSceneConfig(kScene, "scene");
  auto graph = buildFrameGraph(scene, false);
  ConsistencyMonitor m(scene.consistency_checks);
  ASSERT_EQ(m.size(), 1u);
  graph->addTrackedSample("patient_ref", 1.0, Mat3::Identity(), Vec3(0, 0, -1.3));
  graph->addTrackedSample("patient_ref2", 1.0, Mat3::Identity(), Vec3(0, 0, -1.3) + kT2);
  m.evaluate(0, *graph);
  EXPECT_EQ(m.state(0).status, "NOT_CAPTURED");
  EXPECT_TRUE(m.state(0).consistent);  // an unarmed check never fails
  EXPECT_EQ(m.failingGuard("guarded"), nullptr);

  const StaticEdge expected =
      StaticEdge::measured("patient_ref", "patient_ref2", Mat3::Identity(), kT2, Mat6::Identity() * 1e-8);
  m.setExpected("second_reference", expected);
  EXPECT_FALSE(m.evaluate(0, *graph));
  EXPECT_EQ(m.state(0).status, "OK");
  EXPECT_NEAR(m.state(0).discrepancy.d2, 0.0, 1e-9);

  // The second reference is bumped by 3 mm: inconsistent, the guarded watch is named, the other is not.
  graph->addTrackedSample("patient_ref2", 1.1, Mat3::Identity(), Vec3(0.003, 0, -1.3) + kT2);
  graph->addTrackedSample("patient_ref", 1.1, Mat3::Identity(), Vec3(0, 0, -1.3));
  EXPECT_TRUE(m.evaluate(0, *graph));
  EXPECT_EQ(m.state(0).status, "INCONSISTENT");
  EXPECT_NEAR(m.state(0).discrepancy.translation_error, 0.003, 1e-12);
  ASSERT_NE(m.failingGuard("guarded"), nullptr);
  EXPECT_EQ(m.failingGuard("free"), nullptr);
  EXPECT_NE(m.state(0).message.find("3 mm"), std::string::npos) << m.state(0).message;
  // Back in place: consistent again.
  graph->addTrackedSample("patient_ref2", 1.2, Mat3::Identity(), Vec3(0, 0, -1.3) + kT2);
  graph->addTrackedSample("patient_ref", 1.2, Mat3::Identity(), Vec3(0, 0, -1.3));
  EXPECT_TRUE(m.evaluate(0, *graph));
  EXPECT_EQ(m.failingGuard("guarded"), nullptr);
  // A lost reference: the check cannot be judged (not a failure), its status says why.
  graph->markMissing("patient_ref2", 1.3);
  m.evaluate(0, *graph);
  EXPECT_FALSE(m.state(0).valid);
  EXPECT_TRUE(m.state(0).consistent);
  EXPECT_EQ(m.state(0).status, "MISSING");
}

TEST(ConsistencyCheck, FalseAlarmRateUnderTheModelsNoiseMatchesTheConfidence) {
  // Noise drawn from the bodies' own error models: the fraction of failing evaluations is about 1 - confidence.
  const SceneConfig scene = parseSceneConfig(kScene, "scene");
  auto graph = buildFrameGraph(scene, false);
  ConsistencyMonitor m(scene.consistency_checks);
  // An exact expectation: C = C_live alone.
  const StaticEdge expected = StaticEdge::measured("patient_ref", "patient_ref2", Mat3::Identity(), kT2, Mat6::Zero());
  m.setExpected("second_reference", expected);
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  auto noisy = [&](const Vec3& t) {
    const Vec3 dt(2e-4 * g(rng), 2e-4 * g(rng), 2e-4 * g(rng)), dth(1e-3 * g(rng), 1e-3 * g(rng), 1e-3 * g(rng));
    return std::make_pair(Mat3(expSO3(dth)), Vec3(t + dt));  // concrete types: no dangling Eigen expressions
  };
  int fails = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const double stamp = 2.0 + 1e-3 * k;
    const auto [R1, t1] = noisy(Vec3(0, 0, -1.3));
    const auto [R2, t2] = noisy(Vec3(0, 0, -1.3) + kT2);
    graph->addTrackedSample("patient_ref", stamp, R1, t1);
    graph->addTrackedSample("patient_ref2", stamp, R2, t2);
    m.evaluate(0, *graph);
    fails += !m.state(0).consistent;
  }
  const double rate = static_cast<double>(fails) / n;
  std::printf("[ CONSIST] false alarms %.4f (expected 0.01 at confidence 0.99)\n", rate);
  // The live relation's first-order covariance is exact for this linear-ish case to within a few percent.
  EXPECT_NEAR(rate, 0.01, 0.004);
}

TEST(ConsistencyCheck, RelationsArePersistedAndReloaded) {
  char templ[] = "/tmp/surgnav_relation_XXXXXX";
  const std::string dir = ::mkdtemp(templ);
  const std::string path = dir + "/cal.yaml";
  const SceneConfig scene = parseSceneConfig(kScene, "scene");
  StoredRelation r;
  r.name = "second_reference";
  r.relation = StaticEdge::measured("patient_ref", "patient_ref2", Mat3::Identity(), kT2, Mat6::Identity() * 2e-8);
  r.relation.provenance.method = "capture_relation";
  {
    auto graph = buildFrameGraph(scene, false);
    CalibrationStore store(*graph, scene, path);
    EXPECT_FALSE(store.writeRelation("/x", r, {"other"}).accepted);  // not a check of the scene
    const WriteResult w = store.writeRelation("/x", r, {"second_reference"});
    ASSERT_TRUE(w.accepted) << w.message;
    store.setLocked(true, "/x");
    EXPECT_NE(store.writeRelation("/x", r, {"second_reference"}).message.find("locked"), std::string::npos);
  }
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.findRelation("second_reference"), nullptr);
  EXPECT_LT((file.findRelation("second_reference")->relation.translation() - kT2).norm(), 1e-15);
  EXPECT_NEAR(file.findRelation("second_reference")->relation.covariance()(3, 3), 2e-8, 1e-20);
  auto graph = buildFrameGraph(scene, false);
  CalibrationStore store(*graph, scene, path);
  store.load();
  ASSERT_EQ(store.relations().size(), 1u);
  EXPECT_EQ(store.relations()[0].relation.child, "patient_ref2");
  std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(ConsistencyCheck, SceneRefusesBadChecks) {
  auto refused = [](const std::string& extra, const std::string& needle) {
    const std::string yaml = std::string(kScene).substr(0, std::string(kScene).find("consistency_checks:")) + extra;
    try {
      parseSceneConfig(yaml, "scene");
      ADD_FAILURE() << "accepted: " << extra;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  refused("consistency_checks:\n  - {name: c, frame_a: patient_ref, frame_b: nowhere}\n", "nowhere");
  refused("consistency_checks:\n  - {name: c, frame_a: patient_ref, frame_b: patient_ref2, guards: [nope]}\n", "nope");
  refused("consistency_checks:\n  - {name: c, frame_a: patient_ref, frame_b: patient_ref2, confidence: 1.5}\n",
          "confidence");
  refused("consistency_checks:\n  - {name: c, frame_a: patient_ref, frame_b: patient_ref}\n", "both");
}
