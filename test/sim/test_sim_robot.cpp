// The simulated robot (sim_robot.h) on the shipped robot scene: the trajectory stays within the URDF limits and
// over the patient, the joint noise and the fixed errors follow the scene's sigmas (fixed seeds), and the true
// robot is the URDF with exactly the drawn errors (checked against a URDF edited by those errors, and, over
// many seeds, against the node's first-order covariance of the image point).
#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/sim/sim_robot.h"

using namespace surgnav;
using namespace surgnav::sim;

namespace {

const std::string kSceneFile = std::string(SURGNAV_SOURCE_DIR) + "/config/robot_us_scene.yaml";

struct RobotScene {
  RobotScene() : scene(loadSceneConfigFile(kSceneFile)) {
    for (const auto& c : scene.kinematic_chains) {
      if (c.name == kSimArmChainName) chain = &c;
    }
    image = scene.findStaticEdge("us_image");
    for (const auto& w : scene.watches) {
      if (w.name == "us_point_in_tracker") point = w.point;
    }
  }
  SceneConfig scene;
  const KinematicChainConfig* chain = nullptr;
  const StaticEdge* image = nullptr;
  Vec3 point = Vec3::Zero();
};

/// |L^-1 S L^-T - I| / sqrt(n): how far an empirical covariance S is from the model C = L L^T.
template <class M>
double whitenedError(const M& S, const M& C) {
  const Eigen::LLT<M> llt(C);
  const M Li = llt.matrixL().solve(M::Identity());
  return (Li * S * Li.transpose() - M::Identity()).norm() / std::sqrt(double(M::RowsAtCompileTime));
}

/// The URDF text with the origin of `joint` replaced by (t + dt, Exp(dth) R): an independent "true robot".
std::string withPerturbedOrigin(const std::string& urdf, const ChainJoint& joint, const Vec6& error) {
  const std::size_t at = urdf.find("<joint name=\"" + joint.name + "\"");
  const std::size_t begin = urdf.find("<origin", at);
  const std::size_t end = urdf.find("/>", begin);
  if (at == std::string::npos || begin == std::string::npos || end == std::string::npos) {
    throw std::runtime_error("no origin for joint " + joint.name);
  }
  const Vec3 t = joint.t_parent_joint + error.head<3>();
  const Vec3 rpy = rpyFromMatrix(expSO3(error.tail<3>()) * joint.R_parent_joint);
  std::ostringstream s;
  s << std::setprecision(17) << "<origin xyz=\"" << t.x() << " " << t.y() << " " << t.z() << "\" rpy=\"" << rpy.x()
    << " " << rpy.y() << " " << rpy.z() << "\"";
  return urdf.substr(0, begin) + s.str() + urdf.substr(end);
}

/// The robot scene with anisotropic errors everywhere: the scene's own rotation errors are isotropic, and an
/// isotropic rotation error has the same distribution in every frame, so it could not tell a rotation error applied
/// in the wrong frame (parent or child) from the right one.
struct AnisotropicRobot {
  explicit AnisotropicRobot(const RobotScene& rs) : chain(*rs.chain), image(*rs.image) {
    KinematicChain kc = *chain.chain;
    JointErrorModel e = kc.joints()[kc.jointIndex("elbow_joint")].error;
    e.sigma_origin << 0.1e-3, 0.2e-3, 0.15e-3, 0.3e-3, 0.6e-3, 0.1e-3;
    kc.setJointError("elbow_joint", e);
    e = kc.joints()[kc.jointIndex("wrist_2_joint")].error;
    e.sigma_origin << 0.05e-3, 0.0, 0.1e-3, 1.0e-3, 0.2e-3, 0.5e-3;
    kc.setJointError("wrist_2_joint", e);
    chain.chain = std::make_shared<const KinematicChain>(kc);
    Vec6 sb, si;
    sb << 0.3e-3, 0.6e-3, 0.9e-3, 0.5e-3, 1.0e-3, 2.0e-3;
    si << 0.3e-3, 0.5e-3, 0.8e-3, 4e-3, 10e-3, 20e-3;
    Mat6 C_base = sb.cwiseAbs2().asDiagonal();
    C_base(0, 4) = C_base(4, 0) = 0.5 * sb(0) * sb(4);  // correlated
    chain.attachment = StaticEdge::measured(chain.attachment.parent, chain.attachment.child,
                                            chain.attachment.rotation(), chain.attachment.translation(), C_base);
    image = StaticEdge::measured(image.parent, image.child, image.rotation(), image.translation(),
                                 Mat6(si.cwiseAbs2().asDiagonal()));
  }
  KinematicChainConfig chain;
  StaticEdge image;
};

std::string readFile(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

}  // namespace

TEST(SimArmTrajectory, StartsAtRestAndStaysWithinTheUrdfLimits) {
  const RobotScene rs;
  ASSERT_NE(rs.chain, nullptr);
  const SimArmTrajectory traj;
  const KinematicChain& kc = *rs.chain->chain;
  ASSERT_EQ(kc.movableJointNames(), SimArmTrajectory::jointNames());
  Eigen::VectorXd q, qd;
  traj.sample(0.0, q, qd);
  for (int i = 0; i < 6; ++i) {
    EXPECT_DOUBLE_EQ(q(i), traj.config().home[i]);
    EXPECT_DOUBLE_EQ(qd(i), 0.0);
  }
  std::vector<double> lo(6, 1e9), hi(6, -1e9);
  Eigen::VectorXd q_prev = q, qd_prev = qd;
  const double dt = 1e-3;
  for (double t = dt; t < 120.0; t += dt) {
    traj.sample(t, q, qd);
    for (int i = 0; i < 6; ++i) {
      const ChainJoint& j = kc.joints()[kc.jointIndex(SimArmTrajectory::jointNames()[i])];
      ASSERT_GT(j.limits.velocity, 0.0) << j.name;
      ASSERT_LE(std::abs(qd(i)), j.limits.velocity) << j.name << " at t " << t;
      ASSERT_GE(q(i), j.limits.lower) << j.name;
      ASSERT_LE(q(i), j.limits.upper) << j.name;
      // qd is the derivative of q (central difference), and neither jumps.
      ASSERT_NEAR((q(i) - q_prev(i)) / dt, 0.5 * (qd(i) + qd_prev(i)), 1e-6) << j.name << " at t " << t;
      lo[i] = std::min(lo[i], q(i));
      hi[i] = std::max(hi[i], q(i));
    }
    q_prev = q;
    qd_prev = qd;
  }
  // Every joint moves, by its amplitude.
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(hi[i] - lo[i], 2.0 * std::abs(traj.config().amplitude[i]), 1e-3) << SimArmTrajectory::jointNames()[i];
  }
  // Far within the limits: a slow sweep (< 0.07 rad/s everywhere, as sim_robot.h says).
  double max_speed = 0.0;
  for (double t = 0.0; t < 120.0; t += 0.01) max_speed = std::max(max_speed, traj.velocity(t).cwiseAbs().maxCoeff());
  EXPECT_LT(max_speed, 0.07);
}

