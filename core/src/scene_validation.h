// Scene structure and value checks shared by the parser (scene_config.cpp) and validateSceneConfig
// (internal to core/src).
#pragma once

#include <string>
#include <vector>

#include "surgnav/core/scene_config.h"

namespace surgnav {

/// A `frames:` entry before resolution.
struct DeclaredFrame {
  std::string name;
  std::string parent;
  std::string entry;
};

/// The frame forest (one parent, known parents, no loops; rebuilds scene.frames in tree order), the watches and
/// every value. Throws ConfigError "<source>: <entry>: <problem>".
void checkSceneStructure(SceneConfig& scene, const std::vector<DeclaredFrame>& declared);

inline bool validWatchName(const std::string& name) {
  if (name.empty() || !std::isalpha(static_cast<unsigned char>(name.front()))) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}

inline bool validIgtlName(const std::string& name) {
  if (name.empty() || name.size() > kMaxIgtlNameLength) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; });
}


}  // namespace surgnav
