// Scene configuration parsing and validation (see scene_config.h for the schema).
#include "surgnav/core/scene_config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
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

/// Tolerance on | |q| - 1 | for a configured quaternion; within it the quaternion is normalised.
constexpr double kQuaternionNormTolerance = 1e-3;

std::string lineSuffix(const YAML::Node& node) {
  if (!node.IsDefined() || node.Mark().is_null()) return "";
  return " (line " + std::to_string(node.Mark().line + 1) + ")";
}

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + items[i];
  return out;
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

bool validWatchName(const std::string& name) {
  if (name.empty() || !std::isalpha(static_cast<unsigned char>(name.front()))) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}

bool validIgtlName(const std::string& name) {
  if (name.empty() || name.size() > kMaxIgtlNameLength) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}

TrackerMessageType parseMessageType(const YamlReader& in, const YAML::Node& node, const std::string& entry) {
  const std::string s = in.string(node, "message_type", entry, false, "PoseStamped");
  for (const TrackerMessageType t : {TrackerMessageType::PoseStamped, TrackerMessageType::TransformStamped,
                                     TrackerMessageType::PoseWithCovarianceStamped, TrackerMessageType::PoseArray}) {
    if (s == toString(t) || s == "geometry_msgs/" + toString(t)) return t;
  }
  in.fail(entry, "unknown message type '" + s +
                     "' (expected PoseStamped, TransformStamped, PoseWithCovarianceStamped or PoseArray)",
          node["message_type"]);
}

void parseMarkers(const YamlReader& in, const YAML::Node& node, const std::string& e, BodyErrorModelConfig& m) {
  in.checkKeys(node, e, {"type", "markers", "fle_rms", "fle_sigma", "marker_covariances", "fit"});
  m.type = BodyErrorModelType::Markers;
  const YAML::Node mk = node["markers"];
  if (!mk.IsDefined() || !mk.IsSequence()) in.fail(e, "type markers needs 'markers': a list of [x, y, z] (m)", node);
  for (size_t i = 0; i < mk.size(); ++i) {
    const auto l = in.numbers(mk[i], "'markers'[" + std::to_string(i) + "]", e, 3);
    m.markers.emplace_back(l[0], l[1], l[2]);
  }
  if (m.markers.size() < 3) in.fail(e, "needs at least 3 markers, got " + std::to_string(m.markers.size()), mk);
  const int given = int(YamlReader::has(node, "fle_rms")) + int(YamlReader::has(node, "fle_sigma")) +
                    int(YamlReader::has(node, "marker_covariances"));
  if (given != 1) in.fail(e, "give exactly one of 'fle_rms', 'fle_sigma' or 'marker_covariances'", node);
  if (YamlReader::has(node, "marker_covariances")) {
    const YAML::Node mc = node["marker_covariances"];
    if (!mc.IsSequence() || mc.size() != m.markers.size()) {
      in.fail(e, "'marker_covariances' must be a list of one 3x3 (9 numbers) per marker (" +
                     std::to_string(m.markers.size()) + ")",
              mc);
    }
    double trace_sum = 0.0;
    for (size_t i = 0; i < mc.size(); ++i) {
      const std::string what = "'marker_covariances'[" + std::to_string(i) + "]";
      const auto l = in.numbers(mc[i], what, e, 9);
      Mat3 C;
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) C(r, k) = l[3 * r + k];
      try {
        checkCovariance(C, what);
      } catch (const InvalidInputError& ex) {
        in.fail(e, std::string("bad covariance: ") + ex.what(), mc[i]);
      }
      m.marker_covariances.push_back(C);
      trace_sum += C.trace();
    }
    m.fle_rms = std::sqrt(trace_sum / static_cast<double>(mc.size()));
  } else {
    const bool rms = YamlReader::has(node, "fle_rms");
    const double v = in.number(node, rms ? "fle_rms" : "fle_sigma", e, 0.0);
    if (!(v > 0.0)) in.fail(e, std::string(rms ? "'fle_rms'" : "'fle_sigma'") + " must be > 0 (m)", node);
    const double sigma = rms ? v / std::sqrt(3.0) : v;
    m.fle_rms = std::sqrt(3.0) * sigma;
    m.marker_covariances.assign(m.markers.size(), sigma * sigma * Mat3::Identity());
  }
  const std::string fit = in.string(node, "fit", e, false, "svd");
  if (fit == "svd") {
    m.fit = BodyFitType::UnweightedSvd;
  } else if (fit == "ml") {
    m.fit = BodyFitType::MaximumLikelihood;
  } else {
    in.fail(e, "unknown fit '" + fit + "' (expected svd or ml)", node["fit"]);
  }
  // The layout rule of the body model itself (at least 3 markers, not collinear): one rule for both.
  try {
    markerBodyErrorModel(m.markers, m.marker_covariances, Mat3::Identity(), m.fit);
  } catch (const Error& ex) {
    in.fail(e, std::string("markers: ") + ex.what(), mk);
  }
}

