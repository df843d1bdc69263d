// Scene structure and value checks (scene_validation.h).
#include "scene_validation.h"

#include "surgnav/core/format.h"
#include "surgnav/core/tree_rules.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/core/yaml_reader.h"

namespace surgnav {

namespace {

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + items[i];
  return out;
}



/// The frame forest: one parent per child, known parents, no loops; rebuilds s.frames in tree order and returns
/// the set of known frames.
// The checks build on each other (every edge, then parents known, declared parents agreeing, loops, tree order)
// over the same maps, so they stay in one function, in that order.
std::set<std::string> checkTree(SceneConfig& s, const std::vector<DeclaredFrame>& declared, const YamlReader& in) {
  struct Edge {
    std::string parent;
    std::string entry;
    FrameConfig::Kind kind;
  };
  std::map<std::string, Edge> edge_of;
  std::vector<std::string> order;  // declaration order of all frames
  std::set<std::string> known;
  auto addKnown = [&](const std::string& f) {
    if (known.insert(f).second) order.push_back(f);
  };
  auto checkName = [&](const std::string& entry, const std::string& name, const char* what) {
    const std::string problem = frameNameProblem(name);
    if (!problem.empty()) in.fail(entry, std::string("invalid ") + what + " name '" + name + "': " + problem);
  };
  std::map<std::string, std::string> declared_entry;
  for (const auto& d : declared) {
    checkName(d.entry, d.name, "frame");
    if (declared_entry.count(d.name)) in.fail(d.entry, "duplicate frame '" + d.name + "'");
    declared_entry[d.name] = d.entry;
    addKnown(d.name);
  }
  auto addEdge = [&](const std::string& parent, const std::string& child, const std::string& entry,
                     FrameConfig::Kind kind) {
    checkName(entry, child, "frame");
    checkName(entry, parent, "parent frame");
    auto it = edge_of.find(child);
    try {
      // A second edge to the same child is a duplicate even under the same parent.
      checkTreeEdge(parent, child, [&](const std::string& f) {
        const auto e = edge_of.find(f);
        return e == edge_of.end() ? std::string() : e->second.parent;
      });
      if (it != edge_of.end()) throw TreeStructureError("frame '" + child + "' already has parent '" + parent + "'");
    } catch (const TreeStructureError& ex) {
      in.fail(entry, std::string(ex.what()) + (it == edge_of.end() ? "" : " (" + it->second.entry + ")"));
    }
    edge_of[child] = Edge{parent, entry, kind};
    addKnown(child);
  };
  for (const auto& b : s.tracked_bodies) addEdge(b.parent, b.frame, "tracked body '" + b.frame + "'", FrameConfig::Kind::Tracked);
  for (const auto& e : s.static_edges)
    addEdge(e.parent, e.child, "static edge '" + e.parent + " -> " + e.child + "'", FrameConfig::Kind::Static);
  for (const auto& c : s.kinematic_chains) {
    for (const ChainJoint& j : c.chain->joints()) {
      addEdge(j.parent_link, j.child_link, "kinematic chain '" + c.name + "' joint '" + j.name + "'",
              FrameConfig::Kind::Joint);
    }
  }

  for (const auto& [child, edge] : edge_of) {
    if (!known.count(edge.parent)) {
      in.fail(edge.entry, "unknown parent '" + edge.parent + "' (known frames: " + joined(order) + ")");
    }
  }
  for (const auto& d : declared) {
    auto it = edge_of.find(d.name);
    if (!d.parent.empty()) {
      if (it == edge_of.end()) {
        in.fail(d.entry, "parent '" + d.parent + "' declared but no tracked body or static edge defines T_" +
                             d.parent + "_" + d.name);
      }
      if (it->second.parent != d.parent) in.fail(d.entry, "parent '" + d.parent + "' disagrees with " + it->second.entry);
    }
  }
  // Tree order: roots in declaration order, each followed by its subtree (depth first).
  std::map<std::string, std::vector<std::string>> children;
  for (const auto& f : order)
    if (edge_of.count(f)) children[edge_of[f].parent].push_back(f);
  s.frames.clear();
  std::vector<std::string> stack;
  for (auto it = order.rbegin(); it != order.rend(); ++it)
    if (!edge_of.count(*it)) stack.push_back(*it);
  while (!stack.empty()) {
    const std::string f = stack.back();
    stack.pop_back();
    FrameConfig fc;
    fc.name = f;
    if (edge_of.count(f)) {
      fc.parent = edge_of[f].parent;
      fc.kind = edge_of[f].kind;
    }
    s.frames.push_back(fc);
    const auto& ch = children[f];
    for (auto it = ch.rbegin(); it != ch.rend(); ++it) stack.push_back(*it);
  }
  return known;
}

void checkWatches(const SceneConfig& s, const std::set<std::string>& known, const YamlReader& in) {
  for (const auto& c : s.consistency_checks) {
    for (const std::string* f : {&c.frame_a, &c.frame_b}) {
      if (!known.count(*f)) in.fail("consistency check '" + c.name + "'", "unknown frame '" + *f + "'");
    }
  }
  std::set<std::string> watch_names;
  for (const auto& w : s.watches) {
    const std::string entry = "watch '" + w.name + "'";
    if (!validWatchName(w.name)) in.fail(entry, "invalid watch name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!watch_names.insert(w.name).second) in.fail(entry, "duplicate watch name");
    if (!known.count(w.target)) in.fail(entry, "unknown target frame '" + w.target + "'");
    if (!known.count(w.source)) in.fail(entry, "unknown source frame '" + w.source + "'");
    if (!(w.confidence > 0.0 && w.confidence < 1.0)) in.fail(entry, "confidence must be in (0, 1), got " + fmt(w.confidence));
    if (!w.point.allFinite()) in.fail(entry, "point must be finite");
    if (!std::isfinite(w.rate) || w.rate < 0.0) in.fail(entry, "rate must be >= 0 Hz, got " + fmt(w.rate));
    if (w.mode == WatchMode::Rate && !(w.rate > 0.0)) in.fail(entry, "mode rate needs 'rate' > 0 (Hz)");
    if (!w.igtl_name.empty() && !validIgtlName(w.igtl_name)) {
      in.fail(entry, "invalid igtl_name '" + w.igtl_name + "' (" + std::to_string(w.igtl_name.size()) +
                         " characters; expected 1.." + std::to_string(kMaxIgtlNameLength) + " of [A-Za-z0-9_])");
    }
  }
}

/// Edge values (re-checked here so that a scene modified in code is checked too).
void checkValues(const SceneConfig& s, const YamlReader& in) {
  for (const auto& b : s.tracked_bodies) {
    const std::string entry = "tracked body '" + b.frame + "'";
    if (b.topic.empty()) in.fail(entry, "missing required key 'topic'");
    if (!std::isfinite(b.max_age) || !(b.max_age > 0.0)) in.fail(entry, "max_age must be > 0 s, got " + fmt(b.max_age));
    if (!std::isfinite(b.unit_scale) || !(b.unit_scale > 0.0))
      in.fail(entry, "unit_scale must be > 0, got " + fmt(b.unit_scale));
    if (!std::isfinite(b.max_distance) || !(b.max_distance > 0.0))
      in.fail(entry, "max_distance must be > 0 m, got " + fmt(b.max_distance));
    if (b.message_type == TrackerMessageType::PoseArray && b.index < 0)
      in.fail(entry, "message_type PoseArray needs 'index' >= 0");
    try {
      checkCovariance(b.error_model.covariance, "error_model covariance");
    } catch (const InvalidInputError& e) {
      in.fail(entry, std::string("bad covariance: ") + e.what());
    }
    if (b.error_model.type == BodyErrorModelType::Fixed && b.error_model.covariance.isZero(0.0)) {
      in.fail(entry, "error_model fixed has a zero covariance: a tracked pose is never exact (its bound would be 0); "
                     "give sigmas > 0 or use type markers");
    }
    if (b.error_model.type == BodyErrorModelType::Message &&
        b.message_type != TrackerMessageType::PoseWithCovarianceStamped)
      in.fail(entry, "error_model type message needs message_type PoseWithCovarianceStamped");
    if (b.error_model.type == BodyErrorModelType::Markers &&
        (b.error_model.markers.size() < 3 || b.error_model.marker_covariances.size() != b.error_model.markers.size()))
      in.fail(entry, "error_model markers needs >= 3 markers, each with a covariance");
  }
  std::set<std::string> check_names;
  for (const auto& c : s.consistency_checks) {
    const std::string entry = "consistency check '" + c.name + "'";
    if (!validWatchName(c.name)) in.fail(entry, "invalid check name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!check_names.insert(c.name).second) in.fail(entry, "duplicate check name");
    if (!(c.confidence > 0.0 && c.confidence < 1.0)) in.fail(entry, "confidence must be in (0, 1), got " + fmt(c.confidence));
    if (c.frame_a == c.frame_b) in.fail(entry, "frame_a and frame_b are both '" + c.frame_a + "'");
    for (const std::string& g : c.guards) {
      if (!s.findWatch(g)) in.fail(entry, "guards the unknown watch '" + g + "'");
    }
  }
  std::set<std::string> chain_names;
  for (const auto& c : s.kinematic_chains) {
    const std::string entry = "kinematic chain '" + c.name + "'";
    if (!validWatchName(c.name)) in.fail(entry, "invalid chain name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!chain_names.insert(c.name).second) in.fail(entry, "duplicate chain name");
    if (!(c.max_age > 0.0)) in.fail(entry, "max_age must be > 0 s");
    if (c.joint_states_topic.empty()) in.fail(entry, "missing required key 'joint_states_topic'");
  }
  if (!std::isfinite(s.bound_sigmas) || !(s.bound_sigmas > 0.0)) in.fail("bound_sigmas", "must be > 0, got " + fmt(s.bound_sigmas));
  const auto& ip = s.interpolation;
  auto positive = [&](double v, const char* what, bool allow_zero) {
    if (!std::isfinite(v) || v < 0.0 || (!allow_zero && v == 0.0)) {
      in.fail("interpolation", std::string(what) + (allow_zero ? " must be >= 0" : " must be > 0") + ", got " + fmt(v));
    }
  };
  positive(ip.max_gap, "max_gap (s)", false);
  positive(ip.extrapolation_tolerance, "extrapolation_tolerance (s)", true);
  positive(ip.max_rotation_warning, "max_rotation_warning (rad)", false);
  positive(ip.buffer_duration, "buffer_duration (s)", false);
  positive(ip.future_tolerance, "future_tolerance (s)", true);
  positive(ip.time_jump_tolerance, "time_jump_tolerance (s)", true);
}

}  // namespace

/// Devices: valid unique names and clock figures; every device a body or chain names exists afterwards (one with
/// offset 0 is added for a name not declared, such as the default: the body's parent frame).
void checkDevices(SceneConfig& s, const YamlReader& in) {
  std::set<std::string> names;
  for (const DeviceConfig& d : s.devices) {
    const std::string entry = "device '" + d.name + "'";
    if (!validWatchName(d.name)) in.fail(entry, "invalid device name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!names.insert(d.name).second) in.fail(entry, "duplicate device");
    if (!(std::abs(d.clock_offset) <= kMaxClockOffset)) {
      in.fail(entry, "clock_offset must be within +-" + fmt(kMaxClockOffset) + " s (synchronise the clocks first), got " +
                         fmt(d.clock_offset));
    }
    for (const auto& [v, what] : {std::make_pair(d.clock_offset_sigma, "clock_offset_sigma"),
                                  std::make_pair(d.stamp_jitter, "stamp_jitter")}) {
      if (!(v >= 0.0 && v <= kMaxTimeSigma)) {
        in.fail(entry, std::string(what) + " must be in [0, " + fmt(kMaxTimeSigma) + "] s, got " + fmt(v));
      }
    }
  }
  auto use = [&](const std::string& device, const std::string& entry) {
    if (!validWatchName(device)) in.fail(entry, "invalid device name '" + device + "' (expected [A-Za-z][A-Za-z0-9_]*)");
    if (names.insert(device).second) s.devices.push_back(DeviceConfig{device, 0.0, 0.0, 0.0});
  };
  for (const TrackedBodyConfig& b : s.tracked_bodies) use(b.device, "tracked body '" + b.frame + "'");
  for (const KinematicChainConfig& c : s.kinematic_chains) use(c.device, "kinematic chain '" + c.name + "'");
}

/// Image frames and pixel watches: a pixel watch's source has an image.
void checkImages(const SceneConfig& s, const YamlReader& in) {
  for (const StaticEdge& e : s.static_edges) {
    if (!e.image) continue;
    try {
      checkImageSpec(*e.image, "image");
    } catch (const InvalidInputError& ex) {
      in.fail("static edge '" + e.parent + " -> " + e.child + "'", ex.what());
    }
  }
  for (const WatchConfig& w : s.watches) {
    if (w.pixel && !s.findImage(w.source)) {
      in.fail("watch '" + w.name + "'", "pixel: true needs an image source frame, but '" + w.source +
                                            "' is not the child of a static edge with 'image:'");
    }
  }
}

void checkSceneStructure(SceneConfig& s, const std::vector<DeclaredFrame>& declared) {
  const YamlReader in(s.source_name);
  const std::set<std::string> known = checkTree(s, declared, in);
  checkWatches(s, known, in);
  checkValues(s, in);
  checkDevices(s, in);
  checkImages(s, in);
}

void validateSceneConfig(SceneConfig& scene) {
  // Frames that are neither root nor child of an edge cannot exist in a SceneConfig built by the parser;
  // keep explicit roots (frames without an edge) as declared.
  std::vector<DeclaredFrame> declared;
  std::set<std::string> children;
  for (const auto& b : scene.tracked_bodies) children.insert(b.frame);
  for (const auto& e : scene.static_edges) children.insert(e.child);
  for (const auto& c : scene.kinematic_chains)
    for (const ChainJoint& j : c.chain->joints()) children.insert(j.child_link);
  for (const auto& f : scene.frames)
    if (!children.count(f.name)) declared.push_back({f.name, "", "frame '" + f.name + "'"});
  checkSceneStructure(scene, declared);
}

}  // namespace surgnav
