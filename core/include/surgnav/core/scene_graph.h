// The frame graph a scene describes (the scene -> graph builder): every frame, the tracked edges with their time
// rules and fixed error model, the static edges and the placeholders. Stored calibrations are applied on top by
// calibration_store.h, kinematic chains by kinematic_edges.h.
#pragma once

#include <memory>

#include "surgnav/core/frame_graph.h"
#include "surgnav/core/scene_config.h"

namespace surgnav {

/// The graph settings of a scene. external_clock: the graph clock follows setCurrentTime only (the node).
FrameGraphConfig frameGraphConfig(const SceneConfig& scene, bool external_clock);

/// The tracked edge of a body: the scene's time rules, max_age, bound_sigmas and (fixed model) covariance.
TrackedEdgeConfig trackedEdgeConfig(const SceneConfig& scene, const TrackedBodyConfig& body);

/// Builds the graph of a validated scene. Throws what FrameGraph throws (never for a validated scene). `chains`
/// (optional) receives the joint-reading buffers of the scene's kinematic chains, in scene order: the node feeds
/// them JointState messages.
std::unique_ptr<FrameGraph> buildFrameGraph(const SceneConfig& scene, bool external_clock = true,
                                            std::vector<std::shared_ptr<KinematicChainEdges>>* chains = nullptr);

/// The time rules of a buffered edge (tracked body, kinematic chain): the scene's interpolation rules with the
/// edge's own max_age.
BufferRules bufferRules(const SceneConfig& scene, double max_age);

}  // namespace surgnav
