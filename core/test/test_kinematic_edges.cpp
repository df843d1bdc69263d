// Kinematic chains in the frame graph (kinematic_edges.h): lookups through joint edges equal the chain's own
// composition, joint readings follow the time rules of tracked edges, and bad readings are named.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_graph.h"

using namespace surgnav;

namespace {

std::string sceneText(const std::string& extra = "") {
  return std::string(R"(
frames: [tracker]
kinematic_chains:
  - name: arm
    parent: tracker
    urdf_file: )") + SURGNAV_SOURCE_DIR + R"(/config/urdf/surgnav_arm6.urdf
    root_link: base_link
    tip_link: probe_tip
    joint_states_topic: /arm/joint_states
    max_age: 0.1
    translation: [0.5, -0.2, -1.0]
    rpy: [0.0, 0.0, 1.2]
    sigmas: [0.0005, 0.0005, 0.0005, 0.001, 0.001, 0.001]
    joint_errors:
      shoulder_pan_joint: {sigma_position: 0.0005}
      shoulder_lift_joint: {sigma_position: 0.0005, sigma_origin: [0.0002, 0, 0, 0, 0, 0]}
      elbow_joint: {sigma_position: 0.0005, sigma_origin: [0.0002, 0.0001, 0, 0.0005, 0, 0]}
      wrist_1_joint: {sigma_position: 0.001}
      wrist_2_joint: {sigma_position: 0.001}
      wrist_3_joint: {sigma_position: 0.001}
)" + extra;
}

const std::vector<std::string> kJoints = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};

struct Fixture {
  Fixture() : scene(parseSceneConfig(sceneText(), "scene")), graph(buildFrameGraph(scene, true, &chains)) {
    graph->setCurrentTime(10.0);
  }
  SceneConfig scene;
  std::vector<std::shared_ptr<KinematicChainEdges>> chains;
  std::unique_ptr<FrameGraph> graph;
};

std::vector<double> q(double s) { return {0.1 * s, -0.8 + 0.05 * s, 1.1, -0.3, 0.4 * s, 0.2}; }

}  // namespace

TEST(KinematicEdges, SceneDeclaresEveryLinkAsAJointFrame) {
  Fixture f;
  ASSERT_EQ(f.chains.size(), 1u);
  for (const char* link : {"base_link", "shoulder_link", "wrist_3_link", "tool0", "probe_tip"}) {
    ASSERT_NE(f.scene.findFrame(link), nullptr) << link;
  }
  EXPECT_EQ(f.scene.findFrame("base_link")->kind, FrameConfig::Kind::Static);  // the attachment to the tracker
  EXPECT_EQ(f.scene.findFrame("shoulder_link")->kind, FrameConfig::Kind::Joint);
  EXPECT_EQ(f.graph->edgeKind("shoulder_link"), EdgeKind::Joint);
  EXPECT_EQ(f.graph->edgeKind("probe_tip"), EdgeKind::Joint);  // fixed joints too: the robot owns them
  EXPECT_EQ(f.graph->parentOf("base_link"), "tracker");
  EXPECT_EQ(f.graph->tryLookup("tracker", "probe_tip").status, LookupStatus::NoData);
  // A fixed-joint edge alone needs no reading.
  EXPECT_TRUE(f.graph->tryLookup("tool0", "probe_tip").ok());
}

