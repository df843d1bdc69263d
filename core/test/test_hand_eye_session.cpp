// Hand-eye through the session (CONVENTIONS.md section 9; doc/robot.md): poses by stamp from the graph (the robot's
// joint edges and the tracked marker at one time), a pose whose marker is not fresh at its stamp refused by name, X
// and Y recovered within their covariance, stored in one write (the marker's kinematic twin under the hand and the
// robot's base under the tracker, replacing the placeholder) that a restart keeps.
#include <gtest/gtest.h>

#include <random>

#include "session_test_helpers.h"
#include "surgnav/core/calibration_file.h"
#include "surgnav/core/errors.h"

using namespace surgnav;
using namespace surgnav::session_test;

namespace {

/// The marker's stated error: by default what the fixture's noise is (0.2 mm, 1 mrad).
/// joint_errors: more lines of the chain's joint_errors.
std::string robotScene(const std::string& marker_sigmas = "[2e-4, 2e-4, 2e-4, 1e-3, 1e-3, 1e-3]",
                       const std::string& joint_errors = "") {
  return std::string(R"(
frames: [tracker]
tracked_bodies:
  - {frame: arm_marker, parent: tracker, topic: /marker, max_age: 0.1,
     error_model: {type: fixed, sigmas: )") + marker_sigmas + R"(}}
kinematic_chains:
  - name: arm
    parent: tracker
    urdf_file: )" + SURGNAV_SOURCE_DIR + R"(/config/urdf/surgnav_arm6.urdf
    root_link: base_link
    tip_link: probe_tip
    joint_states_topic: /arm/joint_states
    max_age: 0.1
    placeholder: true
    joint_errors:
      shoulder_pan_joint: {sigma_position: 0.0002}
)" + joint_errors;
}

const std::vector<std::string> kJoints = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
// The truth: the robot base in the tracker (Y^-1) and the marker on tool0 (X).
const RigidPose kTrackerBase{matrixFromRpy(0.02, -0.03, 3.05), Vec3(0.6, -0.15, -1.6)};
const RigidPose kToolMarker{matrixFromRpy(0.3, -0.2, 0.5), Vec3(0.02, -0.03, 0.08)};

struct RobotFixture {
  explicit RobotFixture(const std::string& path, const std::string& scene = robotScene())
      : session(parseSceneConfig(scene, "robot scene"), path, rec) {
    session.start();
  }
  /// One joint state and (unless `hide_marker`) one marker sample at t, with tracker noise on the marker.
  void pose(Stamp t, const std::vector<double>& q, std::mt19937& rng, bool hide_marker = false) {
    session.ingestJointState(0, t, kJoints, q, t);
    if (hide_marker) return;
    const RigidPose T_base_tool = session.graph().lookup("base_link", "tool0", t).T_target_source.pose();
    RigidPose T = kTrackerBase * T_base_tool * kToolMarker;
    std::normal_distribution<double> n(0.0, 1.0);
    T.R = expSO3(1e-3 * Vec3(n(rng), n(rng), n(rng))) * T.R;
    T.t += 2e-4 * Vec3(n(rng), n(rng), n(rng));
    session.ingest(0, message("tracker", t, T));
  }
  Recorder rec;
  NavigationSession session;
};

std::vector<double> configuration(std::mt19937& rng) {
  std::uniform_real_distribution<double> a(-0.8, 0.8);
  return {a(rng), -1.2 + 0.5 * a(rng), 1.4 + 0.4 * a(rng), -1.0 + a(rng), 1.2 * a(rng), 1.5 * a(rng)};
}

double mahalanobis(const UncertainTransform& estimate, const RigidPose& truth) {
  Vec6 m;
  m << truth.t - estimate.translation(), logSO3(truth.R * estimate.rotation().transpose());
  return m.dot(estimate.messageCovariance().ldlt().solve(m));
}

}  // namespace

