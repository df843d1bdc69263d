// Scene configuration parsing and validation (see scene_config.h for the schema).
#include "surgnav/core/scene_config.h"

#include <yaml-cpp/yaml.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

namespace {

/// Tolerance on | |q| - 1 | for a configured quaternion; within it the quaternion is normalised.
constexpr double kQuaternionNormTolerance = 1e-3;

std::string lineSuffix(const YAML::Node& node) {
  if (!node.IsDefined() || node.Mark().is_null()) return "";
  return " (line " + std::to_string(node.Mark().line + 1) + ")";
}

/// Error context: "<source>: <entry>: <message> (line N)".
struct Context {
  std::string source;

  [[noreturn]] void fail(const std::string& entry, const std::string& message, const YAML::Node& at) const {
    throw ConfigError(source + ": " + (entry.empty() ? "" : entry + ": ") + message + lineSuffix(at));
  }
  [[noreturn]] void fail(const std::string& entry, const std::string& message) const {
    throw ConfigError(source + ": " + (entry.empty() ? "" : entry + ": ") + message);
  }
};

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + items[i];
  return out;
}

void checkKeys(const Context& ctx, const YAML::Node& node, const std::string& entry,
               const std::vector<std::string>& allowed) {
  if (!node.IsMap()) ctx.fail(entry, "must be a map", node);
  for (const auto& kv : node) {
    const std::string key = kv.first.Scalar();
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      ctx.fail(entry, "unknown key '" + key + "' (expected one of: " + joined(allowed) + ")", kv.first);
    }
  }
}

std::string getString(const Context& ctx, const YAML::Node& node, const std::string& key, const std::string& entry,
                      bool required, const std::string& fallback = "") {
  const YAML::Node v = node[key];
  if (!v.IsDefined() || v.IsNull()) {
    if (required) ctx.fail(entry, "missing required key '" + key + "'", node);
    return fallback;
  }
  if (!v.IsScalar()) ctx.fail(entry, "'" + key + "' must be a string", v);
  return v.Scalar();
}

double toDouble(const Context& ctx, const YAML::Node& v, const std::string& what, const std::string& entry) {
  double x = 0.0;
  if (!v.IsScalar()) ctx.fail(entry, what + " must be a number", v);
  try {
    x = v.as<double>();
  } catch (const YAML::Exception&) {
    ctx.fail(entry, what + " must be a number, got '" + v.Scalar() + "'", v);
  }
  if (!std::isfinite(x)) ctx.fail(entry, what + " must be finite, got '" + v.Scalar() + "'", v);
  return x;
}

double getDouble(const Context& ctx, const YAML::Node& node, const std::string& key, const std::string& entry,
                 double fallback) {
  const YAML::Node v = node[key];
  if (!v.IsDefined() || v.IsNull()) return fallback;
  return toDouble(ctx, v, "'" + key + "'", entry);
}

bool getBool(const Context& ctx, const YAML::Node& node, const std::string& key, const std::string& entry,
             bool fallback) {
  const YAML::Node v = node[key];
  if (!v.IsDefined() || v.IsNull()) return fallback;
  try {
    return v.as<bool>();
  } catch (const YAML::Exception&) {
    ctx.fail(entry, "'" + key + "' must be true or false, got '" + v.Scalar() + "'", v);
  }
}

std::vector<double> toList(const Context& ctx, const YAML::Node& v, const std::string& what,
                           const std::string& entry, size_t size) {
  if (!v.IsSequence()) ctx.fail(entry, what + " must be a list of " + std::to_string(size) + " numbers", v);
  if (v.size() != size) {
    ctx.fail(entry, what + " must have " + std::to_string(size) + " numbers, got " + std::to_string(v.size()), v);
  }
  std::vector<double> out;
  for (size_t i = 0; i < v.size(); ++i) out.push_back(toDouble(ctx, v[i], what + "[" + std::to_string(i) + "]", entry));
  return out;
}

Vec3 getVec3(const Context& ctx, const YAML::Node& node, const std::string& key, const std::string& entry,
             const Vec3& fallback) {
  const YAML::Node v = node[key];
  if (!v.IsDefined() || v.IsNull()) return fallback;
  const auto l = toList(ctx, v, "'" + key + "'", entry, 3);
  return Vec3(l[0], l[1], l[2]);
}

