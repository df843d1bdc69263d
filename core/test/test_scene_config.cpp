// Scene configuration: the default scene loads; every validation error is refused with a message naming
// the entry.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "surgnav/core/errors.h"
#include "surgnav/core/scene_config.h"

using namespace surgnav;

namespace {

const std::string kRoot = "frames:\n  - name: tracker\n";

const std::string kBody =
    "tracked_bodies:\n"
    "  - frame: pointer\n"
    "    parent: tracker\n"
    "    topic: /ndi/pointer\n"
    "    message_type: PoseStamped\n"
    "    error_model:\n"
    "      type: fixed\n"
    "      sigmas: [0.0002, 0.0002, 0.0002, 0.001, 0.001, 0.001]\n";

/// Expects parseSceneConfig(yaml) to throw ConfigError whose message contains every one of `parts`.
void expectRefused(const std::string& yaml, std::initializer_list<std::string> parts) {
  try {
    parseSceneConfig(yaml, "scene");
    FAIL() << "accepted:\n" << yaml;
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

}  // namespace

TEST(SceneConfig, DefaultSceneLoads) {
  const SceneConfig s = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/default_scene.yaml");
  for (const char* f : {"tracker", "patient_ref", "pointer", "pointer_tip", "us_probe", "us_image", "ct"}) {
    EXPECT_NE(s.findFrame(f), nullptr) << f;
  }
  EXPECT_EQ(s.frames.size(), 7u);
  EXPECT_EQ(s.frames.front().name, "tracker");
  EXPECT_EQ(s.frames.front().kind, FrameConfig::Kind::Root);
  // Tree order: each parent before its children.
  for (size_t i = 0; i < s.frames.size(); ++i) {
    if (s.frames[i].parent.empty()) continue;
    bool seen = false;
    for (size_t j = 0; j < i; ++j) seen = seen || s.frames[j].name == s.frames[i].parent;
    EXPECT_TRUE(seen) << s.frames[i].name;
  }
  ASSERT_EQ(s.tracked_bodies.size(), 3u);
  for (const auto& b : s.tracked_bodies) {
    EXPECT_EQ(b.parent, "tracker");
    EXPECT_EQ(b.frame_id, "tracker");
    EXPECT_EQ(b.error_model.type, BodyErrorModelType::Markers);
    EXPECT_GE(b.error_model.markers.size(), 3u);
    EXPECT_NEAR(b.error_model.fle_rms, 0.25e-3, 1e-15);
    ASSERT_EQ(b.error_model.marker_covariances.size(), b.error_model.markers.size());
    EXPECT_NEAR(b.error_model.marker_covariances[0].trace(), 0.25e-3 * 0.25e-3, 1e-18);
    EXPECT_GT(b.max_age, 0.0);
  }
  EXPECT_EQ(s.findFrame("pointer_tip")->parent, "pointer");
  EXPECT_EQ(s.findFrame("pointer_tip")->kind, FrameConfig::Kind::Static);
  EXPECT_EQ(s.findFrame("us_image")->parent, "us_probe");
  EXPECT_EQ(s.findFrame("ct")->parent, "patient_ref");
  EXPECT_TRUE(s.findStaticEdge("ct")->placeholder);
  EXPECT_TRUE(s.findStaticEdge("ct")->rotation().isApprox(Mat3::Identity()));
  const WatchConfig* w = s.findWatch("pointer_tip_in_ct");
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->target, "ct");
  EXPECT_EQ(w->source, "pointer_tip");
  EXPECT_EQ(w->point, Vec3::Zero());
  EXPECT_DOUBLE_EQ(w->confidence, 0.95);
  EXPECT_EQ(w->mode, WatchMode::OnUpdate);
  EXPECT_DOUBLE_EQ(s.bound_sigmas, 3.0);
  EXPECT_FALSE(s.calibration_file.empty());
  EXPECT_NE(s.calibration_file.front(), '~');
  EXPECT_FALSE(describeScene(s).empty());
}

TEST(SceneConfig, ParsesEveryFieldOfAMinimalScene) {
  const std::string yaml = kRoot + kBody +
                           "  - frame: probe\n    parent: tracker\n    topic: /p\n"
                           "    message_type: PoseWithCovarianceStamped\n    max_age: 0.25\n    unit_scale: 0.001\n"
                           "    frame_id: ndi\n    error_model: {type: message}\n"
                           "static_edges:\n"
                           "  - parent: pointer\n    child: tip\n    translation: [0.01, 0.02, -0.15]\n"
                           "    rpy: [0.0, 0.0, 1.5707963267948966]\n"
                           "    covariance: [1e-8,0,0,0,0,0, 0,1e-8,0,0,0,0, 0,0,1e-8,0,0,0, 0,0,0,0,0,0, 0,0,0,0,0,0, "
                           "0,0,0,0,0,0]\n    bounds: [0.001, 0.001, 0.001, 0, 0, 0]\n"
                           "watches:\n  - name: tip_in_tracker\n    target: tracker\n    source: tip\n"
                           "    point: [0.001, 0, 0]\n    confidence: 0.99\n    mode: rate\n    rate: 20\n"
                           "calibration_file: calib.yaml\nbound_sigmas: 2.5\n"
                           "interpolation: {max_gap: 0.2, extrapolation_tolerance: 0.01, max_rotation_warning: 0.3, "
                           "buffer_duration: 5}\n";
  const SceneConfig s = parseSceneConfig(yaml, "scene", "/base");
  const auto* pointer = s.findTrackedBody("pointer");
  ASSERT_NE(pointer, nullptr);
  EXPECT_NEAR(pointer->error_model.covariance(0, 0), 4e-8, 1e-20);
  EXPECT_NEAR(pointer->error_model.covariance(5, 5), 1e-6, 1e-18);
  EXPECT_DOUBLE_EQ(pointer->max_age, 0.2);  // default
  const auto* probe = s.findTrackedBody("probe");
  ASSERT_NE(probe, nullptr);
  EXPECT_EQ(probe->message_type, TrackerMessageType::PoseWithCovarianceStamped);
  EXPECT_EQ(probe->error_model.type, BodyErrorModelType::Message);
  EXPECT_DOUBLE_EQ(probe->unit_scale, 0.001);
  EXPECT_DOUBLE_EQ(probe->max_age, 0.25);
  EXPECT_EQ(probe->frame_id, "ndi");
  const auto* tip = s.findStaticEdge("tip");
  ASSERT_NE(tip, nullptr);
  EXPECT_TRUE(tip->translation().isApprox(Vec3(0.01, 0.02, -0.15)));
  EXPECT_NEAR((tip->rotation() * Vec3::UnitX() - Vec3::UnitY()).norm(), 0.0, 1e-12);  // yaw 90 deg
  EXPECT_NEAR(tip->covariance()(2, 2), 1e-8, 1e-20);
  ASSERT_TRUE(tip->bounds.has_value());
  EXPECT_DOUBLE_EQ((*tip->bounds)(0), 0.001);
  const auto* w = s.findWatch("tip_in_tracker");
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->mode, WatchMode::Rate);
  EXPECT_DOUBLE_EQ(w->rate, 20.0);
  EXPECT_DOUBLE_EQ(w->confidence, 0.99);
  EXPECT_EQ(s.calibration_file, "/base/calib.yaml");
  EXPECT_DOUBLE_EQ(s.bound_sigmas, 2.5);
  EXPECT_DOUBLE_EQ(s.interpolation.max_gap, 0.2);
  EXPECT_DOUBLE_EQ(s.interpolation.buffer_duration, 5.0);
}