TEST(HandEyeSession, ByStampsRecoversStoresAndRestartsAndRefusesAStaleMarker) {
  TempDir dir;
  const std::string path = dir.path + "/calibration.yaml";
  std::mt19937 rng(21);
  HandEyeReply reply;
  {
    RobotFixture f(path);
    HandEyeRequest req;
    req.base_frame = "base_link";
    req.hand_frame = "tool0";
    req.sensor_frame = "tracker";
    req.target_frame = "arm_marker";
    req.store = true;
    for (int i = 0; i < 16; ++i) {
      const Stamp t = Stamp(200.0 + 0.5 * i);
      // Pose 7: the marker was not seen at this pose (its last sample is the previous pose's, 0.5 s old).
      f.pose(t, configuration(rng), rng, /*hide_marker=*/i == 7);
      req.stamps.push_back(t);
    }
    reply = f.session.calibrateHandEye(req, "/test");
    // The residuals agree with the stated errors (0.2 mm and 1 mrad, as the noise is): plausible.
    EXPECT_GT(reply.plausibility, 0.0);
    EXPECT_LT(reply.plausibility, reply.plausibility_limit);
    ASSERT_EQ(reply.refused.size(), 1u);
    EXPECT_NE(reply.refused[0].find("pose 7"), std::string::npos) << reply.refused[0];
    EXPECT_NE(reply.refused[0].find("'arm_marker'"), std::string::npos) << reply.refused[0];
    EXPECT_TRUE(reply.stored);
    EXPECT_EQ(reply.x_child_frame, "arm_marker_kinematic");  // the marker is tracked: its kinematic twin
    const double d2x = mahalanobis(reply.result.hand_to_target, kToolMarker);
    const double d2y = mahalanobis(reply.result.base_to_sensor, kTrackerBase.inverse());
    std::printf("[ hand-eye ] X %.2f mm, Y %.2f mm from the truth; d2 %.2f and %.2f (6 dof)\n",
                (reply.result.hand_to_target.translation() - kToolMarker.t).norm() * 1e3,
                (reply.result.base_to_sensor.translation() - kTrackerBase.inverse().t).norm() * 1e3, d2x, d2y);
    EXPECT_LT(d2x, chi2inv(0.999, 6));
    EXPECT_LT(d2y, chi2inv(0.999, 6));
    // The chain through the base is calibrated now, and the marker's twin agrees with the tracked marker.
    const Stamp t = req.stamps.back();
    const LookupResult twin = f.session.graph().lookup("tracker", "arm_marker_kinematic", t);
    const LookupResult marker = f.session.graph().lookup("tracker", "arm_marker", t);
    EXPECT_LT((twin.T_target_source.translation() - marker.T_target_source.translation()).norm(), 2e-3);
  }
  // Both edges in the file; a restart applies them.
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.find("base_link"), nullptr);
  ASSERT_NE(file.find("arm_marker_kinematic"), nullptr);
  EXPECT_EQ(file.find("base_link")->parent, "tracker");
  EXPECT_EQ(file.find("arm_marker_kinematic")->parent, "tool0");
  RobotFixture again(path);
  EXPECT_EQ(again.session.graph().edgeKind("base_link"), EdgeKind::Static);  // the placeholder is gone
  const LookupResult base = again.session.graph().lookup("tracker", "base_link");
  EXPECT_LT((base.T_target_source.translation() - reply.result.base_to_sensor.inverse().translation()).norm(), 1e-12);
}