std::optional<Vec6> getBounds(const Context& ctx, const YAML::Node& node, const std::string& entry) {
  const YAML::Node v = node["bounds"];
  if (!v.IsDefined() || v.IsNull()) return std::nullopt;
  const auto l = toList(ctx, v, "'bounds'", entry, 6);
  Vec6 b;
  for (int i = 0; i < 6; ++i) {
    if (l[i] < 0.0) ctx.fail(entry, "'bounds'[" + std::to_string(i) + "] must be >= 0, got " + std::to_string(l[i]), v);
    b(i) = l[i];
  }
  return b;
}

/// `covariance: [36]` (row-major, message convention) or `sigmas: [6]` (diagonal, m and rad); zero if neither.
Mat6 getCovariance(const Context& ctx, const YAML::Node& node, const std::string& entry) {
  const YAML::Node c = node["covariance"];
  const YAML::Node s = node["sigmas"];
  const bool has_c = c.IsDefined() && !c.IsNull();
  const bool has_s = s.IsDefined() && !s.IsNull();
  if (has_c && has_s) ctx.fail(entry, "give either 'covariance' or 'sigmas', not both", node);
  Mat6 C = Mat6::Zero();
  if (has_c) {
    const auto l = toList(ctx, c, "'covariance'", entry, 36);
    for (int r = 0; r < 6; ++r)
      for (int k = 0; k < 6; ++k) C(r, k) = l[6 * r + k];
  } else if (has_s) {
    const auto l = toList(ctx, s, "'sigmas'", entry, 6);
    for (int i = 0; i < 6; ++i) {
      if (l[i] < 0.0) ctx.fail(entry, "'sigmas'[" + std::to_string(i) + "] must be >= 0, got " + std::to_string(l[i]), s);
      C(i, i) = l[i] * l[i];
    }
  }
  try {
    checkCovariance(C, "covariance");
  } catch (const InvalidInputError& e) {
    ctx.fail(entry, std::string("bad covariance: ") + e.what(), has_c ? c : node);
  }
  return C;
}

bool validFrameName(const std::string& name) {
  if (name.empty() || name.front() == '/') return false;
  return std::all_of(name.begin(), name.end(), [](char ch) {
    return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '/' || ch == '-' || ch == '.';
  });
}

/// An OpenIGTLink device name the bridge can send: 1..20 of [A-Za-z0-9_] (the header has 20 bytes).
bool validIgtlName(const std::string& name) {
  if (name.empty() || name.size() > kMaxIgtlNameLength) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}

bool validWatchName(const std::string& name) {
  if (name.empty() || !std::isalpha(static_cast<unsigned char>(name.front()))) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}

TrackerMessageType parseMessageType(const Context& ctx, const YAML::Node& node, const std::string& entry) {
  const std::string s = getString(ctx, node, "message_type", entry, false, "PoseStamped");
  if (s == "PoseStamped" || s == "geometry_msgs/PoseStamped") return TrackerMessageType::PoseStamped;
  if (s == "TransformStamped" || s == "geometry_msgs/TransformStamped") return TrackerMessageType::TransformStamped;
  if (s == "PoseWithCovarianceStamped" || s == "geometry_msgs/PoseWithCovarianceStamped")
    return TrackerMessageType::PoseWithCovarianceStamped;
  ctx.fail(entry, "unknown message type '" + s +
                      "' (expected PoseStamped, TransformStamped or PoseWithCovarianceStamped)",
           node["message_type"]);
}