BodyErrorModelConfig parseErrorModel(const YamlReader& in, const YAML::Node& node, const std::string& entry,
                                     TrackerMessageType message_type) {
  if (!node.IsDefined() || node.IsNull()) in.fail(entry, "missing required key 'error_model'");
  const std::string e = entry + ": error_model";
  if (!node.IsMap()) in.fail(e, "must be a map", node);
  BodyErrorModelConfig m;
  const std::string type = in.string(node, "type", e, true);
  if (type == "fixed") {
    in.checkKeys(node, e, {"type", "covariance", "sigmas", "bounds"});
    m.type = BodyErrorModelType::Fixed;
    if (!YamlReader::has(node, "covariance") && !YamlReader::has(node, "sigmas"))
      in.fail(e, "type fixed needs 'covariance' (36 numbers) or 'sigmas' (6 numbers)", node);
    m.covariance = in.covariance(node, e);
    m.bounds = in.bounds(node, e);
  } else if (type == "message") {
    in.checkKeys(node, e, {"type"});
    m.type = BodyErrorModelType::Message;
    if (message_type != TrackerMessageType::PoseWithCovarianceStamped) {
      in.fail(e, "type message needs message_type PoseWithCovarianceStamped (got " + toString(message_type) + ")",
              node);
    }
  } else if (type == "markers") {
    parseMarkers(in, node, e, m);
  } else {
    in.fail(e, "unknown type '" + type + "' (expected fixed, message or markers)", node["type"]);
  }
  return m;
}

TrackedBodyConfig parseTrackedBody(const YamlReader& in, const YAML::Node& b, size_t i) {
  std::string entry = "tracked body #" + std::to_string(i + 1);
  if (!b.IsMap()) in.fail(entry, "must be a map", b);
  TrackedBodyConfig t;
  t.frame = in.string(b, "frame", entry, true);
  entry = "tracked body '" + t.frame + "'";
  in.checkKeys(b, entry,
               {"frame", "parent", "topic", "message_type", "index", "frame_id", "max_age", "unit_scale",
                "max_distance", "fit_error_topic", "error_model"});
  t.parent = in.string(b, "parent", entry, true);
  t.topic = in.string(b, "topic", entry, true);
  t.message_type = parseMessageType(in, b, entry);
  if (t.message_type == TrackerMessageType::PoseArray) {
    if (!YamlReader::has(b, "index")) in.fail(entry, "message_type PoseArray needs 'index' (the body's position)", b);
    t.index = static_cast<int>(in.integer(b, "index", entry, -1, 0, 1 << 20));
  } else if (YamlReader::has(b, "index")) {
    in.fail(entry, "'index' is only for message_type PoseArray", b["index"]);
  }
  t.frame_id = in.string(b, "frame_id", entry, false, t.parent);
  t.max_age = in.number(b, "max_age", entry, t.max_age);
  if (!(t.max_age > 0.0)) {
    in.fail(entry, "max_age must be > 0 s (a body that is never stale would stay valid after its tracker died), got " +
                       b["max_age"].Scalar(),
            b["max_age"]);
  }
  t.unit_scale = in.number(b, "unit_scale", entry, t.unit_scale);
  if (!(t.unit_scale > 0.0)) in.fail(entry, "unit_scale must be > 0, got " + b["unit_scale"].Scalar(), b["unit_scale"]);
  t.max_distance = in.number(b, "max_distance", entry, t.max_distance);
  if (!(t.max_distance > 0.0)) {
    in.fail(entry, "max_distance must be > 0 m, got " + b["max_distance"].Scalar(), b["max_distance"]);
  }
  t.fit_error_topic = in.string(b, "fit_error_topic", entry, false);
  t.error_model = parseErrorModel(in, b["error_model"], entry, t.message_type);
  if (!t.fit_error_topic.empty() && t.error_model.type != BodyErrorModelType::Markers) {
    in.fail(entry, "fit_error_topic needs error_model type markers (the residual scales the marker FLE)",
            b["fit_error_topic"]);
  }
  return t;
}