TEST(HandEyeSession, RefusalsAreNamed) {
  TempDir dir;
  RobotFixture f(dir.path + "/calibration.yaml");
  HandEyeRequest req;
  req.base_frame = "base_link";
  req.hand_frame = "tool0";
  req.sensor_frame = "tracker";
  req.target_frame = "arm_marker";
  auto refused = [&](const std::string& part) {
    try {
      f.session.calibrateHandEye(req, "/test");
      ADD_FAILURE() << "accepted; expected: " << part;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  refused("give the poses either by 'stamps'");
  req.hand_poses = {RigidPose(), RigidPose()};
  req.sensor_poses = {RigidPose()};
  refused("'hand_poses' and 'sensor_poses' differ in size");
  // Two poses about one axis: too few and too little spread, said by the solver.
  req.sensor_poses = {RigidPose(), RigidPose{expSO3(Vec3(0, 0, 0.5)), Vec3::Zero()}};
  req.hand_poses = {RigidPose(), RigidPose{expSO3(Vec3(0, 0, 0.5)), Vec3::Zero()}};
  refused("calibrate_hand_eye");
  // Stamps with nothing buffered: every pose refused, and the error says why.
  req.hand_poses.clear();
  req.sensor_poses.clear();
  req.stamps = {Stamp(1.0), Stamp(2.0), Stamp(3.0), Stamp(4.0), Stamp(5.0), Stamp(6.0)};
  refused("refused by their stamps");
}

TEST(HandEyeSession, ResidualsThatContradictTheStatedErrorsAreNotStoredUnlessForced) {
  // The marker claims 20 um and 0.1 mrad while it measures with 0.2 mm and 1 mrad: the residuals say so.
  TempDir dir;
  const std::string path = dir.path + "/calibration.yaml";
  RobotFixture f(path, robotScene("[2e-5, 2e-5, 2e-5, 1e-4, 1e-4, 1e-4]"));
  std::mt19937 rng(22);
  HandEyeRequest req;
  req.base_frame = "base_link";
  req.hand_frame = "tool0";
  req.sensor_frame = "tracker";
  req.target_frame = "arm_marker";
  req.store = true;
  for (int i = 0; i < 16; ++i) {
    const Stamp t = Stamp(200.0 + 0.5 * i);
    f.pose(t, configuration(rng), rng);
    req.stamps.push_back(t);
  }
  try {
    f.session.calibrateHandEye(req, "/test");
    ADD_FAILURE() << "stored a hand-eye whose residuals contradict the stated errors";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("contradict"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("chi2inv(0.999, 84)"), std::string::npos) << e.what();  // 6 x 16 - 12
  }
  EXPECT_EQ(f.session.graph().edgeKind("base_link"), EdgeKind::Placeholder);  // nothing written
  req.force = true;
  const HandEyeReply forced = f.session.calibrateHandEye(req, "/test");
  EXPECT_TRUE(forced.stored);
  EXPECT_GT(forced.plausibility, forced.plausibility_limit);
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.find("base_link"), nullptr);
  EXPECT_NE(file.find("base_link")->provenance.note.find("force"), std::string::npos);
}

TEST(HandEyeSession, TheRobotModelsFixedErrorsAreInTheCovariance) {
  // The elbow's and wrist 1's link lengths known to 0.3 mm: the true robot differs from the URDF by one draw of that,
  // fixed for the run. The fit absorbs the draw into X and Y and the residuals never show it; with the covariance
  // from the residuals alone Y's 95 % ellipsoid held its true error in 6 of these 30 runs (X in 26).
  const std::string errors = "      elbow_joint: {sigma_origin: [0, 0, 3e-4, 0, 0, 0]}\n"
                             "      wrist_1_joint: {sigma_origin: [0, 0, 3e-4, 0, 0, 0]}\n";
  TempDir dir;
  const int runs = 30;
  int inside_x = 0, inside_y = 0;
  for (int k = 0; k < runs; ++k) {
    RobotFixture f(dir.path + "/c" + std::to_string(k) + ".yaml", robotScene("[2e-4, 2e-4, 2e-4, 1e-3, 1e-3, 1e-3]", errors));
    std::mt19937 rng(300 + k);
    std::normal_distribution<double> n(0.0, 1.0);
    const RigidPose L1{Mat3::Identity(), Vec3(0, 0, 3e-4 * n(rng))}, L2{Mat3::Identity(), Vec3(0, 0, 3e-4 * n(rng))};
    HandEyeRequest req;
    req.base_frame = "base_link";
    req.hand_frame = "tool0";
    req.sensor_frame = "tracker";
    req.target_frame = "arm_marker";
    for (int i = 0; i < 16; ++i) {
      const Stamp t = Stamp(200.0 + 0.5 * i);
      f.session.ingestJointState(0, t, kJoints, configuration(rng), t);
      auto look = [&](const char* a, const char* b) { return f.session.graph().lookup(a, b, t).T_target_source.pose(); };
      // The true hand: each origin error on the left of its joint's nominal edge, in the parent link (t* = t + dt).
      RigidPose T = kTrackerBase * look("base_link", "upper_arm_link") * L1 * look("upper_arm_link", "forearm_link") *
                    L2 * look("forearm_link", "tool0") * kToolMarker;
      T.R = expSO3(1e-3 * Vec3(n(rng), n(rng), n(rng))) * T.R;
      T.t += 2e-4 * Vec3(n(rng), n(rng), n(rng));
      f.session.ingest(0, message("tracker", t, T));
      req.stamps.push_back(t);
    }
    const HandEyeReply reply = f.session.calibrateHandEye(req, "/test");
    if (k == 0) {
      EXPECT_NE(reply.message.find("fixed errors add"), std::string::npos) << reply.message;
    }
    inside_x += mahalanobis(reply.result.hand_to_target, kToolMarker) < chi2inv(0.95, 6);
    inside_y += mahalanobis(reply.result.base_to_sensor, kTrackerBase.inverse()) < chi2inv(0.95, 6);
  }
  std::printf("[ hand-eye ] fixed link errors: X inside its 95 %% ellipsoid in %d, Y in %d of %d runs\n", inside_x,
              inside_y, runs);
  EXPECT_GE(inside_x, 25);
  EXPECT_GE(inside_y, 25);
}
