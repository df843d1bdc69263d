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
#include "surgnav/core/format.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/core/yaml_reader.h"
#include "scene_validation.h"

namespace surgnav {

namespace {

std::string lineSuffix(const YAML::Node& node) {
  if (!node.IsDefined() || node.Mark().is_null()) return "";
  return " (line " + std::to_string(node.Mark().line + 1) + ")";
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
                "max_distance", "fit_error_topic", "error_model", "device"});
  t.parent = in.string(b, "parent", entry, true);
  t.device = in.string(b, "device", entry, false, t.parent);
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

StaticEdge parseStaticEdge(const YamlReader& in, const YAML::Node& e, size_t i, double bound_sigmas) {
  std::string entry = "static edge #" + std::to_string(i + 1);
  if (!e.IsMap()) in.fail(entry, "must be a map", e);
  const std::string parent = in.string(e, "parent", entry, true);
  const std::string child = in.string(e, "child", entry, true);
  entry = "static edge '" + parent + " -> " + child + "'";
  in.checkKeys(e, entry,
               {"parent", "child", "translation", "quaternion", "rpy", "covariance", "sigmas", "bounds", "placeholder",
                "image"});
  StaticEdge se = in.edge(e, entry, parent, child, bound_sigmas);
  const YAML::Node img = e["image"];
  if (img.IsDefined() && !img.IsNull()) {
    const std::string ie = entry + ": image";
    if (!img.IsMap()) in.fail(ie, "must be a map {pixel_spacing, pixel_spacing_sigma, elevation_sigma}", img);
    in.checkKeys(img, ie, {"pixel_spacing", "pixel_spacing_sigma", "elevation_sigma"}, {"pixel_spacing"});
    ImageSpec spec;
    const auto sp = in.numbers(img["pixel_spacing"], "'pixel_spacing' (m/pixel along x (columns), y (rows))", ie, 2);
    spec.pixel_spacing = Eigen::Vector2d(sp[0], sp[1]);
    if (YamlReader::has(img, "pixel_spacing_sigma")) {
      const auto ss = in.numbers(img["pixel_spacing_sigma"], "'pixel_spacing_sigma' (m/pixel)", ie, 2);
      spec.pixel_spacing_sigma = Eigen::Vector2d(ss[0], ss[1]);
    }
    spec.elevation_sigma = in.number(img, "elevation_sigma", ie, 0.0);
    try {
      checkImageSpec(spec, ie);
    } catch (const InvalidInputError& ex) {
      in.fail(ie, ex.what(), img);
    }
    se.image = spec;
  }
  return se;
}

DeviceConfig parseDevice(const YamlReader& in, const YAML::Node& n, size_t i) {
  std::string entry = "device #" + std::to_string(i + 1);
  if (!n.IsMap()) in.fail(entry, "must be a map", n);
  DeviceConfig d;
  d.name = in.string(n, "name", entry, true);
  entry = "device '" + d.name + "'";
  in.checkKeys(n, entry, {"name", "clock_offset", "clock_offset_sigma", "stamp_jitter"}, {"name"});
  d.clock_offset = in.number(n, "clock_offset", entry, 0.0);
  d.clock_offset_sigma = in.number(n, "clock_offset_sigma", entry, 0.0);
  d.stamp_jitter = in.number(n, "stamp_jitter", entry, 0.0);
  return d;
}

WatchConfig parseWatch(const YamlReader& in, const YAML::Node& w, size_t i) {
  std::string entry = "watch #" + std::to_string(i + 1);
  if (!w.IsMap()) in.fail(entry, "must be a map", w);
  WatchConfig wc;
  wc.name = in.string(w, "name", entry, true);
  entry = "watch '" + wc.name + "'";
  in.checkKeys(w, entry, {"name", "target", "source", "point", "confidence", "mode", "rate", "igtl_name", "pixel"});
  wc.target = in.string(w, "target", entry, true);
  wc.source = in.string(w, "source", entry, true);
  wc.point = in.vec3(w, "point", entry, Vec3::Zero());
  wc.pixel = in.boolean(w, "pixel", entry, false);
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

ConsistencyCheckConfig parseConsistencyCheck(const YamlReader& in, const YAML::Node& n, size_t i) {
  std::string entry = "consistency check #" + std::to_string(i + 1);
  if (!n.IsMap()) in.fail(entry, "must be a map", n);
  ConsistencyCheckConfig c;
  c.name = in.string(n, "name", entry, true);
  entry = "consistency check '" + c.name + "'";
  in.checkKeys(n, entry, {"name", "frame_a", "frame_b", "confidence", "guards"}, {"name", "frame_a", "frame_b"});
  c.frame_a = in.string(n, "frame_a", entry, true);
  c.frame_b = in.string(n, "frame_b", entry, true);
  c.confidence = in.number(n, "confidence", entry, c.confidence);
  const YAML::Node g = n["guards"];
  if (g.IsDefined() && !g.IsNull()) {
    if (!g.IsSequence()) in.fail(entry, "'guards' must be a list of watch names", g);
    for (const auto& w : g) c.guards.push_back(w.Scalar());
  }
  return c;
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

const DeviceConfig* SceneConfig::findDevice(const std::string& name) const {
  for (const auto& d : devices)
    if (d.name == name) return &d;
  return nullptr;
}

const ImageSpec* SceneConfig::findImage(const std::string& frame) const {
  const StaticEdge* e = findStaticEdge(frame);
  return e && e->image ? &*e->image : nullptr;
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

SceneConfig parseSceneConfig(const YAML::Node& root, const std::string& source_name, const std::string& base_dir,
                             const UrdfParamReader& urdf_reader) {
  const YamlReader in(source_name);
  SceneConfig s;
  s.source_name = source_name;
  if (!root.IsDefined() || root.IsNull()) in.fail("", "empty scene");
  in.checkKeys(root, "top level",
               {"frames", "devices", "tracked_bodies", "static_edges", "watches", "kinematic_chains",
                "consistency_checks", "calibration_file", "locked", "bound_sigmas", "interpolation"});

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
  const YAML::Node devices = in.list(root, "devices");
  for (size_t i = 0; i < devices.size(); ++i) s.devices.push_back(parseDevice(in, devices[i], i));
  const YAML::Node bodies = in.list(root, "tracked_bodies");
  for (size_t i = 0; i < bodies.size(); ++i) s.tracked_bodies.push_back(parseTrackedBody(in, bodies[i], i));
  // bound_sigmas first: the edges' worst-case sources follow from it.
  s.bound_sigmas = in.number(root, "bound_sigmas", "top level", kDefaultBoundSigmas);
  if (!(s.bound_sigmas > 0.0)) in.fail("bound_sigmas", "must be > 0, got " + root["bound_sigmas"].Scalar(), root["bound_sigmas"]);
  const YAML::Node edges = in.list(root, "static_edges");
  for (size_t i = 0; i < edges.size(); ++i) s.static_edges.push_back(parseStaticEdge(in, edges[i], i, s.bound_sigmas));
  const YAML::Node watches = in.list(root, "watches");
  for (size_t i = 0; i < watches.size(); ++i) s.watches.push_back(parseWatch(in, watches[i], i));

  const YAML::Node chains = in.list(root, "kinematic_chains");
  for (size_t i = 0; i < chains.size(); ++i) {
    s.kinematic_chains.push_back(parseKinematicChain(in, chains[i], i, base_dir, urdf_reader, s.bound_sigmas));
    s.static_edges.push_back(s.kinematic_chains.back().attachment);
  }
  const YAML::Node checks = in.list(root, "consistency_checks");
  for (size_t i = 0; i < checks.size(); ++i) s.consistency_checks.push_back(parseConsistencyCheck(in, checks[i], i));
  s.calibration_file = resolveConfigPath(in.string(root, "calibration_file", "top level", false), base_dir);
  s.locked = in.boolean(root, "locked", "top level", false);
  parseInterpolation(in, root["interpolation"], s.interpolation);
  checkSceneStructure(s, declared);
  return s;
}

SceneConfig parseSceneConfig(const std::string& yaml_text, const std::string& source_name,
                             const std::string& base_dir, const UrdfParamReader& urdf_reader) {
  return parseSceneConfig(YamlReader(source_name).load(yaml_text), source_name, base_dir, urdf_reader);
}

const KinematicChainConfig* findKinematicChain(const SceneConfig& scene, const std::string& link) {
  for (const KinematicChainConfig& c : scene.kinematic_chains) {
    for (const std::string& l : c.chain->linkNames())
      if (l == link) return &c;
  }
  return nullptr;
}

SceneConfig loadSceneConfigFile(const std::string& path, const UrdfParamReader& urdf_reader) {
  std::ifstream in(path);
  if (!in) throw ConfigError("scene '" + path + "': cannot open file");
  std::stringstream buf;
  buf << in.rdbuf();
  return parseSceneConfig(buf.str(), "scene '" + path + "'", dirName(path), urdf_reader);
}

std::string describeScene(const SceneConfig& s) {
  std::ostringstream o;
  o << "scene " << s.source_name << ": " << s.frames.size() << " frames, " << s.tracked_bodies.size()
    << " tracked bodies, " << s.static_edges.size() << " static edges, " << s.watches.size() << " watches\n";
  for (const DeviceConfig& d : s.devices) {
    o << "  device " << d.name << ": clock_offset " << d.clock_offset << " s, clock_offset_sigma "
      << d.clock_offset_sigma << " s, stamp_jitter " << d.stamp_jitter << " s\n";
  }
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
        << " m, device " << b->device;
      if (!b->fit_error_topic.empty()) o << ", fit error " << b->fit_error_topic;
    } else if (f.kind == FrameConfig::Kind::Joint) {
      o << " <- " << f.parent << " robot joint (chain " << findKinematicChain(s, f.name)->name << ")";
    } else {
      const auto* e = s.findStaticEdge(f.name);
      o << " <- " << f.parent << " static: t = [" << e->translation().transpose() << "] m, sigma_t = ["
        << e->covariance().diagonal().head<3>().cwiseSqrt().transpose() << "] m"
        << (e->placeholder ? " (placeholder)" : "");
      if (e->image) {
        o << ", image: pixel spacing [" << e->image->pixel_spacing.transpose() << "] m/pixel, elevation sigma "
          << e->image->elevation_sigma << " m";
      }
    }
    o << "\n";
  }
  for (const auto& w : s.watches) {
    o << "  watch " << w.name << ": " << w.source << " in " << w.target << " at [" << w.point.transpose()
      << "] m, confidence " << w.confidence << ", "
      << (w.mode == WatchMode::OnUpdate ? "on_update" : "rate " + std::to_string(w.rate) + " Hz")
      << (w.igtl_name.empty() ? "" : ", igtl_name " + w.igtl_name) << (w.pixel ? " (pixels)" : "") << "\n";
  }
  for (const auto& c : s.kinematic_chains) {
    o << "  kinematic chain " << c.name << ": " << c.chain->robotName() << " " << c.root_link << " .. " << c.tip_link
      << " (" << c.chain->joints().size() << " joints, " << c.chain->dof() << " movable) on " << c.parent
      << ", joint states " << c.joint_states_topic << ", max_age " << c.max_age << " s\n";
  }
  for (const auto& c : s.consistency_checks) {
    o << "  consistency check " << c.name << ": " << c.frame_b << " in " << c.frame_a << ", confidence " << c.confidence
      << ", guards " << c.guards.size() << " watch(es)\n";
  }
  o << "  calibration_file: " << (s.calibration_file.empty() ? "(none)" : s.calibration_file)
    << (s.locked ? " (locked)" : "") << ", bound_sigmas " << s.bound_sigmas;
  return o.str();
}

}  // namespace surgnav
