// libFuzzer target: the scene parser (core/include/surgnav/core/scene_config.h) on arbitrary text.
//
// Invariants (a violation aborts: a finding):
// - parseSceneConfig(text, "fuzz") returns or throws a surgnav::Error (ConfigError for a bad scene); nothing
//   else escapes, nothing crashes, hangs or leaks (ASan/UBSan/LSan, -timeout);
// - an accepted scene is internally consistent: every frame's parent comes before it (tree order), every tracked
//   body and static edge has its frame, validateSceneConfig accepts it again and gives the same frames, and the
//   documented "never throws for a validated scene" of buildFrameGraph and TrackedBody holds;
// - every watch of an accepted scene can be looked up in that graph without an exception, and a lookup that is
//   valid has finite numbers.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>

#include "fuzz_common.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/scene_graph.h"
#include "surgnav/core/tracked_body.h"

using namespace surgnav;
using surgnav::fuzz::finding;

namespace {

bool finiteResult(const LookupResult& r) {
  const UncertainTransform& T = r.T_target_source;
  return T.rotation().allFinite() && T.translation().allFinite() && T.covariance().allFinite() &&
         r.point.point.position.allFinite() && r.point.point.covariance.allFinite() &&
         std::isfinite(r.point.position.rms) && std::isfinite(r.point.position.bound) &&
         std::isfinite(r.point.position.worst_case) && std::isfinite(r.point.orientation.rms) &&
         std::isfinite(r.point.orientation.bound) && std::isfinite(r.point.orientation.worst_case);
}

void checkAccepted(const SceneConfig& scene) {
  std::set<std::string> seen;
  for (const FrameConfig& f : scene.frames) {
    if (f.name.empty()) finding("accepted scene has a frame with an empty name");
    if (seen.count(f.name)) finding("accepted scene lists frame '%s' twice", f.name.c_str());
    if (!f.parent.empty() && !seen.count(f.parent))
      finding("accepted scene: frame '%s' comes before its parent '%s'", f.name.c_str(), f.parent.c_str());
    if ((f.kind == FrameConfig::Kind::Root) != f.parent.empty())
      finding("accepted scene: frame '%s' kind and parent disagree", f.name.c_str());
    seen.insert(f.name);
  }
  for (const TrackedBodyConfig& b : scene.tracked_bodies) {
    const FrameConfig* f = scene.findFrame(b.frame);
    if (!f || f->kind != FrameConfig::Kind::Tracked || f->parent != b.parent)
      finding("accepted scene: tracked body '%s' is not a tracked frame of parent '%s'", b.frame.c_str(),
              b.parent.c_str());
    if (!(b.max_age > 0.0) || !std::isfinite(b.unit_scale) || !(b.unit_scale > 0.0) || !(b.max_distance > 0.0))
      finding("accepted scene: tracked body '%s' has max_age %g, unit_scale %g, max_distance %g", b.frame.c_str(),
              b.max_age, b.unit_scale, b.max_distance);
    if (!b.error_model.covariance.allFinite()) finding("accepted scene: body '%s' covariance not finite", b.frame.c_str());
  }
  for (const StaticEdge& e : scene.static_edges) {
    const FrameConfig* f = scene.findFrame(e.child);
    if (!f || f->kind != FrameConfig::Kind::Static || f->parent != e.parent)
      finding("accepted scene: static edge %s is not a static frame", e.name().c_str());
    if (!e.rotation.allFinite() || !e.translation.allFinite() || !e.covariance.allFinite() ||
        (e.bounds && !e.bounds->allFinite()))
      finding("accepted scene: static edge %s has non-finite numbers", e.name().c_str());
  }
  for (const WatchConfig& w : scene.watches) {
    if (!scene.findFrame(w.target) || !scene.findFrame(w.source))
      finding("accepted scene: watch '%s' names an unknown frame", w.name.c_str());
    if (!(w.confidence > 0.0 && w.confidence < 1.0) || !w.point.allFinite())
      finding("accepted scene: watch '%s' confidence %g or point not finite", w.name.c_str(), w.confidence);
  }

  SceneConfig again = scene;
  fuzz::acceptedOrRefused<fuzz::Never>("validateSceneConfig of an accepted scene", [&] { validateSceneConfig(again); });
  if (again.frames.size() != scene.frames.size())
    finding("validateSceneConfig of an accepted scene changed the frame count %zu -> %zu", scene.frames.size(),
            again.frames.size());
  fuzz::acceptedOrRefused<fuzz::Never>("describeScene", [&] { (void)describeScene(scene); });

  std::unique_ptr<FrameGraph> graph;
  fuzz::acceptedOrRefused<fuzz::Never>("buildFrameGraph of an accepted scene",
                                       [&] { graph = buildFrameGraph(scene, true); });
  for (const TrackedBodyConfig& b : scene.tracked_bodies) {
    fuzz::acceptedOrRefused<fuzz::Never>("TrackedBody of an accepted scene", [&] {
      TrackedBody body(b);
      (void)body.modelCovariance(Mat3::Identity());
    });
  }
  for (const WatchConfig& w : scene.watches) {
    const LookupResult r = graph->tryLookup(w.target, w.source, 0.0, w.point, w.confidence);
    if (r.ok() && !finiteResult(r)) finding("watch '%s': a valid lookup with non-finite numbers", w.name.c_str());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  SceneConfig scene;
  if (fuzz::acceptedOrRefused("parseSceneConfig", [&] { scene = parseSceneConfig(text, "fuzz"); })) {
    checkAccepted(scene);
  }
  return 0;
}
