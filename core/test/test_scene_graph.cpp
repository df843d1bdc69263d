// The scene -> graph builder (scene_graph.h): the graph has the scene's frames, edges and rules.
#include <gtest/gtest.h>

#include "surgnav/core/scene_graph.h"

using namespace surgnav;

TEST(SceneGraph, DefaultSceneBuildsItsTree) {
  const SceneConfig scene = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/default_scene.yaml");
  const auto graph = buildFrameGraph(scene, true);
  EXPECT_TRUE(graph->config().external_clock);
  EXPECT_DOUBLE_EQ(graph->config().bound_sigmas, scene.bound_sigmas);
  for (const FrameConfig& f : scene.frames) {
    ASSERT_TRUE(graph->hasFrame(f.name)) << f.name;
    EXPECT_EQ(graph->parentOf(f.name), f.parent) << f.name;
  }
  EXPECT_EQ(graph->edgeKind("pointer"), EdgeKind::Tracked);
  EXPECT_EQ(graph->edgeKind("ct"), EdgeKind::Placeholder);
  EXPECT_EQ(graph->edgeKind("pointer_tip"), EdgeKind::Static);
  EXPECT_EQ(graph->edgeKind("tracker"), EdgeKind::None);
  for (const TrackedEdgeInfo& e : graph->trackedEdges()) {
    const TrackedBodyConfig* b = scene.findTrackedBody(e.child);
    ASSERT_NE(b, nullptr);
    EXPECT_DOUBLE_EQ(e.config.rules.max_age, b->max_age);
    EXPECT_DOUBLE_EQ(e.config.rules.max_interpolation_gap, scene.interpolation.max_gap);
    EXPECT_DOUBLE_EQ(e.config.max_rotation_warning, scene.interpolation.max_rotation_warning);
  }
  const LookupResult tip = graph->lookup("pointer", "pointer_tip");
  EXPECT_NEAR(tip.T_target_source.translation().z(), -0.16, 1e-15);
  // A chain through a placeholder is UNCALIBRATED whatever its data (no sample has arrived yet either).
  EXPECT_EQ(graph->tryLookup("tracker", "ct").status, LookupStatus::Uncalibrated);
  EXPECT_EQ(graph->tryLookup("tracker", "pointer").status, LookupStatus::NoData);
}