TEST(SceneConfig, QuaternionIsXyzwAndNearUnitIsNormalised) {
  // 90 deg about z: (x, y, z, w) = (0, 0, sin 45, cos 45), written with 4 digits (norm 0.99999).
  const SceneConfig s = parseSceneConfig(
      kRoot + "static_edges:\n  - {parent: tracker, child: a, quaternion: [0, 0, 0.7071, 0.7071]}\n", "scene");
  const Mat3& R = s.findStaticEdge("a")->rotation();
  EXPECT_NEAR((R * Vec3::UnitX() - Vec3::UnitY()).norm(), 0.0, 1e-12);
  EXPECT_NEAR((R.transpose() * R - Mat3::Identity()).norm(), 0.0, 1e-12);
}

TEST(SceneConfig, MarkerFleSigmaAndPerMarkerCovariance) {
  const std::string head = kRoot +
                           "tracked_bodies:\n  - frame: b\n    parent: tracker\n    topic: /b\n    error_model:\n"
                           "      type: markers\n      markers: [[0,0,0],[0.05,0,0],[0,0.05,0],[0.03,0.04,0.01]]\n";
  const SceneConfig a = parseSceneConfig(head + "      fle_sigma: 0.0001\n", "scene");
  EXPECT_NEAR(a.tracked_bodies[0].error_model.marker_covariances[2](1, 1), 1e-8, 1e-20);
  EXPECT_NEAR(a.tracked_bodies[0].error_model.fle_rms, std::sqrt(3.0) * 1e-4, 1e-15);
  const SceneConfig b = parseSceneConfig(
      head + "      marker_covariances: [[1e-8,0,0,0,1e-8,0,0,0,4e-8], [1e-8,0,0,0,1e-8,0,0,0,4e-8], "
             "[1e-8,0,0,0,1e-8,0,0,0,4e-8], [1e-8,0,0,0,1e-8,0,0,0,4e-8]]\n",
      "scene");
  EXPECT_NEAR(b.tracked_bodies[0].error_model.marker_covariances[3](2, 2), 4e-8, 1e-20);
  EXPECT_NEAR(b.tracked_bodies[0].error_model.fle_rms, std::sqrt(6e-8), 1e-15);
}

