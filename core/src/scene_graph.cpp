#include "surgnav/core/scene_graph.h"

namespace surgnav {

FrameGraphConfig frameGraphConfig(const SceneConfig& scene, bool external_clock) {
  FrameGraphConfig c;
  c.external_clock = external_clock;
  c.time_jump_tolerance = scene.interpolation.time_jump_tolerance;
  c.future_tolerance = scene.interpolation.future_tolerance;
  c.bound_sigmas = scene.bound_sigmas;
  return c;
}

BufferRules bufferRules(const SceneConfig& scene, double max_age) {
  BufferRules r;
  r.max_age = max_age;
  r.buffer_duration = scene.interpolation.buffer_duration;
  r.max_interpolation_gap = scene.interpolation.max_gap;
  r.extrapolation_tolerance = scene.interpolation.extrapolation_tolerance;
  return r;
}

TrackedEdgeConfig trackedEdgeConfig(const SceneConfig& scene, const TrackedBodyConfig& body) {
  TrackedEdgeConfig edge;
  edge.rules = bufferRules(scene, body.max_age);
  edge.max_rotation_warning = scene.interpolation.max_rotation_warning;
  edge.bound_sigmas = scene.bound_sigmas;
  if (body.error_model.type == BodyErrorModelType::Fixed) {
    edge.default_covariance = body.error_model.covariance;
    edge.bounds = body.error_model.bounds;
  }
  return edge;
}


std::unique_ptr<FrameGraph> buildFrameGraph(const SceneConfig& scene, bool external_clock,
                                            std::vector<std::shared_ptr<KinematicChainEdges>>* chains) {
  auto graph = std::make_unique<FrameGraph>(frameGraphConfig(scene, external_clock));
  for (const FrameConfig& frame : scene.frames) graph->addFrame(frame.name);
  for (const TrackedBodyConfig& body : scene.tracked_bodies) {
    graph->setTracked(body.parent, body.frame, trackedEdgeConfig(scene, body));
  }
  // Static edges in tree order (scene.frames), so every parent exists before its children.
  for (const FrameConfig& frame : scene.frames) {
    if (frame.kind != FrameConfig::Kind::Static) continue;
    graph->addStatic(*scene.findStaticEdge(frame.name));
  }
  for (const KinematicChainConfig& c : scene.kinematic_chains) {
    auto edges = std::make_shared<KinematicChainEdges>(c, bufferRules(scene, c.max_age));
    edges->attach(*graph);
    if (chains) chains->push_back(edges);
  }
  return graph;
}

}  // namespace surgnav