BodyErrorModelConfig parseErrorModel(const Context& ctx, const YAML::Node& node, const std::string& entry,
                                     TrackerMessageType message_type) {
  if (!node.IsDefined() || node.IsNull()) ctx.fail(entry, "missing required key 'error_model'");
  const std::string e = entry + ": error_model";
  if (!node.IsMap()) ctx.fail(e, "must be a map", node);
  BodyErrorModelConfig m;
  const std::string type = getString(ctx, node, "type", e, true);
  if (type == "fixed") {
    checkKeys(ctx, node, e, {"type", "covariance", "sigmas", "bounds"});
    m.type = BodyErrorModelType::Fixed;
    if (!node["covariance"].IsDefined() && !node["sigmas"].IsDefined())
      ctx.fail(e, "type fixed needs 'covariance' (36 numbers) or 'sigmas' (6 numbers)", node);
    m.covariance = getCovariance(ctx, node, e);
    m.bounds = getBounds(ctx, node, e);
  } else if (type == "message") {
    checkKeys(ctx, node, e, {"type"});
    m.type = BodyErrorModelType::Message;
    if (message_type != TrackerMessageType::PoseWithCovarianceStamped) {
      ctx.fail(e, "type message needs message_type PoseWithCovarianceStamped (got " + toString(message_type) + ")",
               node);
    }
  } else if (type == "markers") {
    checkKeys(ctx, node, e, {"type", "markers", "fle_rms", "fle_sigma", "marker_covariances"});
    m.type = BodyErrorModelType::Markers;
    const YAML::Node mk = node["markers"];
    if (!mk.IsDefined() || !mk.IsSequence()) ctx.fail(e, "type markers needs 'markers': a list of [x, y, z] (m)", node);
    for (size_t i = 0; i < mk.size(); ++i) {
      const auto l = toList(ctx, mk[i], "'markers'[" + std::to_string(i) + "]", e, 3);
      m.markers.emplace_back(l[0], l[1], l[2]);
    }
    if (m.markers.size() < 3) {
      ctx.fail(e, "needs at least 3 markers, got " + std::to_string(m.markers.size()), mk);
    }
    Vec3 mean = Vec3::Zero();
    for (const auto& p : m.markers) mean += p;
    mean /= static_cast<double>(m.markers.size());
    Eigen::MatrixXd D(m.markers.size(), 3);
    for (size_t i = 0; i < m.markers.size(); ++i) D.row(i) = (m.markers[i] - mean).transpose();
    const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::MatrixXd>(D).singularValues();
    if (!(sv(0) > 0.0) || sv(1) < 1e-4 * sv(0)) {
      ctx.fail(e, "markers are collinear or coincident (second principal spread " + std::to_string(sv(1)) +
                      " m vs first " + std::to_string(sv(0)) + " m)",
               mk);
    }
    const int given = int(node["fle_rms"].IsDefined()) + int(node["fle_sigma"].IsDefined()) +
                      int(node["marker_covariances"].IsDefined());
    if (given != 1) ctx.fail(e, "give exactly one of 'fle_rms', 'fle_sigma' or 'marker_covariances'", node);
    if (node["marker_covariances"].IsDefined()) {
      const YAML::Node mc = node["marker_covariances"];
      if (!mc.IsSequence() || mc.size() != m.markers.size()) {
        ctx.fail(e, "'marker_covariances' must be a list of one 3x3 (9 numbers) per marker (" +
                        std::to_string(m.markers.size()) + ")",
                 mc);
      }
      double trace_sum = 0.0;
      for (size_t i = 0; i < mc.size(); ++i) {
        const std::string what = "'marker_covariances'[" + std::to_string(i) + "]";
        const auto l = toList(ctx, mc[i], what, e, 9);
        Mat3 C;
        for (int r = 0; r < 3; ++r)
          for (int k = 0; k < 3; ++k) C(r, k) = l[3 * r + k];
        try {
          checkCovariance(C, what);
        } catch (const InvalidInputError& ex) {
          ctx.fail(e, std::string("bad covariance: ") + ex.what(), mc[i]);
        }
        m.marker_covariances.push_back(C);
        trace_sum += C.trace();
      }
      m.fle_rms = std::sqrt(trace_sum / static_cast<double>(mc.size()));
    } else {
      const bool rms = node["fle_rms"].IsDefined();
      const double v = getDouble(ctx, node, rms ? "fle_rms" : "fle_sigma", e, 0.0);
      if (!(v > 0.0)) ctx.fail(e, std::string(rms ? "'fle_rms'" : "'fle_sigma'") + " must be > 0 (m)", node);
      const double sigma = rms ? v / std::sqrt(3.0) : v;
      m.fle_rms = std::sqrt(3.0) * sigma;
      m.marker_covariances.assign(m.markers.size(), sigma * sigma * Mat3::Identity());
    }
  } else {
    ctx.fail(e, "unknown type '" + type + "' (expected fixed, message or markers)", node["type"]);
  }
  return m;
}

