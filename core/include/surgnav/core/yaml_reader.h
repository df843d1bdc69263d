// Reading validated values from YAML (yaml-cpp): the one toolkit of the scene file and the calibration file.
// Every failure throws ConfigError "<source>: <entry>: <message> (line N)", naming the file, the entry and the
// key, and the line when yaml-cpp knows it.
#pragma once

#include <yaml-cpp/yaml.h>

#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/static_edge.h"
#include "surgnav/core/types.h"

namespace surgnav {

class YamlReader {
 public:
  /// `source` names the document in every message, e.g. "scene 'default_scene.yaml'".
  explicit YamlReader(std::string source) : source_(std::move(source)) {}
  const std::string& source() const { return source_; }

  /// Parses text; a syntax error names the line and column.
  YAML::Node load(const std::string& text) const;

  [[noreturn]] void fail(const std::string& entry, const std::string& message,
                         const YAML::Node& at = YAML::Node()) const;

  /// `node` must be a map whose keys are all in `allowed` and that has every key in `required`.
  void checkKeys(const YAML::Node& node, const std::string& entry, const std::vector<std::string>& allowed,
                 const std::vector<std::string>& required = {}) const;
  /// True when `key` is present and not null.
  static bool has(const YAML::Node& node, const std::string& key);

  std::string string(const YAML::Node& node, const std::string& key, const std::string& entry, bool required,
                     const std::string& fallback = "") const;
  /// A scalar that is a finite number; `what` names it ("'max_age'", "'markers'[2][0]").
  double number(const YAML::Node& value, const std::string& what, const std::string& entry) const;
  double number(const YAML::Node& node, const std::string& key, const std::string& entry, double fallback) const;
  /// An integer in [min, max].
  long long integer(const YAML::Node& node, const std::string& key, const std::string& entry, long long fallback,
                    long long min, long long max) const;
  bool boolean(const YAML::Node& node, const std::string& key, const std::string& entry, bool fallback) const;
  /// A list of exactly `size` finite numbers.
  std::vector<double> numbers(const YAML::Node& value, const std::string& what, const std::string& entry,
                              std::size_t size) const;
  Vec3 vec3(const YAML::Node& node, const std::string& key, const std::string& entry, const Vec3& fallback) const;
  /// `bounds: [6]`, each >= 0 (m, rad); none when absent.
  std::optional<Vec6> bounds(const YAML::Node& node, const std::string& entry) const;
  /// `covariance: [36]` (row-major) or `sigmas: [6]` (diagonal, each >= 0), not both; zero when neither. The
  /// result is a symmetric PSD matrix (checkCovariance).
  Mat6 covariance(const YAML::Node& node, const std::string& entry) const;
  /// The edge parent -> child of a map with `translation` (m), `quaternion` (x y z w, unit within 1e-3, then
  /// normalised) or `rpy` (rad, not both), `covariance` or `sigmas`, `bounds` and `placeholder` (the scene's static
  /// edges and kinematic-chain attachments), validated (a failure names the entry and the field).
  StaticEdge edge(const YAML::Node& node, const std::string& entry, const std::string& parent,
                  const std::string& child, double bound_sigmas) const;
  /// The list under `key` (an empty sequence when absent or null); anything else is refused.
  YAML::Node list(const YAML::Node& root, const std::string& key) const;

 private:
  std::string source_;
};

}  // namespace surgnav
