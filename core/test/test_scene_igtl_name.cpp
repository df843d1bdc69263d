// Scene key watches[].igtl_name (the OpenIGTLink device name of surgnav_igtl_bridge): optional, 1..20 of
// [A-Za-z0-9_], refused with a ConfigError naming the watch and the value otherwise.
#include <gtest/gtest.h>

#include <string>

#include "surgnav/core/errors.h"
#include "surgnav/core/scene_config.h"

using namespace surgnav;

namespace {

std::string sceneWithWatch(const std::string& igtl_name_line) {
  return "frames:\n  - name: tracker\n"
         "tracked_bodies:\n"
         "  - frame: pointer\n    parent: tracker\n    topic: /p\n"
         "    error_model: {type: fixed, sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]}\n"
         "watches:\n"
         "  - name: pointer_in_tracker\n    target: tracker\n    source: pointer\n" +
         igtl_name_line;
}

std::string refusal(const std::string& yaml) {
  try {
    parseSceneConfig(yaml, "scene");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(SceneIgtlName, AbsentMeansDefault) {
  const SceneConfig s = parseSceneConfig(sceneWithWatch(""), "scene");
  ASSERT_NE(s.findWatch("pointer_in_tracker"), nullptr);
  EXPECT_EQ(s.findWatch("pointer_in_tracker")->igtl_name, "");
}

TEST(SceneIgtlName, AcceptsTwentyCharacters) {
  const std::string name = "Pointer_TipInTracker";
  ASSERT_EQ(name.size(), kMaxIgtlNameLength);
  const SceneConfig s = parseSceneConfig(sceneWithWatch("    igtl_name: " + name + "\n"), "scene");
  EXPECT_EQ(s.findWatch("pointer_in_tracker")->igtl_name, name);
}

TEST(SceneIgtlName, RefusesTooLongNamingWatchAndValue) {
  const std::string name = "PointerTipInTracker21";
  ASSERT_EQ(name.size(), 21u);
  const std::string msg = refusal(sceneWithWatch("    igtl_name: " + name + "\n"));
  ASSERT_FALSE(msg.empty()) << "a 21-character igtl_name was accepted";
  EXPECT_NE(msg.find("watch 'pointer_in_tracker'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("igtl_name '" + name + "'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("21 characters"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1..20"), std::string::npos) << msg;
}

TEST(SceneIgtlName, RefusesBadCharactersAndEmpty) {
  for (const std::string value : {"'Pointer Tip'", "Pointer-Tip", "'Tip/Ct'", "'Tipü'", "''", "~"}) {
    const std::string msg = refusal(sceneWithWatch("    igtl_name: " + value + "\n"));
    ASSERT_FALSE(msg.empty()) << "igtl_name " << value << " was accepted";
    EXPECT_NE(msg.find("watch 'pointer_in_tracker'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("invalid igtl_name"), std::string::npos) << msg;
  }
}

TEST(SceneIgtlName, ValidateRechecksModifiedScene) {
  SceneConfig s = parseSceneConfig(sceneWithWatch(""), "scene");
  s.watches.front().igtl_name = std::string(21, 'A');
  try {
    validateSceneConfig(s);
    FAIL() << "validateSceneConfig accepted a 21-character igtl_name";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("igtl_name"), std::string::npos) << e.what();
  }
}