TEST(SimArmTrajectory, HandEyePosesAreHeldStillThenTheSweepStartsFromHome) {
  const RobotScene rs;
  SimArmTrajectoryConfig c;
  c.calibration_poses = SimArmTrajectoryConfig::handEyePoses(15);
  const SimArmTrajectory traj(c);
  const SimRobot robot(*rs.chain, rs.image, 1, false, c);
  const double slot = c.calibration_move + c.calibration_hold;
  EXPECT_DOUBLE_EQ(traj.calibrationDuration(), 15 * slot + c.calibration_move);
  const KinematicChain& kc = *rs.chain->chain;
  Eigen::VectorXd q, qd, q_prev, qd_prev;
  traj.sample(0.0, q_prev, qd_prev);
  const double dt = 1e-3;
  for (double t = dt; t < traj.calibrationDuration() + 5.0; t += dt) {
    traj.sample(t, q, qd);
    for (int i = 0; i < 6; ++i) {
      const ChainJoint& j = kc.joints()[kc.jointIndex(SimArmTrajectory::jointNames()[i])];
      ASSERT_LE(std::abs(qd(i)), j.limits.velocity) << j.name << " at t " << t;
      ASSERT_GE(q(i), j.limits.lower) << j.name;
      ASSERT_LE(q(i), j.limits.upper) << j.name;
      ASSERT_NEAR((q(i) - q_prev(i)) / dt, 0.5 * (qd(i) + qd_prev(i)), 1e-4) << j.name << " at t " << t;
    }
    // Held: at the pose, at rest.
    const int k = traj.heldPose(t);
    if (k >= 0) {
      for (int i = 0; i < 6; ++i) {
        ASSERT_NEAR(q(i), c.home[i] + c.calibration_poses[k][i], 1e-12) << "pose " << k;
        ASSERT_EQ(qd(i), 0.0);
      }
    }
    q_prev = q;
    qd_prev = qd;
  }
  EXPECT_EQ(traj.heldPose(c.calibration_move + 0.5 * c.calibration_hold), 0);
  EXPECT_EQ(traj.heldPose(0.5 * c.calibration_move), -1);
  EXPECT_EQ(traj.heldPose(traj.calibrationDuration() + 1.0), -1);
  // The sweep starts at home, at rest, where the poses end.
  traj.sample(traj.calibrationDuration(), q, qd);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(q(i), c.home[i], 1e-12);
    EXPECT_NEAR(qd(i), 0.0, 1e-12);
  }
  // The hand's rotations spread over tens of degrees (hand-eye needs two axes), the probe above the patient.
  double max_angle = 0.0;
  const RigidPose home = robot.linkPose(traj.position(0.0), kSimArmMarkerLink, false);
  for (std::size_t k = 0; k < c.calibration_poses.size(); ++k) {
    const RigidPose T = robot.linkPose(traj.position(k * slot + c.calibration_move + 0.1), kSimArmMarkerLink, false);
    max_angle = std::max(max_angle, logSO3(T.R * home.R.transpose()).norm());
    const RigidPose tip = robot.linkPose(traj.position(k * slot + c.calibration_move + 0.1), "probe_tip", false);
    EXPECT_GT(tip.t.z(), -1.43) << "pose " << k;  // above the skin (z ~ -1.435), never into the patient
  }
  EXPECT_GT(max_angle, 25.0 * M_PI / 180.0);
}