YAML::Node listOrEmpty(const Context& ctx, const YAML::Node& root, const std::string& key) {
  const YAML::Node v = root[key];
  if (!v.IsDefined() || v.IsNull()) return YAML::Node(YAML::NodeType::Sequence);
  if (!v.IsSequence()) ctx.fail("", "'" + key + "' must be a list", v);
  return v;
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

const StaticEdgeConfig* SceneConfig::findStaticEdge(const std::string& child) const {
  for (const auto& e : static_edges)
    if (e.child == child) return &e;
  return nullptr;
}

StaticEdgeConfig* SceneConfig::findStaticEdge(const std::string& child) {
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

/// Structure checks shared by parsing and validateSceneConfig; `declared` are the `frames:` entries.
void checkStructure(SceneConfig& s, const std::vector<DeclaredFrame>& declared) {
  const Context ctx{s.source_name};
  // Every edge: child -> (parent, description). One parent per child.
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
  std::map<std::string, std::string> declared_entry;
  for (const auto& d : declared) {
    if (!validFrameName(d.name)) ctx.fail(d.entry, "invalid frame name '" + d.name + "' (no leading '/', no spaces)");
    if (declared_entry.count(d.name)) ctx.fail(d.entry, "duplicate frame '" + d.name + "'");
    declared_entry[d.name] = d.entry;
    addKnown(d.name);
  }
  auto addEdge = [&](const std::string& parent, const std::string& child, const std::string& entry,
                     FrameConfig::Kind kind) {
    if (!validFrameName(child)) ctx.fail(entry, "invalid frame name '" + child + "' (no leading '/', no spaces)");
    if (!validFrameName(parent)) ctx.fail(entry, "invalid parent frame name '" + parent + "'");
    if (parent == child) ctx.fail(entry, "frame '" + child + "' cannot be its own parent (loop)");
    auto it = edge_of.find(child);
    if (it != edge_of.end()) {
      ctx.fail(entry, "frame '" + child + "' already has parent '" + it->second.parent + "' (" + it->second.entry +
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
      std::vector<std::string> names(order.begin(), order.end());
      ctx.fail(edge.entry, "unknown parent '" + edge.parent + "' (known frames: " + joined(names) + ")");
    }
  }
  for (const auto& d : declared) {
    auto it = edge_of.find(d.name);
    if (!d.parent.empty()) {
      if (it == edge_of.end()) {
        ctx.fail(d.entry, "parent '" + d.parent + "' declared but no tracked body or static edge defines T_" +
                              d.parent + "_" + d.name);
      }
      if (it->second.parent != d.parent) {
        ctx.fail(d.entry, "parent '" + d.parent + "' disagrees with " + it->second.entry);
      }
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
        ctx.fail(edge_of[f].entry, "closes a loop (" + text + ")");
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

  // Watches.
  std::set<std::string> watch_names;
  for (const auto& w : s.watches) {
    const std::string entry = "watch '" + w.name + "'";
    if (!validWatchName(w.name)) ctx.fail(entry, "invalid watch name (expected [A-Za-z][A-Za-z0-9_]*)");
    if (!watch_names.insert(w.name).second) ctx.fail(entry, "duplicate watch name");
    if (!known.count(w.target)) ctx.fail(entry, "unknown target frame '" + w.target + "'");
    if (!known.count(w.source)) ctx.fail(entry, "unknown source frame '" + w.source + "'");
    if (!(w.confidence > 0.0 && w.confidence < 1.0))
      ctx.fail(entry, "confidence must be in (0, 1), got " + std::to_string(w.confidence));
    if (!w.point.allFinite()) ctx.fail(entry, "point must be finite");
    if (!std::isfinite(w.rate) || w.rate < 0.0) ctx.fail(entry, "rate must be >= 0 Hz, got " + std::to_string(w.rate));
    if (w.mode == WatchMode::Rate && !(w.rate > 0.0)) ctx.fail(entry, "mode rate needs 'rate' > 0 (Hz)");
    if (!w.igtl_name.empty() && !validIgtlName(w.igtl_name)) {
      ctx.fail(entry, "invalid igtl_name '" + w.igtl_name + "' (" + std::to_string(w.igtl_name.size()) +
                          " characters; expected 1.." + std::to_string(kMaxIgtlNameLength) + " of [A-Za-z0-9_])");
    }
  }
  // Edge values (re-checked here so that a scene modified in code is checked too).
  for (const auto& b : s.tracked_bodies) {
    const std::string entry = "tracked body '" + b.frame + "'";
    if (b.topic.empty()) ctx.fail(entry, "missing required key 'topic'");
    if (!std::isfinite(b.max_age) || b.max_age < 0.0)
      ctx.fail(entry, "max_age must be >= 0 s, got " + std::to_string(b.max_age));
    if (!std::isfinite(b.unit_scale) || !(b.unit_scale > 0.0))
      ctx.fail(entry, "unit_scale must be > 0, got " + std::to_string(b.unit_scale));
    try {
      checkCovariance(b.error_model.covariance, "error_model covariance");
    } catch (const InvalidInputError& e) {
      ctx.fail(entry, std::string("bad covariance: ") + e.what());
    }
    if (b.error_model.type == BodyErrorModelType::Message &&
        b.message_type != TrackerMessageType::PoseWithCovarianceStamped)
      ctx.fail(entry, "error_model type message needs message_type PoseWithCovarianceStamped");
    if (b.error_model.type == BodyErrorModelType::Markers &&
        (b.error_model.markers.size() < 3 || b.error_model.marker_covariances.size() != b.error_model.markers.size()))
      ctx.fail(entry, "error_model markers needs >= 3 markers, each with a covariance");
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
      ctx.fail(entry, ex.what());
    }
  }
  if (!std::isfinite(s.bound_sigmas) || !(s.bound_sigmas > 0.0))
    ctx.fail("bound_sigmas", "must be > 0, got " + std::to_string(s.bound_sigmas));
  const auto& ip = s.interpolation;
  if (!(ip.max_gap > 0.0) || !std::isfinite(ip.max_gap)) ctx.fail("interpolation", "max_gap must be > 0 s");
  if (!(ip.extrapolation_tolerance >= 0.0) || !std::isfinite(ip.extrapolation_tolerance))
    ctx.fail("interpolation", "extrapolation_tolerance must be >= 0 s");
  if (!(ip.max_rotation_warning > 0.0) || !std::isfinite(ip.max_rotation_warning))
    ctx.fail("interpolation", "max_rotation_warning must be > 0 rad");
  if (!(ip.buffer_duration > 0.0) || !std::isfinite(ip.buffer_duration))
    ctx.fail("interpolation", "buffer_duration must be > 0 s");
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
  const Context ctx{source_name};
  SceneConfig s;
  s.source_name = source_name;
  if (!root.IsDefined() || root.IsNull()) ctx.fail("", "empty scene");
  checkKeys(ctx, root, "top level",
            {"frames", "tracked_bodies", "static_edges", "watches", "calibration_file", "bound_sigmas",
             "interpolation"});

  std::vector<DeclaredFrame> declared;
  const YAML::Node frames = listOrEmpty(ctx, root, "frames");
  for (size_t i = 0; i < frames.size(); ++i) {
    const YAML::Node f = frames[i];
    std::string entry = "frame #" + std::to_string(i + 1);
    if (f.IsScalar()) {  // shorthand: "- tracker"
      declared.push_back({f.Scalar(), "", "frame '" + f.Scalar() + "'" + lineSuffix(f)});
      continue;
    }
    checkKeys(ctx, f, entry, {"name", "parent"});
    const std::string name = getString(ctx, f, "name", entry, true);
    entry = "frame '" + name + "'";
    declared.push_back({name, getString(ctx, f, "parent", entry, false), entry + lineSuffix(f)});
  }

  const YAML::Node bodies = listOrEmpty(ctx, root, "tracked_bodies");
  for (size_t i = 0; i < bodies.size(); ++i) {
    const YAML::Node b = bodies[i];
    std::string entry = "tracked body #" + std::to_string(i + 1);
    if (!b.IsMap()) ctx.fail(entry, "must be a map", b);
    TrackedBodyConfig t;
    t.frame = getString(ctx, b, "frame", entry, true);
    entry = "tracked body '" + t.frame + "'";
    checkKeys(ctx, b, entry,
              {"frame", "parent", "topic", "message_type", "frame_id", "max_age", "unit_scale", "error_model"});
    t.parent = getString(ctx, b, "parent", entry, true);
    t.topic = getString(ctx, b, "topic", entry, true);
    t.message_type = parseMessageType(ctx, b, entry);
    t.frame_id = getString(ctx, b, "frame_id", entry, false, t.parent);
    t.max_age = getDouble(ctx, b, "max_age", entry, t.max_age);
    if (t.max_age < 0.0) ctx.fail(entry, "max_age must be >= 0 s, got " + b["max_age"].Scalar(), b["max_age"]);
    t.unit_scale = getDouble(ctx, b, "unit_scale", entry, t.unit_scale);
    if (!(t.unit_scale > 0.0)) ctx.fail(entry, "unit_scale must be > 0, got " + b["unit_scale"].Scalar(), b["unit_scale"]);
    t.error_model = parseErrorModel(ctx, b["error_model"], entry, t.message_type);
    s.tracked_bodies.push_back(std::move(t));
  }

  const YAML::Node edges = listOrEmpty(ctx, root, "static_edges");
  for (size_t i = 0; i < edges.size(); ++i) {
    const YAML::Node e = edges[i];
    std::string entry = "static edge #" + std::to_string(i + 1);
    if (!e.IsMap()) ctx.fail(entry, "must be a map", e);
    StaticEdgeConfig se;
    se.parent = getString(ctx, e, "parent", entry, true);
    se.child = getString(ctx, e, "child", entry, true);
    entry = "static edge '" + se.parent + " -> " + se.child + "'";
    checkKeys(ctx, e, entry,
              {"parent", "child", "translation", "quaternion", "rpy", "covariance", "sigmas", "bounds", "placeholder"});
    se.translation = getVec3(ctx, e, "translation", entry, Vec3::Zero());
    const bool has_q = e["quaternion"].IsDefined() && !e["quaternion"].IsNull();
    const bool has_rpy = e["rpy"].IsDefined() && !e["rpy"].IsNull();
    if (has_q && has_rpy) ctx.fail(entry, "give either 'quaternion' or 'rpy', not both", e);
    if (has_q) {
      const auto q = toList(ctx, e["quaternion"], "'quaternion' (x y z w)", entry, 4);
      const Quat quat = quaternionFromXyzw(q[0], q[1], q[2], q[3]);
      const double n = quat.norm();
      if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
        std::ostringstream m;
        m << "quaternion (x y z w) is not unit: norm " << n << " (tolerance " << kQuaternionNormTolerance << ")";
        ctx.fail(entry, m.str(), e["quaternion"]);
      }
      se.rotation = quat.normalized().toRotationMatrix();
    } else if (has_rpy) {
      const Vec3 rpy = getVec3(ctx, e, "rpy", entry, Vec3::Zero());
      se.rotation = matrixFromRpy(rpy(0), rpy(1), rpy(2));
    }
    se.covariance = getCovariance(ctx, e, entry);
    se.bounds = getBounds(ctx, e, entry);
    se.placeholder = getBool(ctx, e, "placeholder", entry, false);
    s.static_edges.push_back(std::move(se));
  }

  const YAML::Node watches = listOrEmpty(ctx, root, "watches");
  for (size_t i = 0; i < watches.size(); ++i) {
    const YAML::Node w = watches[i];
    std::string entry = "watch #" + std::to_string(i + 1);
    if (!w.IsMap()) ctx.fail(entry, "must be a map", w);
    WatchConfig wc;
    wc.name = getString(ctx, w, "name", entry, true);
    entry = "watch '" + wc.name + "'";
    checkKeys(ctx, w, entry, {"name", "target", "source", "point", "confidence", "mode", "rate", "igtl_name"});
    wc.target = getString(ctx, w, "target", entry, true);
    wc.source = getString(ctx, w, "source", entry, true);
    wc.point = getVec3(ctx, w, "point", entry, Vec3::Zero());
    wc.confidence = getDouble(ctx, w, "confidence", entry, wc.confidence);
    if (!(wc.confidence > 0.0 && wc.confidence < 1.0))
      ctx.fail(entry, "confidence must be in (0, 1), got " + w["confidence"].Scalar(), w["confidence"]);
    const std::string mode = getString(ctx, w, "mode", entry, false, "on_update");
    if (mode == "on_update") {
      wc.mode = WatchMode::OnUpdate;
    } else if (mode == "rate") {
      wc.mode = WatchMode::Rate;
    } else {
      ctx.fail(entry, "unknown mode '" + mode + "' (expected on_update or rate)", w["mode"]);
    }
    wc.rate = getDouble(ctx, w, "rate", entry, 0.0);
    if (wc.rate < 0.0) ctx.fail(entry, "rate must be >= 0 Hz, got " + w["rate"].Scalar(), w["rate"]);
    if (wc.mode == WatchMode::Rate && !(wc.rate > 0.0)) ctx.fail(entry, "mode rate needs 'rate' > 0 (Hz)", w);
    if (w["igtl_name"].IsDefined()) {
      // Present but empty (igtl_name: "") is a mistake, not "use the default".
      wc.igtl_name = getString(ctx, w, "igtl_name", entry, false);
      if (!validIgtlName(wc.igtl_name)) {
        ctx.fail(entry, "invalid igtl_name '" + wc.igtl_name + "' (" + std::to_string(wc.igtl_name.size()) +
                            " characters; expected 1.." + std::to_string(kMaxIgtlNameLength) + " of [A-Za-z0-9_])",
                 w["igtl_name"]);
      }
    }
    s.watches.push_back(std::move(wc));
  }

  s.calibration_file = resolveConfigPath(getString(ctx, root, "calibration_file", "top level", false), base_dir);
  s.bound_sigmas = getDouble(ctx, root, "bound_sigmas", "top level", kDefaultBoundSigmas);
  if (!(s.bound_sigmas > 0.0)) ctx.fail("bound_sigmas", "must be > 0, got " + root["bound_sigmas"].Scalar(), root["bound_sigmas"]);
  const YAML::Node ip = root["interpolation"];
  if (ip.IsDefined() && !ip.IsNull()) {
    checkKeys(ctx, ip, "interpolation", {"max_gap", "extrapolation_tolerance", "max_rotation_warning", "buffer_duration"});
    auto& i = s.interpolation;
    i.max_gap = getDouble(ctx, ip, "max_gap", "interpolation", i.max_gap);
    i.extrapolation_tolerance = getDouble(ctx, ip, "extrapolation_tolerance", "interpolation", i.extrapolation_tolerance);
    i.max_rotation_warning = getDouble(ctx, ip, "max_rotation_warning", "interpolation", i.max_rotation_warning);
    i.buffer_duration = getDouble(ctx, ip, "buffer_duration", "interpolation", i.buffer_duration);
  }
  checkStructure(s, declared);
  return s;
}

SceneConfig parseSceneConfig(const std::string& yaml_text, const std::string& source_name,
                             const std::string& base_dir) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(source_name + ": YAML syntax error at line " + std::to_string(e.mark.line + 1) + ", column " +
                      std::to_string(e.mark.column + 1) + ": " + e.msg);
  }
  return parseSceneConfig(root, source_name, base_dir);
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
      o << " <- " << f.parent << " tracked: topic " << b->topic << " (" << toString(b->message_type)
        << "), error model " << toString(b->error_model.type);
      if (b->error_model.type == BodyErrorModelType::Markers)
        o << " (" << b->error_model.markers.size() << " markers, FLE " << b->error_model.fle_rms * 1e3 << " mm RMS)";
      o << ", max_age " << b->max_age << " s, unit_scale " << b->unit_scale;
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
    << ", bound_sigmas " << s.bound_sigmas;
  return o.str();
}

}  // namespace surgnav