StaticEdge parseStaticEdge(const YamlReader& in, const YAML::Node& e, size_t i) {
  std::string entry = "static edge #" + std::to_string(i + 1);
  if (!e.IsMap()) in.fail(entry, "must be a map", e);
  StaticEdge se;
  se.parent = in.string(e, "parent", entry, true);
  se.child = in.string(e, "child", entry, true);
  entry = "static edge '" + se.parent + " -> " + se.child + "'";
  in.checkKeys(e, entry,
               {"parent", "child", "translation", "quaternion", "rpy", "covariance", "sigmas", "bounds", "placeholder"});
  se.translation = in.vec3(e, "translation", entry, Vec3::Zero());
  const bool has_q = YamlReader::has(e, "quaternion");
  if (has_q && YamlReader::has(e, "rpy")) in.fail(entry, "give either 'quaternion' or 'rpy', not both", e);
  if (has_q) {
    const auto q = in.numbers(e["quaternion"], "'quaternion' (x y z w)", entry, 4);
    const Quat quat = quaternionFromXyzw(q[0], q[1], q[2], q[3]);
    const double n = quat.norm();
    if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
      in.fail(entry, "quaternion (x y z w) is not unit: norm " + num(n) + " (tolerance " +
                         num(kQuaternionNormTolerance) + ")",
              e["quaternion"]);
    }
    se.rotation = quat.normalized().toRotationMatrix();
  } else if (YamlReader::has(e, "rpy")) {
    const Vec3 rpy = in.vec3(e, "rpy", entry, Vec3::Zero());
    se.rotation = matrixFromRpy(rpy(0), rpy(1), rpy(2));
  }
  se.covariance = in.covariance(e, entry);
  se.bounds = in.bounds(e, entry);
  se.placeholder = in.boolean(e, "placeholder", entry, false);
  se.provenance.method = "config";
  return se;
}

