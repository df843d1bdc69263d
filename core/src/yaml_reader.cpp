#include "surgnav/core/yaml_reader.h"

#include <algorithm>
#include <cmath>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

namespace {

std::string lineSuffix(const YAML::Node& node) {
  if (!node.IsDefined() || node.Mark().is_null()) return "";
  return " (line " + std::to_string(node.Mark().line + 1) + ")";
}

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + items[i];
  return out;
}

/// Norm tolerance of a quaternion written in a scene (then normalised).
constexpr double kQuaternionNormTolerance = 1e-3;

}  // namespace

StaticEdge YamlReader::edge(const YAML::Node& e, const std::string& entry, const std::string& parent,
                            const std::string& child, double bound_sigmas) const {
  const Vec3 t = vec3(e, "translation", entry, Vec3::Zero());
  Mat3 R = Mat3::Identity();
  const bool has_q = has(e, "quaternion");
  if (has_q && has(e, "rpy")) fail(entry, "give either 'quaternion' or 'rpy', not both", e);
  if (has_q) {
    const auto q = numbers(e["quaternion"], "'quaternion' (x y z w)", entry, 4);
    const Quat quat = quaternionFromXyzw(q[0], q[1], q[2], q[3]);
    const double n = quat.norm();
    if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
      fail(entry, "quaternion (x y z w) is not unit: norm " + fmt(n) + " (tolerance " + fmt(kQuaternionNormTolerance) +
                      ")",
           e["quaternion"]);
    }
    R = quat.normalized().toRotationMatrix();
  } else if (has(e, "rpy")) {
    const Vec3 rpy = vec3(e, "rpy", entry, Vec3::Zero());
    R = matrixFromRpy(rpy(0), rpy(1), rpy(2));
  }
  Provenance provenance;
  provenance.method = "config";
  StaticEdge se;
  try {
    se = StaticEdge::measured(parent, child, R, t, covariance(e, entry), bounds(e, entry), bound_sigmas, provenance);
  } catch (const InvalidInputError& ex) {
    fail(entry, ex.what(), e);
  }
  se.placeholder = boolean(e, "placeholder", entry, false);
  return se;
}

YAML::Node YamlReader::load(const std::string& text) const {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(source_ + ": YAML syntax error at line " + std::to_string(e.mark.line + 1) + ", column " +
                      std::to_string(e.mark.column + 1) + ": " + e.msg);
  }
}

void YamlReader::fail(const std::string& entry, const std::string& message, const YAML::Node& at) const {
  throw ConfigError(source_ + ": " + (entry.empty() ? "" : entry + ": ") + message + lineSuffix(at));
}

bool YamlReader::has(const YAML::Node& node, const std::string& key) {
  const YAML::Node v = node[key];
  return v.IsDefined() && !v.IsNull();
}

void YamlReader::checkKeys(const YAML::Node& node, const std::string& entry, const std::vector<std::string>& allowed,
                           const std::vector<std::string>& required) const {
  if (!node.IsMap()) fail(entry, "must be a map", node);
  for (const auto& kv : node) {
    const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : "<not a string>";
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      fail(entry, "unknown key '" + key + "' (expected one of: " + joined(allowed) + ")", kv.first);
    }
  }
  for (const auto& key : required) {
    if (!has(node, key)) fail(entry, "missing required key '" + key + "'", node);
  }
}

std::string YamlReader::string(const YAML::Node& node, const std::string& key, const std::string& entry,
                               bool required, const std::string& fallback) const {
  const YAML::Node v = node[key];
  if (!v.IsDefined() || v.IsNull()) {
    if (required) fail(entry, "missing required key '" + key + "'", node);
    return fallback;
  }
  if (!v.IsScalar()) fail(entry, "'" + key + "' must be a string", v);
  return v.Scalar();
}

double YamlReader::number(const YAML::Node& v, const std::string& what, const std::string& entry) const {
  if (!v.IsScalar()) fail(entry, what + " must be a number", v);
  double x = 0.0;
  try {
    x = v.as<double>();
  } catch (const YAML::Exception&) {
    fail(entry, what + " must be a number, got '" + v.Scalar() + "'", v);
  }
  if (!std::isfinite(x)) fail(entry, what + " must be finite, got '" + v.Scalar() + "'", v);
  return x;
}