TEST(KinematicEdges, LookupThroughTheChainEqualsTheChainComposition) {
  Fixture f;
  KinematicChainEdges& arm = *f.chains[0];
  ASSERT_EQ(arm.insert(*f.graph, 10.0, kJoints, q(1.0)), JointStateOutcome::Accepted);
  const LookupResult r = f.graph->lookup("tracker", "probe_tip", 0.0, Vec3(0.0, 0.0, 0.01));
  const UncertainTransform T_tracker_base = UncertainTransform::fromMessage(
      f.scene.findStaticEdge("base_link")->rotation(), f.scene.findStaticEdge("base_link")->translation(),
      f.scene.findStaticEdge("base_link")->covariance());
  const UncertainTransform expected = T_tracker_base * arm.chain().transform(kJoints, q(1.0));
  EXPECT_LT((r.T_target_source.rotation() - expected.rotation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((r.T_target_source.translation() - expected.translation()).norm(), 1e-12);
  EXPECT_LT((r.T_target_source.covariance() - expected.covariance()).norm(), 1e-12 * expected.covariance().norm());
  const PointErrorReport rep = pointErrorReport(expected, Vec3(0.0, 0.0, 0.01));
  EXPECT_NEAR(r.point.position.worst_case, rep.position.worst_case, 1e-12);
  EXPECT_NEAR(r.point.position.rms, rep.position.rms, 1e-12);
  EXPECT_EQ(r.stamp, Stamp(10.0));
}

TEST(KinematicEdges, ReadingsAreInterpolatedAndFollowTheTimeRules) {
  Fixture f;
  KinematicChainEdges& arm = *f.chains[0];
  ASSERT_EQ(arm.insert(*f.graph, 10.0, kJoints, q(0.0)), JointStateOutcome::Accepted);
  ASSERT_EQ(arm.insert(*f.graph, 10.02, kJoints, q(2.0)), JointStateOutcome::Accepted);
  f.graph->setCurrentTime(10.02);
  // Halfway: the joint values are the mean (linear in q).
  const LookupResult mid = f.graph->lookup("base_link", "probe_tip", 10.01);
  const UncertainTransform expected = arm.chain().transform(kJoints, q(1.0));
  EXPECT_LT((mid.T_target_source.translation() - expected.translation()).norm(), 1e-12);
  EXPECT_EQ(f.graph->tryLookup("base_link", "probe_tip", 10.05).status, LookupStatus::Extrapolation);
  f.graph->setCurrentTime(10.5);
  const LookupResult stale = f.graph->tryLookup("base_link", "probe_tip");
  EXPECT_EQ(stale.status, LookupStatus::Stale);
  EXPECT_NE(stale.message.find("joint edge"), std::string::npos) << stale.message;
  const ChainHealth h = arm.health(f.graph->now());
  EXPECT_EQ(h.status, BufferStatus::Stale);
  EXPECT_EQ(h.accepted, 2u);
}

TEST(KinematicEdges, AMissingOrNanJointIsMissingAndBadMessagesAreNamed) {
  Fixture f;
  KinematicChainEdges& arm = *f.chains[0];
  ASSERT_EQ(arm.insert(*f.graph, 10.0, kJoints, q(1.0)), JointStateOutcome::Accepted);
  // Extra joints and any order are fine.
  std::vector<std::string> names = {"gripper", "wrist_3_joint", "wrist_2_joint", "wrist_1_joint", "elbow_joint",
                                    "shoulder_lift_joint", "shoulder_pan_joint"};
  std::vector<double> values = {0.7, 0.2, 0.4, -0.3, 1.1, -0.75, 0.1};
  ASSERT_EQ(arm.insert(*f.graph, 10.01, names, values), JointStateOutcome::Accepted);
  EXPECT_TRUE(f.graph->tryLookup("tracker", "probe_tip").ok());
  // A reading without elbow_joint: MISSING, naming the joint in the chain's health.
  std::string problem;
  names.erase(names.begin() + 4);
  values.erase(values.begin() + 4);
  EXPECT_EQ(arm.insert(*f.graph, 10.02, names, values, &problem), JointStateOutcome::Lost);
  EXPECT_NE(problem.find("elbow_joint"), std::string::npos) << problem;
  const LookupResult r = f.graph->tryLookup("tracker", "probe_tip");
  EXPECT_EQ(r.status, LookupStatus::Missing);
  EXPECT_NE(r.message.find("chain 'arm'"), std::string::npos) << r.message;
  // A NaN: MISSING too; a complete reading recovers.
  std::vector<double> nan = q(1.0);
  nan[2] = std::nan("");
  EXPECT_EQ(arm.insert(*f.graph, 10.03, kJoints, nan, &problem), JointStateOutcome::Lost);
  EXPECT_NE(problem.find("elbow_joint"), std::string::npos) << problem;
  EXPECT_EQ(f.graph->tryLookup("tracker", "probe_tip").status, LookupStatus::Missing);
  EXPECT_EQ(arm.insert(*f.graph, 10.04, kJoints, q(1.0)), JointStateOutcome::Accepted);
  EXPECT_TRUE(f.graph->tryLookup("tracker", "probe_tip").ok());
  // Names and positions of different lengths; a duplicate; stamp 0; a future stamp: rejected, nothing changes.
  EXPECT_EQ(arm.insert(*f.graph, 10.05, kJoints, {0.1, 0.2}, &problem), JointStateOutcome::Rejected);
  EXPECT_NE(problem.find("6"), std::string::npos) << problem;
  // 1e5 joints: refused before they are copied and sorted (they stalled every body on the tracker thread).
  std::vector<std::string> many(100000);
  for (std::size_t i = 0; i < many.size(); ++i) many[i] = "j" + std::to_string(i);
  EXPECT_EQ(arm.insert(*f.graph, 10.05, many, std::vector<double>(many.size(), 0.0), &problem),
            JointStateOutcome::Rejected);
  EXPECT_NE(problem.find("more than the 1000"), std::string::npos) << problem;
  EXPECT_EQ(arm.insert(*f.graph, 0.0, kJoints, q(1.0), &problem), JointStateOutcome::Rejected);
  EXPECT_EQ(arm.insert(*f.graph, 99.0, kJoints, q(1.0), &problem), JointStateOutcome::Rejected);
  EXPECT_NE(problem.find("ahead of the clock"), std::string::npos) << problem;
  EXPECT_TRUE(f.graph->tryLookup("tracker", "probe_tip").ok());
  EXPECT_EQ(arm.health(f.graph->now()).rejected, 4u);
  EXPECT_EQ(arm.health(f.graph->now()).lost, 2u);
}

TEST(KinematicEdges, ContinuousJointsInterpolateTheShortWay) {
  // planar3's joint3 is continuous: from +3.1 to -3.1 rad is 0.083 rad the short way, not 6.2 rad.
  const std::string yaml = std::string(R"(
frames: [world]
kinematic_chains:
  - {name: planar, parent: world, urdf_file: )") + SURGNAV_SOURCE_DIR + R"(/test/data/urdf/planar3.urdf,
     root_link: base, tip_link: tool, joint_states_topic: /planar/joint_states}
)";
  const SceneConfig scene = parseSceneConfig(yaml, "scene");
  std::vector<std::shared_ptr<KinematicChainEdges>> chains;
  const auto graph = buildFrameGraph(scene, true, &chains);
  graph->setCurrentTime(1.0);
  const std::vector<std::string> names = {"joint1", "joint2", "joint3"};
  chains[0]->insert(*graph, 1.0, names, {0.0, 0.0, 3.1});
  chains[0]->insert(*graph, 1.1, names, {0.0, 0.0, -3.1});
  const LookupResult a = graph->lookup("link2", "link3", 1.05);
  EXPECT_NEAR(std::abs(logSO3(a.T_target_source.rotation()).z()), M_PI, 1e-9);  // passes through pi, not 0
}

TEST(KinematicEdges, AJointBeyondItsUrdfLimitsMakesTheChainOutOfLimits) {
  // CONVENTIONS.md section 9: the elbow's URDF limits are +-3.1416 rad; a driver sending degrees as radians puts it at
  // 63 rad. Beyond the limit by less than limit_tolerance (0.01 rad by default) is a reading; by more, refused.
  Fixture f;
  KinematicChainEdges& arm = *f.chains[0];
  ASSERT_EQ(arm.insert(*f.graph, 10.0, kJoints, q(1.0)), JointStateOutcome::Accepted);
  std::vector<double> inside = q(1.0);
  inside[2] = 3.1416 + 0.009;
  ASSERT_EQ(arm.insert(*f.graph, 10.01, kJoints, inside), JointStateOutcome::Accepted);
  EXPECT_TRUE(f.graph->tryLookup("tracker", "probe_tip").ok());
  std::vector<double> degrees = q(1.0);
  degrees[2] = 1.1 * 180.0 / M_PI;
  std::string problem;
  EXPECT_EQ(arm.insert(*f.graph, 10.02, kJoints, degrees, &problem), JointStateOutcome::Lost);
  EXPECT_NE(problem.find("'elbow_joint' at 63.02"), std::string::npos) << problem;
  const LookupResult latest = f.graph->tryLookup("tracker", "probe_tip");
  EXPECT_EQ(latest.status, LookupStatus::OutOfLimits);
  EXPECT_STREQ(toString(latest.status), "OUT_OF_LIMITS");
  EXPECT_NE(latest.message.find("'elbow_joint'"), std::string::npos) << latest.message;
  EXPECT_NE(latest.message.find("limit_tolerance"), std::string::npos) << latest.message;
  // At a time between a good reading and the bad one: OUT_OF_LIMITS too (never interpolated towards it).
  EXPECT_EQ(f.graph->tryLookup("tracker", "probe_tip", Stamp(10.015)).status, LookupStatus::OutOfLimits);
  // The whole reading is refused, links above the elbow too: one impossible value discredits the message.
  EXPECT_EQ(f.graph->tryLookup("tracker", "upper_arm_link").status, LookupStatus::OutOfLimits);
  // A good reading recovers; a smaller tolerance from the scene refuses what the default allowed.
  EXPECT_EQ(arm.insert(*f.graph, 10.03, kJoints, q(1.0)), JointStateOutcome::Accepted);
  EXPECT_TRUE(f.graph->tryLookup("tracker", "probe_tip").ok());
  SceneConfig strict = parseSceneConfig(sceneText(), "scene");
  strict.kinematic_chains[0].limit_tolerance = 0.001;
  std::vector<std::shared_ptr<KinematicChainEdges>> chains;
  std::unique_ptr<FrameGraph> graph = buildFrameGraph(strict, true, &chains);
  graph->setCurrentTime(10.0);
  EXPECT_EQ(chains[0]->insert(*graph, 10.0, kJoints, inside), JointStateOutcome::Lost);
}

TEST(KinematicEdges, BadChainEntriesAreNamed) {
  auto refused = [](const std::string& yaml, const std::string& needle) {
    try {
      parseSceneConfig(yaml, "scene");
      ADD_FAILURE() << "accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  const std::string base = std::string("frames: [tracker]\nkinematic_chains:\n  - {name: arm, parent: tracker, urdf_file: ") +
                           SURGNAV_SOURCE_DIR + "/config/urdf/surgnav_arm6.urdf, joint_states_topic: /js, ";
  refused(base + "root_link: base_link, tip_link: nowhere}\n", "nowhere");
  refused(base + "root_link: probe_tip, tip_link: base_link}\n", "base_link");
  refused(base + "root_link: base_link, tip_link: tool0, joint_errors: {no_joint: {sigma_position: 0.1}}}\n",
          "no_joint");
  refused(base + "root_link: base_link, tip_link: tool0, limit_tolerance: -0.1}\n", "limit_tolerance");
  refused(base + "root_link: base_link, tip_link: tool0, joint_errors: {elbow_joint: {sigma_position: -1}}}\n",
          "sigma_position");
  refused(std::string("frames: [tracker]\nkinematic_chains:\n  - {name: arm, parent: tracker, urdf_file: /nonexistent.urdf, "
                      "root_link: a, tip_link: b, joint_states_topic: /js}\n"), "nonexistent");
  refused(std::string("frames: [tracker]\nkinematic_chains:\n  - {name: arm, parent: tracker, urdf_param: /robot_description, "
                      "root_link: a, tip_link: b, joint_states_topic: /js}\n"), "urdf_param");
  refused(base + "root_link: base_link, tip_link: tool0}\ntracked_bodies:\n  - {frame: tool0, parent: tracker, topic: /t, "
                 "error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}\n", "tool0");
}