TEST(SceneConfig, RefusesUnknownParent) {
  expectRefused(kRoot + "static_edges:\n  - {parent: trackr, child: a}\n",
                {"static edge 'trackr -> a'", "unknown parent 'trackr'"});
  expectRefused("frames: [tracker]\ntracked_bodies:\n  - frame: pointer\n    parent: camera\n    topic: /p\n"
                "    error_model: {type: fixed, sigmas: [0,0,0,0,0,0]}\n",
                {"tracked body 'pointer'", "unknown parent 'camera'"});
}

TEST(SceneConfig, RefusesDuplicateFrame) {
  expectRefused("frames:\n  - name: tracker\n  - name: tracker\n", {"frame 'tracker'", "duplicate frame"});
  expectRefused(kRoot + kBody + "static_edges:\n  - {parent: tracker, child: pointer}\n",
                {"static edge 'tracker -> pointer'", "frame 'pointer' already has parent 'tracker'",
                 "tracked body 'pointer'"});
}

TEST(SceneConfig, RefusesLoop) {
  expectRefused("static_edges:\n  - {parent: a, child: b}\n  - {parent: b, child: a}\n", {"static edge", "closes a loop", "b -> a -> b"});
  expectRefused(kRoot + "static_edges:\n  - {parent: c, child: c}\n", {"static edge 'c -> c'", "own parent"});
}

TEST(SceneConfig, RefusesParentThatDisagreesWithTheEdge) {
  expectRefused(kRoot + "  - {name: pointer, parent: ct}\n  - name: ct\n" + kBody,
                {"frame 'pointer'", "parent 'ct' disagrees with tracked body 'pointer'"});
  expectRefused(kRoot + "  - {name: lonely, parent: tracker}\n",
                {"frame 'lonely'", "no tracked body or static edge"});
}

TEST(SceneConfig, RefusesBadCovariance) {
  // Not symmetric.
  expectRefused(kRoot + "static_edges:\n  - parent: tracker\n    child: a\n    covariance: [1,2,0,0,0,0, 0,1,0,0,0,0, "
                        "0,0,1,0,0,0, 0,0,0,1,0,0, 0,0,0,0,1,0, 0,0,0,0,0,1]\n",
                {"static edge 'tracker -> a'", "bad covariance", "not symmetric"});
  // Not PSD.
  expectRefused(kRoot + "tracked_bodies:\n  - frame: pointer\n    parent: tracker\n    topic: /p\n"
                        "    error_model:\n      type: fixed\n      covariance: [1,0,0,0,0,0, 0,-1,0,0,0,0, "
                        "0,0,1,0,0,0, 0,0,0,1,0,0, 0,0,0,0,1,0, 0,0,0,0,0,1]\n",
                {"tracked body 'pointer'", "bad covariance", "positive semi-definite"});
  // Wrong size, negative sigma, NaN.
  expectRefused(kRoot + "static_edges:\n  - {parent: tracker, child: a, covariance: [1, 0, 0]}\n",
                {"static edge 'tracker -> a'", "'covariance' must have 36 numbers"});
  expectRefused(kRoot + "static_edges:\n  - {parent: tracker, child: a, sigmas: [0.001, -1, 0, 0, 0, 0]}\n",
                {"static edge 'tracker -> a'", "'sigmas'[1] must be >= 0"});
  expectRefused(kRoot + "static_edges:\n  - {parent: tracker, child: a, sigmas: [.nan, 0, 0, 0, 0, 0]}\n",
                {"static edge 'tracker -> a'", "must be finite"});
  // Per-marker covariance.
  expectRefused(kRoot + "tracked_bodies:\n  - frame: b\n    parent: tracker\n    topic: /b\n    error_model:\n"
                        "      type: markers\n      markers: [[0,0,0],[0.05,0,0],[0,0.05,0]]\n"
                        "      marker_covariances: [[1,0,0,0,1,0,0,0,1],[1,0,0,0,1,0,0,0,1],[1,0,0,0,-1,0,0,0,1]]\n",
                {"tracked body 'b'", "marker_covariances'[2]", "positive semi-definite"});
}