WatchConfig parseWatch(const YamlReader& in, const YAML::Node& w, size_t i) {
  std::string entry = "watch #" + std::to_string(i + 1);
  if (!w.IsMap()) in.fail(entry, "must be a map", w);
  WatchConfig wc;
  wc.name = in.string(w, "name", entry, true);
  entry = "watch '" + wc.name + "'";
  in.checkKeys(w, entry, {"name", "target", "source", "point", "confidence", "mode", "rate", "igtl_name"});
  wc.target = in.string(w, "target", entry, true);
  wc.source = in.string(w, "source", entry, true);
  wc.point = in.vec3(w, "point", entry, Vec3::Zero());
  wc.confidence = in.number(w, "confidence", entry, wc.confidence);
  if (!(wc.confidence > 0.0 && wc.confidence < 1.0))
    in.fail(entry, "confidence must be in (0, 1), got " + w["confidence"].Scalar(), w["confidence"]);
  const std::string mode = in.string(w, "mode", entry, false, "on_update");
  if (mode == "on_update") {
    wc.mode = WatchMode::OnUpdate;
  } else if (mode == "rate") {
    wc.mode = WatchMode::Rate;
  } else {
    in.fail(entry, "unknown mode '" + mode + "' (expected on_update or rate)", w["mode"]);
  }
  wc.rate = in.number(w, "rate", entry, 0.0);
  if (wc.rate < 0.0) in.fail(entry, "rate must be >= 0 Hz, got " + w["rate"].Scalar(), w["rate"]);
  if (wc.mode == WatchMode::Rate && !(wc.rate > 0.0)) in.fail(entry, "mode rate needs 'rate' > 0 (Hz)", w);
  if (w["igtl_name"].IsDefined()) {
    // Present but empty (igtl_name: "") is a mistake, not "use the default".
    wc.igtl_name = in.string(w, "igtl_name", entry, false);
    if (!validIgtlName(wc.igtl_name)) {
      in.fail(entry, "invalid igtl_name '" + wc.igtl_name + "' (" + std::to_string(wc.igtl_name.size()) +
                         " characters; expected 1.." + std::to_string(kMaxIgtlNameLength) + " of [A-Za-z0-9_])",
              w["igtl_name"]);
    }
  }
  return wc;
}

void parseInterpolation(const YamlReader& in, const YAML::Node& ip, InterpolationConfig& i) {
  if (!ip.IsDefined() || ip.IsNull()) return;
  const std::string e = "interpolation";
  in.checkKeys(ip, e,
               {"max_gap", "extrapolation_tolerance", "max_rotation_warning", "buffer_duration", "future_tolerance",
                "time_jump_tolerance"});
  i.max_gap = in.number(ip, "max_gap", e, i.max_gap);
  i.extrapolation_tolerance = in.number(ip, "extrapolation_tolerance", e, i.extrapolation_tolerance);
  i.max_rotation_warning = in.number(ip, "max_rotation_warning", e, i.max_rotation_warning);
  i.buffer_duration = in.number(ip, "buffer_duration", e, i.buffer_duration);
  i.future_tolerance = in.number(ip, "future_tolerance", e, i.future_tolerance);
  i.time_jump_tolerance = in.number(ip, "time_jump_tolerance", e, i.time_jump_tolerance);
}

std::string dirName(const std::string& path) {
  const auto pos = path.find_last_of('/');
  if (pos == std::string::npos) return ".";
  if (pos == 0) return "/";
  return path.substr(0, pos);
}

}  // namespace

std::string toString(TrackerMessageType type) {
  switch (type) {
    case TrackerMessageType::PoseStamped: return "PoseStamped";
    case TrackerMessageType::TransformStamped: return "TransformStamped";
    case TrackerMessageType::PoseWithCovarianceStamped: return "PoseWithCovarianceStamped";
    case TrackerMessageType::PoseArray: return "PoseArray";
  }
  return "?";
}

std::string toString(BodyErrorModelType type) {
  switch (type) {
    case BodyErrorModelType::Fixed: return "fixed";
    case BodyErrorModelType::Message: return "message";
    case BodyErrorModelType::Markers: return "markers";
  }
  return "?";
}

const FrameConfig* SceneConfig::findFrame(const std::string& name) const {
  for (const auto& f : frames)
    if (f.name == name) return &f;
  return nullptr;
}

const TrackedBodyConfig* SceneConfig::findTrackedBody(const std::string& frame) const {
  for (const auto& b : tracked_bodies)
    if (b.frame == frame) return &b;
  return nullptr;
}

const StaticEdge* SceneConfig::findStaticEdge(const std::string& child) const {
  for (const auto& e : static_edges)
    if (e.child == child) return &e;
  return nullptr;
}