TEST(SimArmTrajectory, RefusesBadConfigNamingTheField) {
  SimArmTrajectoryConfig c;
  c.period[2] = 0.0;
  try {
    SimArmTrajectory{c};
    ADD_FAILURE() << "accepted";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("elbow_joint"), std::string::npos) << e.what();
  }
  c = SimArmTrajectoryConfig();
  c.home.pop_back();
  EXPECT_THROW(SimArmTrajectory{c}, InvalidInputError);
  c = SimArmTrajectoryConfig();
  c.ramp = -1.0;
  EXPECT_THROW(SimArmTrajectory{c}, InvalidInputError);
  c = SimArmTrajectoryConfig();
  c.calibration_poses = {{0.1, 0.2}};
  EXPECT_THROW(SimArmTrajectory{c}, InvalidInputError);
  c.calibration_poses.clear();
  c.calibration_hold = 0.0;
  EXPECT_THROW(SimArmTrajectory{c}, InvalidInputError);
}

TEST(SimRobot, TheSweepStaysOnThePatientWithTheProbePointingDown) {
  const RobotScene rs;
  ASSERT_NE(rs.image, nullptr);
  const SimRobot robot(*rs.chain, rs.image, 1, false);
  const RigidPose home_tip = robot.linkPose(robot.trajectory().position(0.0), "probe_tip", false);
  EXPECT_LT((home_tip.t - Vec3(0.15, -0.15, -1.435)).norm(), 1e-3);
  EXPECT_LT(std::acos(-home_tip.R.col(2).z()), 1.0 * M_PI / 180.0);  // probe axis along tracker -z
  Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
  for (double t = 0.0; t < 100.0; t += 0.05) {
    const Eigen::VectorXd q = robot.trajectory().position(t);
    const RigidPose tip = robot.linkPose(q, "probe_tip", false);
    EXPECT_LT(std::acos(-tip.R.col(2).z()), 10.0 * M_PI / 180.0) << "t " << t;
    EXPECT_NEAR(tip.t.z(), -1.435, 0.012) << "t " << t;  // rides on the skin
    const Vec3 p = robot.imagePose(q, false) * rs.point;
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  EXPECT_GT(hi.y() - lo.y(), 0.08);  // the sweep along the patient
  EXPECT_LT(hi.y() - lo.y(), 0.15);
  EXPECT_LT(hi.x() - lo.x(), 0.08);
}

TEST(SimRobot, JointNoiseFollowsSigmaPosition) {
  const RobotScene rs;
  const SimRobot robot(*rs.chain, rs.image, 1);
  const KinematicChain& kc = robot.chain();
  const Eigen::VectorXd q = robot.trajectory().position(5.0);
  std::mt19937 rng(7);
  const int n = 40000;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(6);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(6, 6);
  for (int k = 0; k < n; ++k) {
    const Eigen::VectorXd d = robot.measure(q, rng) - q;
    mean += d;
    S += d * d.transpose();
  }
  mean /= n;
  S /= n;
  for (int i = 0; i < 6; ++i) {
    const double sigma = kc.joints()[kc.jointIndex(SimArmTrajectory::jointNames()[i])].error.sigma_position;
    ASSERT_GT(sigma, 0.0);
    SCOPED_TRACE(SimArmTrajectory::jointNames()[i]);
    EXPECT_NEAR(std::sqrt(S(i, i)) / sigma, 1.0, 0.02);  // 40000 draws: 0.35 % standard error
    EXPECT_LT(std::abs(mean(i)), 4.0 * sigma / std::sqrt(double(n)));
    for (int j = 0; j < i; ++j) EXPECT_LT(std::abs(S(i, j)) / std::sqrt(S(i, i) * S(j, j)), 0.03);  // independent
  }
  // Same seed, same readings; no errors, no noise.
  std::mt19937 a(3), b(3);
  EXPECT_EQ(robot.measure(q, a), robot.measure(q, b));
  const SimRobot exact(*rs.chain, rs.image, 1, false);
  EXPECT_EQ(exact.measure(q, a), q);
}

TEST(SimRobot, FixedErrorsAreDrawnOnceFromTheScenesSigmas) {
  const RobotScene rs;
  const SimRobot a(*rs.chain, rs.image, 5), b(*rs.chain, rs.image, 5), c(*rs.chain, rs.image, 6);
  const KinematicChain& kc = a.chain();
  EXPECT_EQ(a.errors().base, b.errors().base);
  EXPECT_EQ(a.errors().image, b.errors().image);
  EXPECT_NE(a.errors().base, c.errors().base);
  for (std::size_t i = 0; i < kc.joints().size(); ++i) {
    EXPECT_EQ(a.errors().origin[i], b.errors().origin[i]);
    // Components without a sigma stay exact (only the two link lengths have one in the scene).
    for (int k = 0; k < 6; ++k) {
      if (kc.joints()[i].error.sigma_origin(k) == 0.0) {
        EXPECT_EQ(a.errors().origin[i](k), 0.0);
      }
    }
  }
  const std::size_t elbow = kc.jointIndex("elbow_joint");
  EXPECT_NE(a.errors().origin[elbow](2), 0.0);
  // Over many seeds the draws have the configured covariances.
  const int n = 20000;
  Mat6 S_base = Mat6::Zero(), S_image = Mat6::Zero();
  double ss_elbow = 0.0;
  for (int s = 0; s < n; ++s) {
    const SimRobot r(*rs.chain, rs.image, static_cast<unsigned>(s));
    S_base += r.errors().base * r.errors().base.transpose();
    S_image += r.errors().image * r.errors().image.transpose();
    ss_elbow += r.errors().origin[elbow](2) * r.errors().origin[elbow](2);
  }
  EXPECT_LT(whitenedError<Mat6>(S_base / n, rs.chain->attachment.covariance()), 0.05);
  EXPECT_LT(whitenedError<Mat6>(S_image / n, rs.image->covariance()), 0.05);
  EXPECT_NEAR(std::sqrt(ss_elbow / n) / kc.joints()[elbow].error.sigma_origin(2), 1.0, 0.03);
}

TEST(SimRobot, PerturbedIsTheMessageConvention) {
  const RigidPose T{matrixFromRpy(0.3, -0.2, 1.0), Vec3(0.1, -0.2, 0.3)};
  Vec6 e;
  e << 1e-3, -2e-3, 3e-3, 0.01, -0.02, 0.03;
  const RigidPose P = perturbed(T, e);
  EXPECT_LT((P.t - Vec3(0.101, -0.202, 0.303)).norm(), 1e-15);
  EXPECT_LT((P.R - rodrigues(Vec3(0.01, -0.02, 0.03).normalized(), Vec3(0.01, -0.02, 0.03).norm()) * T.R).norm(), 1e-14);
}

TEST(SimRobot, TheTrueRobotIsTheUrdfWithTheDrawnErrors) {
  const RobotScene rs;
  const AnisotropicRobot an(rs);
  const SimRobot robot(an.chain, &an.image, 11);
  const KinematicChain& kc = robot.chain();
  // An independent true robot: the URDF text with the drawn origin errors written into it.
  std::string urdf = readFile(rs.chain->urdf_file);
  std::size_t perturbed_joints = 0;
  for (std::size_t i = 0; i < kc.joints().size(); ++i) {
    if (robot.errors().origin[i].isZero()) continue;
    urdf = withPerturbedOrigin(urdf, kc.joints()[i], robot.errors().origin[i]);
    ++perturbed_joints;
  }
  ASSERT_EQ(perturbed_joints, 3u);  // elbow_joint, wrist_1_joint (the scene's) and wrist_2_joint
  const KinematicChain edited = KinematicChain::fromUrdfString(urdf, "base_link", "probe_tip");
  const Vec6& eb = robot.errors().base;
  const RigidPose T_tracker_base{expSO3(eb.tail<3>()) * an.chain.attachment.rotation(),
                                 an.chain.attachment.translation() + eb.head<3>()};
  const RigidPose base = robot.linkPose(robot.trajectory().position(0.0), "base_link");
  EXPECT_LT((base.t - T_tracker_base.t).norm(), 1e-15);
  EXPECT_LT((base.R - T_tracker_base.R).norm(), 1e-15);
  const Vec6& ei = robot.errors().image;
  const RigidPose cal{expSO3(ei.tail<3>()) * an.image.rotation(), an.image.translation() + ei.head<3>()};
  for (double t : {0.0, 3.3, 17.0, 41.5}) {
    const Eigen::VectorXd q = robot.trajectory().position(t);
    const RigidPose expected = T_tracker_base * edited.forwardKinematics(q);
    const RigidPose got = robot.linkPose(q, "probe_tip");
    EXPECT_LT((got.t - expected.t).norm(), 1e-12) << "t " << t;
    EXPECT_LT((got.R - expected.R).norm(), 1e-12) << "t " << t;
    // ... and differs from the nominal robot by a fraction of a millimetre to a few millimetres.
    const double d = (got.t - robot.linkPose(q, "probe_tip", false).t).norm();
    EXPECT_GT(d, 1e-5);
    EXPECT_LT(d, 1e-2);
    // The image: the true probe_link pose times the true (perturbed) calibration.
    const RigidPose image = robot.imagePose(q);
    const RigidPose expected_image = robot.linkPose(q, "probe_link") * cal;
    EXPECT_LT((image.t - expected_image.t).norm(), 1e-15);
    EXPECT_LT((image.R - expected_image.R).norm(), 1e-15);
  }
  EXPECT_THROW(robot.linkPose(robot.trajectory().position(0.0), "no_such_link"), InvalidInputError);
}

namespace {

/// The node's prediction (core composition of the base edge, the joint edges at the READ joint values and the
/// image calibration) against the simulator's truth, over many seeds: the empirical covariance of the
/// predicted-minus-true image point equals the predicted covariance (first order; the errors are small).
void expectImagePointErrorMatchesTheModel(const KinematicChainConfig& chain, const StaticEdge& image, const Vec3& point,
                                          const char* label) {
  const KinematicChain& kc = *chain.chain;
  const StaticEdge& base = chain.attachment;
  const UncertainTransform T_base = UncertainTransform::fromMessage(base.rotation(), base.translation(), base.covariance());
  const UncertainTransform T_image =
      UncertainTransform::fromMessage(image.rotation(), image.translation(), image.covariance());
  const Eigen::VectorXd q_true = SimArmTrajectory().position(12.0);
  UncertainTransform T = T_base;
  for (std::size_t i = 0; i < kc.joints().size(); ++i) {
    const int k = kc.positionIndex(i);
    T = T * kc.jointEdge(i, k < 0 ? 0.0 : q_true(k));
    if (kc.joints()[i].child_link == image.parent) break;
  }
  const PointErrorReport model = pointErrorReport(T * T_image, point);
  const int n = 20000;
  Mat3 S = Mat3::Zero();
  Vec3 mean = Vec3::Zero();
  std::mt19937 rng(99);
  for (int s = 0; s < n; ++s) {
    const SimRobot robot(chain, &image, static_cast<unsigned>(s));
    const Vec3 truth = robot.imagePose(q_true) * point;
    const Eigen::VectorXd q_read = robot.measure(q_true, rng);
    const Vec3 e = robot.imagePose(q_read, false) * point - truth;  // the node's estimate minus the truth
    mean += e;
    S += e * e.transpose();
  }
  mean /= n;
  S /= n;
  const double whitened = whitenedError<Mat3>(S, model.point.covariance);
  std::printf("[ SIM ROBOT] %s: image point error predicted RMS %.3f mm, simulated %.3f mm; whitened |dC| %.3f\n",
              label, 1e3 * model.position.rms, 1e3 * std::sqrt(S.trace()), whitened);
  EXPECT_NEAR(std::sqrt(S.trace()) / model.position.rms, 1.0, 0.03) << label;
  EXPECT_LT(whitened, 0.05) << label;
  EXPECT_LT(mean.norm(), 0.05 * model.position.rms) << label;
}

}  // namespace

TEST(SimRobot, ErrorOfTheImagePointMatchesTheNodesCovariance) {
  const RobotScene rs;
  expectImagePointErrorMatchesTheModel(*rs.chain, *rs.image, rs.point, "robot scene");
  const AnisotropicRobot an(rs);
  expectImagePointErrorMatchesTheModel(an.chain, an.image, rs.point, "anisotropic errors");
}

TEST(SimRobot, RefusesAChainItDoesNotScript) {
  const std::string yaml = std::string(R"(
frames: [world]
kinematic_chains:
  - {name: arm, parent: world, urdf_file: )") + SURGNAV_SOURCE_DIR + R"(/test/data/urdf/planar3.urdf,
     root_link: base, tip_link: tool, joint_states_topic: /planar/joint_states}
)";
  const SceneConfig scene = parseSceneConfig(yaml, "scene");
  try {
    SimRobot robot(scene.kinematic_chains[0], nullptr, 1);
    ADD_FAILURE() << "accepted";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("chain 'arm'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("joint1"), std::string::npos) << e.what();
  }
  // An image frame that does not hang off the chain.
  const RobotScene rs;
  StaticEdge off = *rs.image;
  off.parent = "patient_ref";
  EXPECT_THROW(SimRobot(*rs.chain, &off, 1), InvalidInputError);
}