TEST(SceneConfig, RefusesUnknownMessageType) {
  std::string yaml = kRoot + kBody;
  yaml.replace(yaml.find("PoseStamped"), 11, "PoseTwist");
  expectRefused(yaml, {"scene: tracked body 'pointer': unknown message type 'PoseTwist' (expected PoseStamped, "
                       "TransformStamped, PoseWithCovarianceStamped or PoseArray)"});
}

TEST(SceneConfig, RefusesMessageErrorModelWithoutCovarianceMessage) {
  expectRefused(kRoot + "tracked_bodies:\n  - {frame: b, parent: tracker, topic: /b, message_type: PoseStamped, "
                        "error_model: {type: message}}\n",
                {"tracked body 'b'", "PoseWithCovarianceStamped"});
}

TEST(SceneConfig, RefusesBadErrorModel) {
  expectRefused(kRoot + "tracked_bodies:\n  - {frame: b, parent: tracker, topic: /b, error_model: {type: magic}}\n",
                {"tracked body 'b': error_model", "unknown type 'magic'"});
  expectRefused(kRoot + "tracked_bodies:\n  - {frame: b, parent: tracker, topic: /b}\n",
                {"tracked body 'b'", "error_model"});
  expectRefused(kRoot + "tracked_bodies:\n  - frame: b\n    parent: tracker\n    topic: /b\n    error_model:\n"
                        "      type: markers\n      markers: [[0,0,0],[0.05,0,0],[0.1,0,0]]\n      fle_rms: 0.00025\n",
                {"tracked body 'b'", "collinear"});
  expectRefused(kRoot + "tracked_bodies:\n  - frame: b\n    parent: tracker\n    topic: /b\n    error_model:\n"
                        "      type: markers\n      markers: [[0,0,0],[0.05,0,0]]\n      fle_rms: 0.00025\n",
                {"tracked body 'b'", "at least 3 markers"});
  expectRefused(kRoot + "tracked_bodies:\n  - frame: b\n    parent: tracker\n    topic: /b\n    error_model:\n"
                        "      type: markers\n      markers: [[0,0,0],[0.05,0,0],[0,0.05,0]]\n      fle_rms: 0\n",
                {"tracked body 'b'", "'fle_rms' must be > 0"});
}

TEST(SceneConfig, RefusesBadConfidence) {
  for (const char* c : {"0", "1", "1.5", "-0.2", "abc"}) {
    expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: tracker, source: pointer, confidence: " + c + "}\n",
                  {"watch 'w'", "confidence"});
  }
}

TEST(SceneConfig, RefusesBadWatch) {
  expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: ct, source: pointer}\n",
                {"watch 'w'", "unknown target frame 'ct'"});
  expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: tracker, source: tip}\n",
                {"watch 'w'", "unknown source frame 'tip'"});
  expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: tracker, source: pointer, mode: sometimes}\n",
                {"watch 'w'", "unknown mode 'sometimes'"});
  expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: tracker, source: pointer, mode: rate}\n",
                {"watch 'w'", "rate"});
  expectRefused(kRoot + kBody + "watches:\n  - {name: w, target: tracker, source: pointer}\n"
                                "  - {name: w, target: pointer, source: tracker}\n",
                {"watch 'w'", "duplicate watch"});
  expectRefused(kRoot + kBody + "watches:\n  - {name: 'bad name', target: tracker, source: pointer}\n",
                {"watch 'bad name'", "invalid watch name"});
}