StaticEdge* SceneConfig::findStaticEdge(const std::string& child) {
  for (auto& e : static_edges)
    if (e.child == child) return &e;
  return nullptr;
}

const WatchConfig* SceneConfig::findWatch(const std::string& name) const {
  for (const auto& w : watches)
    if (w.name == name) return &w;
  return nullptr;
}

std::string resolveConfigPath(const std::string& path, const std::string& base_dir) {
  if (path.empty()) return path;
  if (path == "~" || path.rfind("~/", 0) == 0) {
    const char* home = std::getenv("HOME");
    return std::string(home ? home : "") + path.substr(1);
  }
  if (path.front() == '/' || base_dir.empty()) return path;
  return base_dir + "/" + path;
}

namespace {

/// Declared frame list entry before resolution (for the consistency checks).
struct DeclaredFrame {
  std::string name;
  std::string parent;
  std::string entry;
};

/// The frame forest: one parent per child, known parents, no loops; rebuilds s.frames in tree order and returns
/// the set of known frames.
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
    if (parent == child) in.fail(entry, "frame '" + child + "' cannot be its own parent (loop)");
    auto it = edge_of.find(child);
    if (it != edge_of.end()) {
      in.fail(entry, "frame '" + child + "' already has parent '" + it->second.parent + "' (" + it->second.entry +
                         "); a second parent '" + parent + "' is refused (duplicate frame)");
    }
    edge_of[child] = Edge{parent, entry, kind};
    addKnown(child);
  };
  for (const auto& b : s.tracked_bodies) addEdge(b.parent, b.frame, "tracked body '" + b.frame + "'", FrameConfig::Kind::Tracked);
  for (const auto& e : s.static_edges)
    addEdge(e.parent, e.child, "static edge '" + e.parent + " -> " + e.child + "'", FrameConfig::Kind::Static);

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
  // Loops: walk up from every frame.
  for (const auto& f : order) {
    std::vector<std::string> chain{f};
    std::string cur = f;
    while (edge_of.count(cur)) {
      cur = edge_of[cur].parent;
      if (std::find(chain.begin(), chain.end(), cur) != chain.end()) {
        chain.push_back(cur);
        std::string text;
        for (size_t i = 0; i < chain.size(); ++i) text += (i ? " -> " : "") + chain[i];
        in.fail(edge_of[f].entry, "closes a loop (" + text + ")");
      }
      chain.push_back(cur);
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
  std::set<std::string> watch_names;
  for (const auto& w : s.watches) {
    const std::string entry = "watch '" + w.name + "'";
    if (!validWatchName(w.name)) in.fail(entry, "invalid watch name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!watch_names.insert(w.name).second) in.fail(entry, "duplicate watch name");
    if (!known.count(w.target)) in.fail(entry, "unknown target frame '" + w.target + "'");
    if (!known.count(w.source)) in.fail(entry, "unknown source frame '" + w.source + "'");
    if (!(w.confidence > 0.0 && w.confidence < 1.0)) in.fail(entry, "confidence must be in (0, 1), got " + num(w.confidence));
    if (!w.point.allFinite()) in.fail(entry, "point must be finite");
    if (!std::isfinite(w.rate) || w.rate < 0.0) in.fail(entry, "rate must be >= 0 Hz, got " + num(w.rate));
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
    if (!std::isfinite(b.max_age) || !(b.max_age > 0.0)) in.fail(entry, "max_age must be > 0 s, got " + num(b.max_age));
    if (!std::isfinite(b.unit_scale) || !(b.unit_scale > 0.0))
      in.fail(entry, "unit_scale must be > 0, got " + num(b.unit_scale));
    if (!std::isfinite(b.max_distance) || !(b.max_distance > 0.0))
      in.fail(entry, "max_distance must be > 0 m, got " + num(b.max_distance));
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
  for (const auto& e : s.static_edges) {
    const std::string entry = "static edge '" + e.parent + " -> " + e.child + "'";
    try {
      checkRotation(e.rotation, "rotation");
      checkFinite(e.translation, "translation");
      checkCovariance(e.covariance, "covariance");
      if (e.bounds) {
        checkFinite(*e.bounds, "bounds");
        if ((e.bounds->array() < 0.0).any()) throw InvalidInputError("bounds must be >= 0");
      }
    } catch (const InvalidInputError& ex) {
      in.fail(entry, ex.what());
    }
  }
  if (!std::isfinite(s.bound_sigmas) || !(s.bound_sigmas > 0.0)) in.fail("bound_sigmas", "must be > 0, got " + num(s.bound_sigmas));
  const auto& ip = s.interpolation;
  auto positive = [&](double v, const char* what, bool allow_zero) {
    if (!std::isfinite(v) || v < 0.0 || (!allow_zero && v == 0.0)) {
      in.fail("interpolation", std::string(what) + (allow_zero ? " must be >= 0" : " must be > 0") + ", got " + num(v));
    }
  };
  positive(ip.max_gap, "max_gap (s)", false);
  positive(ip.extrapolation_tolerance, "extrapolation_tolerance (s)", true);
  positive(ip.max_rotation_warning, "max_rotation_warning (rad)", false);
  positive(ip.buffer_duration, "buffer_duration (s)", false);
  positive(ip.future_tolerance, "future_tolerance (s)", true);
  positive(ip.time_jump_tolerance, "time_jump_tolerance (s)", true);
}

/// Structure and value checks shared by parsing and validateSceneConfig; `declared` are the `frames:` entries.
void checkStructure(SceneConfig& s, const std::vector<DeclaredFrame>& declared) {
  const YamlReader in(s.source_name);
  const std::set<std::string> known = checkTree(s, declared, in);
  checkWatches(s, known, in);
  checkValues(s, in);
}

}  // namespace

void validateSceneConfig(SceneConfig& scene) {
  // Frames that are neither root nor child of an edge cannot exist in a SceneConfig built by the parser;
  // keep explicit roots (frames without an edge) as declared.
  std::vector<DeclaredFrame> declared;
  std::set<std::string> children;
  for (const auto& b : scene.tracked_bodies) children.insert(b.frame);
  for (const auto& e : scene.static_edges) children.insert(e.child);
  for (const auto& f : scene.frames)
    if (!children.count(f.name)) declared.push_back({f.name, "", "frame '" + f.name + "'"});
  checkStructure(scene, declared);
}

SceneConfig parseSceneConfig(const YAML::Node& root, const std::string& source_name, const std::string& base_dir) {
  const YamlReader in(source_name);
  SceneConfig s;
  s.source_name = source_name;
  if (!root.IsDefined() || root.IsNull()) in.fail("", "empty scene");
  in.checkKeys(root, "top level",
               {"frames", "tracked_bodies", "static_edges", "watches", "calibration_file", "locked", "bound_sigmas",
                "interpolation"});

  std::vector<DeclaredFrame> declared;
  const YAML::Node frames = in.list(root, "frames");
  for (size_t i = 0; i < frames.size(); ++i) {
    const YAML::Node f = frames[i];
    std::string entry = "frame #" + std::to_string(i + 1);
    if (f.IsScalar()) {  // shorthand: "- tracker"
      declared.push_back({f.Scalar(), "", "frame '" + f.Scalar() + "'" + lineSuffix(f)});
      continue;
    }
    in.checkKeys(f, entry, {"name", "parent"});
    const std::string name = in.string(f, "name", entry, true);
    entry = "frame '" + name + "'";
    declared.push_back({name, in.string(f, "parent", entry, false), entry + lineSuffix(f)});
  }
  const YAML::Node bodies = in.list(root, "tracked_bodies");
  for (size_t i = 0; i < bodies.size(); ++i) s.tracked_bodies.push_back(parseTrackedBody(in, bodies[i], i));
  const YAML::Node edges = in.list(root, "static_edges");
  for (size_t i = 0; i < edges.size(); ++i) s.static_edges.push_back(parseStaticEdge(in, edges[i], i));
  const YAML::Node watches = in.list(root, "watches");
  for (size_t i = 0; i < watches.size(); ++i) s.watches.push_back(parseWatch(in, watches[i], i));

  s.calibration_file = resolveConfigPath(in.string(root, "calibration_file", "top level", false), base_dir);
  s.locked = in.boolean(root, "locked", "top level", false);
  s.bound_sigmas = in.number(root, "bound_sigmas", "top level", kDefaultBoundSigmas);
  if (!(s.bound_sigmas > 0.0)) in.fail("bound_sigmas", "must be > 0, got " + root["bound_sigmas"].Scalar(), root["bound_sigmas"]);
  parseInterpolation(in, root["interpolation"], s.interpolation);
  checkStructure(s, declared);
  return s;
}

SceneConfig parseSceneConfig(const std::string& yaml_text, const std::string& source_name,
                             const std::string& base_dir) {
  return parseSceneConfig(YamlReader(source_name).load(yaml_text), source_name, base_dir);
}

SceneConfig loadSceneConfigFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("scene '" + path + "': cannot open file");
  std::stringstream buf;
  buf << in.rdbuf();
  return parseSceneConfig(buf.str(), "scene '" + path + "'", dirName(path));
}

std::string describeScene(const SceneConfig& s) {
  std::ostringstream o;
  o << "scene " << s.source_name << ": " << s.frames.size() << " frames, " << s.tracked_bodies.size()
    << " tracked bodies, " << s.static_edges.size() << " static edges, " << s.watches.size() << " watches\n";
  for (const auto& f : s.frames) {
    o << "  frame " << f.name;
    if (f.kind == FrameConfig::Kind::Root) {
      o << " (root)";
    } else if (f.kind == FrameConfig::Kind::Tracked) {
      const auto* b = s.findTrackedBody(f.name);
      o << " <- " << f.parent << " tracked: topic " << b->topic << " (" << toString(b->message_type);
      if (b->message_type == TrackerMessageType::PoseArray) o << " index " << b->index;
      o << "), error model " << toString(b->error_model.type);
      if (b->error_model.type == BodyErrorModelType::Markers)
        o << " (" << b->error_model.markers.size() << " markers, FLE " << b->error_model.fle_rms * 1e3 << " mm RMS, "
          << toString(b->error_model.fit) << " fit)";
      o << ", max_age " << b->max_age << " s, unit_scale " << b->unit_scale << ", max_distance " << b->max_distance
        << " m";
      if (!b->fit_error_topic.empty()) o << ", fit error " << b->fit_error_topic;
    } else {
      const auto* e = s.findStaticEdge(f.name);
      o << " <- " << f.parent << " static: t = [" << e->translation.transpose() << "] m, sigma_t = ["
        << e->covariance.diagonal().head<3>().cwiseSqrt().transpose() << "] m"
        << (e->placeholder ? " (placeholder)" : "");
    }
    o << "\n";
  }
  for (const auto& w : s.watches) {
    o << "  watch " << w.name << ": " << w.source << " in " << w.target << " at [" << w.point.transpose()
      << "] m, confidence " << w.confidence << ", "
      << (w.mode == WatchMode::OnUpdate ? "on_update" : "rate " + std::to_string(w.rate) + " Hz")
      << (w.igtl_name.empty() ? "" : ", igtl_name " + w.igtl_name) << "\n";
  }
  o << "  calibration_file: " << (s.calibration_file.empty() ? "(none)" : s.calibration_file)
    << (s.locked ? " (locked)" : "") << ", bound_sigmas " << s.bound_sigmas;
  return o.str();
}

}  // namespace surgnav