double YamlReader::number(const YAML::Node& node, const std::string& key, const std::string& entry,
                          double fallback) const {
  if (!has(node, key)) return fallback;
  return number(node[key], "'" + key + "'", entry);
}

long long YamlReader::integer(const YAML::Node& node, const std::string& key, const std::string& entry,
                              long long fallback, long long min, long long max) const {
  if (!has(node, key)) return fallback;
  const double x = number(node[key], "'" + key + "'", entry);
  if (x != std::floor(x) || x < static_cast<double>(min) || x > static_cast<double>(max)) {
    fail(entry, "'" + key + "' must be an integer in [" + std::to_string(min) + ", " + std::to_string(max) +
                    "], got '" + node[key].Scalar() + "'",
         node[key]);
  }
  return static_cast<long long>(x);
}

bool YamlReader::boolean(const YAML::Node& node, const std::string& key, const std::string& entry,
                         bool fallback) const {
  if (!has(node, key)) return fallback;
  const YAML::Node v = node[key];
  try {
    if (v.IsScalar()) return v.as<bool>();
  } catch (const YAML::Exception&) {
  }
  fail(entry, "'" + key + "' must be true or false, got '" + (v.IsScalar() ? v.Scalar() : "a list or map") + "'", v);
}

std::vector<double> YamlReader::numbers(const YAML::Node& v, const std::string& what, const std::string& entry,
                                        std::size_t size) const {
  if (!v.IsSequence()) fail(entry, what + " must be a list of " + std::to_string(size) + " numbers", v);
  if (v.size() != size) {
    fail(entry, what + " must have " + std::to_string(size) + " numbers, got " + std::to_string(v.size()), v);
  }
  std::vector<double> out;
  out.reserve(size);
  for (std::size_t i = 0; i < size; ++i) out.push_back(number(v[i], what + "[" + std::to_string(i) + "]", entry));
  return out;
}

Vec3 YamlReader::vec3(const YAML::Node& node, const std::string& key, const std::string& entry,
                      const Vec3& fallback) const {
  if (!has(node, key)) return fallback;
  const auto l = numbers(node[key], "'" + key + "'", entry, 3);
  return Vec3(l[0], l[1], l[2]);
}

std::optional<Vec6> YamlReader::bounds(const YAML::Node& node, const std::string& entry) const {
  if (!has(node, "bounds")) return std::nullopt;
  const YAML::Node v = node["bounds"];
  const auto l = numbers(v, "'bounds'", entry, 6);
  Vec6 b;
  for (int i = 0; i < 6; ++i) {
    if (l[i] < 0.0) fail(entry, "'bounds'[" + std::to_string(i) + "] must be >= 0, got " + v[i].Scalar(), v);
    b(i) = l[i];
  }
  return b;
}

Mat6 YamlReader::covariance(const YAML::Node& node, const std::string& entry) const {
  const bool has_c = has(node, "covariance");
  const bool has_s = has(node, "sigmas");
  if (has_c && has_s) fail(entry, "give either 'covariance' or 'sigmas', not both", node);
  Mat6 C = Mat6::Zero();
  if (has_c) {
    const auto l = numbers(node["covariance"], "'covariance'", entry, 36);
    for (int r = 0; r < 6; ++r)
      for (int k = 0; k < 6; ++k) C(r, k) = l[6 * r + k];
  } else if (has_s) {
    const YAML::Node s = node["sigmas"];
    const auto l = numbers(s, "'sigmas'", entry, 6);
    for (int i = 0; i < 6; ++i) {
      if (l[i] < 0.0) fail(entry, "'sigmas'[" + std::to_string(i) + "] must be >= 0, got " + s[i].Scalar(), s);
      C(i, i) = l[i] * l[i];
    }
  }
  try {
    checkCovariance(C, "covariance");
  } catch (const InvalidInputError& e) {
    fail(entry, std::string("bad covariance: ") + e.what(), has_c ? node["covariance"] : node);
  }
  return C;
}

YAML::Node YamlReader::list(const YAML::Node& root, const std::string& key) const {
  const YAML::Node v = root[key];
  if (!v.IsDefined() || v.IsNull()) return YAML::Node(YAML::NodeType::Sequence);
  if (!v.IsSequence()) fail("", "'" + key + "' must be a list", v);
  return v;
}

}  // namespace surgnav