TEST(SceneConfig, RefusesNonUnitQuaternion) {
  expectRefused(kRoot + "static_edges:\n  - {parent: tracker, child: a, quaternion: [0, 0, 0, 2]}\n",
                {"static edge 'tracker -> a'", "quaternion (x y z w) is not unit", "norm 2"});
  expectRefused(kRoot + "static_edges:\n  - {parent: tracker, child: a, quaternion: [0, 0, 0, 1], rpy: [0, 0, 0]}\n",
                {"static edge 'tracker -> a'", "either 'quaternion' or 'rpy'"});
}

TEST(SceneConfig, RefusesNegativeMaxAgeAndBadScale) {
  std::string yaml = kRoot + kBody + "    max_age: -0.1\n";
  expectRefused(yaml, {"tracked body 'pointer'", "max_age must be > 0"});
  // max_age 0 used to mean "never stale": refused, a body that never goes stale hides a dead tracker.
  expectRefused(kRoot + kBody + "    max_age: 0\n", {"tracked body 'pointer'", "max_age must be > 0"});
  yaml = kRoot + kBody + "    unit_scale: 0\n";
  expectRefused(yaml, {"tracked body 'pointer'", "unit_scale must be > 0"});
}

TEST(SceneConfig, RefusesUnknownKeysAndMissingKeys) {
  expectRefused(kRoot + kBody + "    max_agee: 0.1\n", {"tracked body 'pointer'", "unknown key 'max_agee'"});
  expectRefused(kRoot + "tracked_bodies:\n  - {frame: b, parent: tracker, error_model: {type: message}}\n",
                {"tracked body 'b'", "missing required key 'topic'"});
  expectRefused(kRoot + "colour: red\n", {"top level", "unknown key 'colour'"});
  expectRefused(kRoot + "bound_sigmas: 0\n", {"bound_sigmas", "must be > 0"});
  expectRefused(kRoot + "interpolation: {max_gap: -1}\n", {"interpolation", "max_gap"});
}

TEST(SceneConfig, ReportsLineNumbersAndSyntaxErrors) {
  try {
    parseSceneConfig(kRoot + kBody + "    max_age: -0.1\n", "scene");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("(line 11)"), std::string::npos) << e.what();
  }
  expectRefused("frames: [tracker\n", {"YAML syntax error", "line"});
  try {
    loadSceneConfigFile("/nonexistent/scene.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/scene.yaml"), std::string::npos);
  }
}

TEST(SceneConfig, ValidateRechecksAModifiedScene) {
  SceneConfig s = parseSceneConfig(kRoot + kBody + "static_edges:\n  - {parent: pointer, child: tip}\n", "scene");
  validateSceneConfig(s);
  StaticEdge loop;
  loop.parent = "tip";
  loop.child = "tracker";
  s.static_edges.push_back(loop);
  EXPECT_THROW(validateSceneConfig(s), ConfigError);
}

TEST(SceneConfig, ResolvesPaths) {
  EXPECT_EQ(resolveConfigPath("", "/a"), "");
  EXPECT_EQ(resolveConfigPath("/abs/c.yaml", "/a"), "/abs/c.yaml");
  EXPECT_EQ(resolveConfigPath("c.yaml", "/a"), "/a/c.yaml");
  EXPECT_EQ(resolveConfigPath("c.yaml", ""), "c.yaml");
  const char* home = std::getenv("HOME");
  if (home) {
    EXPECT_EQ(resolveConfigPath("~/x/c.yaml", "/a"), std::string(home) + "/x/c.yaml");
  }
}

TEST(SceneConfig, EveryShippedSceneParses) {
  // config/*.yaml are what users start from (the default scene and the driver profiles): all must load.
  int parsed = 0;
  for (const char* name : {"default_scene.yaml", "plus_scene.yaml", "ndi_crtk.yaml", "atracsys_crtk.yaml",
                           "polaris_posearray.yaml"}) {
    const SceneConfig s = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/" + name);
    EXPECT_FALSE(s.tracked_bodies.empty()) << name;
    ++parsed;
  }
  EXPECT_EQ(parsed, 5);
  const SceneConfig polaris = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/polaris_posearray.yaml");
  EXPECT_EQ(polaris.tracked_bodies[1].message_type, TrackerMessageType::PoseArray);
  EXPECT_EQ(polaris.tracked_bodies[1].index, 1);
  const SceneConfig atracsys = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/atracsys_crtk.yaml");
  EXPECT_EQ(atracsys.tracked_bodies[1].fit_error_topic, "/atracsys/Pointer/registration_error");
}
