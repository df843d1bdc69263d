// Kinematic chains from URDF: parsing against the URDF text, the course notes' 3-link planar chain in closed
// form (pose, tip covariance and worst case from the notes' partial derivatives, brute force over the error
// box), forward kinematics against KDL, joint values by name, and every refused input with its named error.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iterator>
#include <random>

#include "kinematic_test_helpers.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/kinematic_chain.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;
using namespace surgnav::test;

namespace {

const char* kPlanar = "test/data/urdf/planar3.urdf";
const char* kMixed = "test/data/urdf/mixed_axes.urdf";
const char* kArm = "config/urdf/surgnav_arm6.urdf";
const double kL[3] = {0.5, 0.4, 0.25};  // planar3.urdf link lengths (m)

KinematicChain planarChain() { return KinematicChain::fromUrdfFile(urdfPath(kPlanar), "base", "tool"); }

// The notes' planar chain: the sigma of link length k is dx of the next joint's origin (joint2, joint3,
// tool_joint), the sigma of angle k is joint k's reading.
KinematicChain planarChainWithErrors(const double sigma_L[3], const double sigma_theta[3]) {
  KinematicChain chain = planarChain();
  const char* length_joints[3] = {"joint2", "joint3", "tool_joint"};
  const char* angle_joints[3] = {"joint1", "joint2", "joint3"};
  for (int k = 0; k < 3; ++k) {
    JointErrorModel e = chain.joints()[chain.jointIndex(angle_joints[k])].error;
    e.sigma_position = sigma_theta[k];
    chain.setJointError(angle_joints[k], e);
  }
  for (int k = 0; k < 3; ++k) {
    JointErrorModel e = chain.joints()[chain.jointIndex(length_joints[k])].error;
    e.sigma_origin[0] = sigma_L[k];
    chain.setJointError(length_joints[k], e);
  }
  return chain;
}

template <class E, class F>
void expectError(F&& f, const std::vector<std::string>& needles) {
  try {
    f();
    ADD_FAILURE() << "no exception";
  } catch (const E& e) {
    for (const std::string& needle : needles) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << "'" << needle << "' not in: " << e.what();
    }
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
  }
}

}  // namespace

TEST(KinematicChainParse, JointsLinksOriginsAxesAndLimitsAsTheUrdfStates) {
  const KinematicChain chain = KinematicChain::fromUrdfFile(urdfPath(kMixed), "base", "tip");
  EXPECT_EQ(chain.robotName(), "mixed_axes");
  ASSERT_EQ(chain.joints().size(), 6u);
  EXPECT_EQ(chain.linkNames(), (std::vector<std::string>{"base", "a", "b", "c", "d", "e", "tip"}));
  EXPECT_EQ(chain.movableJointNames(), (std::vector<std::string>{"j_rev", "j_slide", "j_spin", "j_wrist"}));
  EXPECT_EQ(chain.dof(), 4u);

  const ChainJoint& slide = chain.joints()[chain.jointIndex("j_slide")];
  EXPECT_EQ(slide.type, JointType::kPrismatic);
  EXPECT_EQ(slide.parent_link, "a");
  EXPECT_EQ(slide.child_link, "b");
  EXPECT_LE((slide.R_parent_joint - matrixFromRpy(-0.4, 0.25, 1.1)).norm(), 1e-12);
  EXPECT_LE((slide.t_parent_joint - Vec3(0.1, 0.05, 0.2)).norm(), 1e-15);
  EXPECT_LE((slide.axis - Vec3(1, 2, 2) / 3.0).norm(), 1e-15);  // given as "1 2 2": normalised
  EXPECT_EQ(slide.limits.lower, 0.0);
  EXPECT_EQ(slide.limits.upper, 0.3);
  EXPECT_EQ(slide.limits.velocity, 0.1);
  EXPECT_EQ(slide.limits.effort, 100.0);

  const ChainJoint& spin = chain.joints()[chain.jointIndex("j_spin")];
  EXPECT_EQ(spin.type, JointType::kContinuous);
  EXPECT_TRUE(std::isinf(spin.limits.lower) && spin.limits.lower < 0);
  EXPECT_TRUE(std::isinf(spin.limits.upper) && spin.limits.upper > 0);
  EXPECT_LE((spin.axis - Vec3(0, -0.6, 0.8)).norm(), 1e-15);
  EXPECT_EQ(chain.joints()[chain.jointIndex("j_mount")].type, JointType::kFixed);
  EXPECT_STREQ(jointTypeName(JointType::kContinuous), "continuous");

  // A sub-chain, and the empty chain root == tip.
  const KinematicChain sub = KinematicChain::fromUrdfFile(urdfPath(kMixed), "b", "e");
  EXPECT_EQ(sub.linkNames(), (std::vector<std::string>{"b", "c", "d", "e"}));
  const KinematicChain empty = KinematicChain::fromUrdfFile(urdfPath(kMixed), "c", "c");
  EXPECT_EQ(empty.joints().size(), 0u);
  EXPECT_TRUE(empty.forwardKinematics(Eigen::VectorXd(0)).isApprox(RigidPose()));

  // The arm: six revolute joints, three fixed to the probe tip.
  const KinematicChain arm = KinematicChain::fromUrdfFile(urdfPath(kArm), "base_link", "probe_tip");
  EXPECT_EQ(arm.dof(), 6u);
  EXPECT_EQ(arm.joints().size(), 9u);
  EXPECT_EQ(arm.joints().back().name, "probe_tip_joint");
}

TEST(KinematicChainParse, FromStringEqualsFromFile) {
  std::ifstream in(urdfPath(kMixed));
  const std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const KinematicChain a = KinematicChain::fromUrdfString(xml, "base", "tip");
  const KinematicChain b = KinematicChain::fromUrdfFile(urdfPath(kMixed), "base", "tip");
  Eigen::VectorXd q(4);
  q << 0.3, 0.1, -2.0, 0.7;
  EXPECT_LE((a.forwardKinematics(q).matrix() - b.forwardKinematics(q).matrix()).norm(), 0.0);
}

TEST(KinematicChainPlanar, PoseMatchesTheClosedForm) {
  const KinematicChain chain = planarChain();
  ASSERT_EQ(chain.dof(), 3u);  // the floating camera joint is off the chain and ignored
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI);
  for (int trial = 0; trial < 50; ++trial) {
    const double t1 = angle(rng), t2 = angle(rng), t3 = angle(rng);
    Eigen::VectorXd q(3);
    q << t1, t2, t3;
    const RigidPose T = chain.forwardKinematics(q);
    const double x = kL[0] * std::cos(t1) + kL[1] * std::cos(t1 + t2) + kL[2] * std::cos(t1 + t2 + t3);
    const double y = kL[0] * std::sin(t1) + kL[1] * std::sin(t1 + t2) + kL[2] * std::sin(t1 + t2 + t3);
    EXPECT_NEAR(T.t.x(), x, 1e-15);
    EXPECT_NEAR(T.t.y(), y, 1e-15);
    EXPECT_NEAR(T.t.z(), 0.0, 1e-15);
    EXPECT_LE((T.R - rodrigues(Vec3::UnitZ(), t1 + t2 + t3)).norm(), 1e-15);
    // The uncertain transform carries the same pose.
    const UncertainTransform U = chain.transform(q);
    EXPECT_LE((U.translation() - T.t).norm(), 1e-15);
    EXPECT_LE((U.rotation() - T.R).norm(), 1e-15);
  }
}

TEST(KinematicChainPlanar, JointEdgeCovarianceByHand) {
  const double sigma_L[3] = {1e-3, 2e-3, 5e-4}, sigma_theta[3] = {1e-3, 2e-3, 3e-3};
  const KinematicChain chain = planarChainWithErrors(sigma_L, sigma_theta);
  // joint2: T_link1_link2 = [Rz(q), (L1, 0, 0)], the L1 error along link1's x, the reading about z; the joint
  // rotates about the child origin, which the reading does not move: message covariance diag(s_L1^2, 0, 0, 0,
  // 0, s_theta2^2) whatever q.
  const UncertainTransform T_link1_link2 = chain.jointEdge(chain.jointIndex("joint2"), 0.8);
  Mat6 expected = Mat6::Zero();
  expected(0, 0) = sigma_L[0] * sigma_L[0];
  expected(5, 5) = sigma_theta[1] * sigma_theta[1];
  EXPECT_LE((T_link1_link2.messageCovariance() - expected).cwiseAbs().maxCoeff(), 1e-20);
  EXPECT_LE((T_link1_link2.rotation() - rodrigues(Vec3::UnitZ(), 0.8)).norm(), 1e-15);
  EXPECT_LE((T_link1_link2.translation() - Vec3(kL[0], 0, 0)).norm(), 1e-15);
  EXPECT_EQ(T_link1_link2.errorSources().size(), 2u);  // the origin and the reading, separately
  // A point 0.1 m along link2's x: worst case 3 s_L1 along x plus 3 s_theta2 * 0.1 m along y (at q = 0.8 the
  // point is at angle 0.8 in link1: the lever is rotated).
  const PointErrorReport r = pointErrorReport(T_link1_link2, Vec3(0.1, 0, 0));
  const Vec3 expected_axes(3 * sigma_L[0] + 3 * sigma_theta[1] * 0.1 * std::sin(0.8),
                           3 * sigma_theta[1] * 0.1 * std::cos(0.8), 0.0);
  EXPECT_LE((r.point.worst_case_axes - expected_axes).norm(), 1e-15);
}

TEST(KinematicChainPlanar, TipCovarianceAndWorstCaseMatchTheNotesPartialDerivatives) {
  const double sigma_L[3] = {1e-3, 2e-3, 5e-4}, sigma_theta[3] = {1e-3, 2e-3, 3e-3};
  const KinematicChain chain = planarChainWithErrors(sigma_L, sigma_theta);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI);
  for (int trial = 0; trial < 20; ++trial) {
    const double theta[3] = {angle(rng), angle(rng), angle(rng)};
    Eigen::VectorXd q(3);
    q << theta[0], theta[1], theta[2];
    // Cumulative angles theta_1..k; dp/dL_k = [cos, sin](theta_1..k); dp/dtheta_k = sum_{m >= k} L_m [-sin, cos].
    double cumulative[3];
    cumulative[0] = theta[0];
    cumulative[1] = theta[0] + theta[1];
    cumulative[2] = cumulative[1] + theta[2];
    Eigen::Matrix<double, 3, 3> J_L = Eigen::Matrix3d::Zero(), J_theta = Eigen::Matrix3d::Zero();
    for (int k = 0; k < 3; ++k) {
      J_L.col(k) << std::cos(cumulative[k]), std::sin(cumulative[k]), 0.0;
      for (int m = k; m < 3; ++m) {
        J_theta.col(k) += kL[m] * Vec3(-std::sin(cumulative[m]), std::cos(cumulative[m]), 0.0);
      }
    }
    const Vec3 sL(sigma_L[0], sigma_L[1], sigma_L[2]), sT(sigma_theta[0], sigma_theta[1], sigma_theta[2]);
    const Mat3 expected = J_L * sL.cwiseAbs2().asDiagonal() * J_L.transpose() +
                          J_theta * sT.cwiseAbs2().asDiagonal() * J_theta.transpose();
    const Vec3 expected_worst = J_L.cwiseAbs() * (3.0 * sL) + J_theta.cwiseAbs() * (3.0 * sT);

    const PointErrorReport r = pointErrorReport(chain.transform(q), Vec3::Zero());
    SCOPED_TRACE("trial " + std::to_string(trial));
    EXPECT_LE((r.point.covariance - expected).norm(), 1e-9 * expected.norm());
    EXPECT_LE((r.point.worst_case_axes - expected_worst).norm(), 1e-9 * expected_worst.norm());
    // The same through names, in another order, with an extra joint the chain does not have.
    const PointErrorReport r2 = pointErrorReport(
        chain.transform({"gripper", "joint3", "joint1", "joint2"}, {0.5, theta[2], theta[0], theta[1]}), Vec3::Zero());
    EXPECT_LE((r2.point.covariance - r.point.covariance).norm(), 0.0);
  }
}

TEST(KinematicChainPlanar, WorstCaseIsTheMaximumOverEveryVertexOfTheErrorBox) {
  // Six error components (3 lengths, 3 angles): 64 vertices, each evaluated exactly (no linearisation). The
  // largest displacement along each axis over the vertices must equal c_j to second order in the errors, and
  // no vertex may exceed it by more than that.
  const double sigma_L[3] = {1e-4, 2e-4, 5e-5}, sigma_theta[3] = {1e-4, 2e-4, 3e-4};
  const KinematicChain chain = planarChainWithErrors(sigma_L, sigma_theta);
  const std::vector<ErrorComponent> components = errorComponents(chain);
  ASSERT_EQ(components.size(), 6u);
  Eigen::VectorXd b(6);
  for (int c = 0; c < 6; ++c) b[c] = componentBound(chain, components[c]);
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI);
  for (int trial = 0; trial < 10; ++trial) {
    Eigen::VectorXd q(3);
    q << angle(rng), angle(rng), angle(rng);
    const UncertainTransform T = chain.transform(q);
    const PointErrorReport report = pointErrorReport(T, Vec3::Zero());
    const Vec3 x0 = T.translation();
    Vec3 largest = Vec3::Zero();
    double largest_norm = 0.0;
    for (int v = 0; v < 64; ++v) {
      Eigen::VectorXd e(6);
      for (int c = 0; c < 6; ++c) e[c] = (v >> c & 1) ? b[c] : -b[c];
      const Vec3 dx = perturbedPose(chain, q, components, e).translation() - x0;
      largest = largest.cwiseMax(dx.cwiseAbs());
      largest_norm = std::max(largest_norm, dx.norm());
    }
    // Second-order remainder: about (sum of angle bounds) * (sum of lever * angle bounds + length bounds).
    const double second_order = 3e-3 * report.position.worst_case;
    SCOPED_TRACE("trial " + std::to_string(trial));
    for (int j = 0; j < 2; ++j) EXPECT_NEAR(largest[j], report.point.worst_case_axes[j], second_order);
    EXPECT_LE(largest_norm, report.position.worst_case + second_order);
  }
}

TEST(KinematicChainKdl, ForwardKinematicsAgreesWithKdlOnRandomJointValues) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<std::array<std::string, 3>> chains = {
      {kPlanar, "base", "tool"}, {kMixed, "base", "tip"}, {kArm, "base_link", "probe_tip"}, {kArm, "shoulder_link", "tool0"}};
  for (const auto& c : chains) {
    const KinematicChain chain = KinematicChain::fromUrdfFile(urdfPath(c[0]), c[1], c[2]);
    const KDL::Chain kdl = kdlChain(chain);
    ASSERT_EQ(kdl.getNrOfJoints(), chain.dof());
    KDL::ChainFkSolverPos_recursive solver(kdl);
    for (int trial = 0; trial < 200; ++trial) {
      Eigen::VectorXd q(chain.dof());
      for (std::size_t k = 0; k < chain.dof(); ++k) {
        const ChainJoint& j = chain.joints()[chain.jointIndex(chain.movableJointNames()[k])];
        q[static_cast<Eigen::Index>(k)] = (j.type == JointType::kPrismatic) ? 0.3 * u(rng) : M_PI * u(rng);
      }
      KDL::JntArray q_kdl(chain.dof());
      q_kdl.data = q;
      KDL::Frame F;
      ASSERT_GE(solver.JntToCart(q_kdl, F), 0);
      const RigidPose T = chain.forwardKinematics(q);
      double err = 0.0;
      for (int r = 0; r < 3; ++r) {
        err = std::max(err, std::abs(T.t[r] - F.p(r)));
        for (int k = 0; k < 3; ++k) err = std::max(err, std::abs(T.R(r, k) - F.M(r, k)));
      }
      EXPECT_LE(err, 1e-12) << c[0] << " " << c[1] << " -> " << c[2];
      const UncertainTransform U = chain.transform(q);
      EXPECT_LE((U.translation() - T.t).norm(), 1e-12);
      EXPECT_LE((U.rotation() - T.R).norm(), 1e-12);
    }
  }
}

TEST(KinematicChainJointValues, MatchedByNameInAnyOrderWithExtraNamesIgnored) {
  const KinematicChain chain = KinematicChain::fromUrdfFile(urdfPath(kArm), "base_link", "probe_tip");
  std::vector<std::string> names = chain.movableJointNames();
  std::vector<double> positions = {0.1, -1.2, 1.4, -0.5, 1.57, 0.3};
  Eigen::VectorXd q(6);
  for (int k = 0; k < 6; ++k) q[k] = positions[k];
  // Reverse the order and add joints the chain does not have (a gripper, the other arm).
  std::reverse(names.begin(), names.end());
  std::reverse(positions.begin(), positions.end());
  names.insert(names.begin() + 2, "gripper_finger_joint");
  positions.insert(positions.begin() + 2, std::nan(""));  // not on the chain: its NaN does not matter
  names.push_back("left_elbow_joint");
  positions.push_back(7.0);
  EXPECT_EQ(chain.positionsFromSample(names, positions), q);
  EXPECT_TRUE(chain.forwardKinematics(names, positions).isApprox(chain.forwardKinematics(q), 0.0));
}

TEST(KinematicChainBadInput, EveryRefusalNamesTheJointLinkOrField) {
  // URDF that does not parse: the file, and urdfdom's reason.
  expectError<ConfigError>([] { KinematicChain::fromUrdfString("<robot name='x'><link name='a'>", "a", "a"); },
                           {"URDF string does not parse"});
  expectError<ConfigError>(
      [] {
        KinematicChain::fromUrdfString(
            "<robot name='r'><link name='a'/><joint name='j' type='fixed'><parent link='a'/><child link='zz'/>"
            "</joint></robot>", "a", "a");
      },
      {"does not parse", "zz"});
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile("/nonexistent/robot.urdf", "a", "b"); },
                           {"/nonexistent/robot.urdf"});
  // Unknown links, and a tip not below the root (a sibling branch; the root below the tip).
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile(urdfPath(kPlanar), "base", "gripper"); },
                           {"unknown link 'gripper'", "planar3"});
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile(urdfPath(kPlanar), "bse", "tool"); },
                           {"unknown link 'bse'"});
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile(urdfPath(kPlanar), "link2", "link1"); },
                           {"tip_link 'link1' is not below root_link 'link2'"});
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile(urdfPath(kMixed), "c", "tip").jointIndex("j_rev"); },
                           {"joint 'j_rev' is not on the chain"});
  // An unsupported joint type on the chain (off the chain it is ignored: see PoseMatchesTheClosedForm).
  expectError<ConfigError>([] { KinematicChain::fromUrdfFile(urdfPath(kPlanar), "base", "camera"); },
                           {"joint 'camera_joint'", "floating"});
  // A mimic joint (its value would follow another joint's: not modelled).
  expectError<ConfigError>(
      [] {
        KinematicChain::fromUrdfString(
            "<robot name='r'><link name='a'/><link name='b'/><link name='c'/><joint name='j0' type='continuous'>"
            "<parent link='a'/><child link='b'/></joint><joint name='jm' type='continuous'><parent link='b'/>"
            "<child link='c'/><mimic joint='j0' multiplier='2'/></joint></robot>", "a", "c");
      },
      {"joint 'jm'", "mimic"});
  // A zero axis.
  expectError<ConfigError>(
      [] {
        KinematicChain::fromUrdfString(
            "<robot name='r'><link name='a'/><link name='b'/><joint name='j0' type='revolute'><parent link='a'/>"
            "<child link='b'/><axis xyz='0 0 0'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
            "</robot>", "a", "b");
      },
      {"joint 'j0'", "zero"});

  // Error models: unknown joint, negative or NaN sigma (naming the field), a position error on a fixed joint.
  KinematicChain chain = planarChain();
  JointErrorModel e;
  expectError<ConfigError>([&] { chain.setJointError("joint9", e); }, {"joint 'joint9'"});
  e.sigma_origin[4] = -1e-3;
  expectError<ConfigError>([&] { chain.setJointError("joint2", e); }, {"joint 'joint2'", "sigma_origin dry"});
  e = JointErrorModel();
  e.sigma_position = std::nan("");
  expectError<ConfigError>([&] { chain.setJointError("joint1", e); }, {"joint 'joint1'", "sigma_position"});
  e = JointErrorModel();
  e.sigma_position = 1e-3;
  expectError<ConfigError>([&] { chain.setJointError("tool_joint", e); }, {"joint 'tool_joint'", "fixed"});
  e = JointErrorModel();
  e.bound_origin = Vec6::Constant(1e-3);
  (*e.bound_origin)[2] = -1.0;
  expectError<ConfigError>([&] { chain.setJointError("joint3", e); }, {"joint 'joint3'", "bound_origin dz"});
  expectError<ConfigError>([&] { chain.setBoundSigmas(-1.0); }, {"bound sigma"});

  // Joint values: NaN, missing, wrong lengths, a name twice, a vector of the wrong size.
  expectError<InvalidInputError>([&] { chain.transform({"joint1", "joint2", "joint3"}, {0.1, std::nan(""), 0.3}); },
                                 {"joint 'joint2'", "not finite"});
  expectError<InvalidInputError>([&] { chain.forwardKinematics({"joint1", "joint3"}, {0.1, 0.3}); },
                                 {"joint 'joint2'", "missing"});
  expectError<InvalidInputError>([&] { chain.forwardKinematics({"joint1", "joint2", "joint3"}, {0.1, 0.3}); },
                                 {"3 names but 2 positions"});
  expectError<InvalidInputError>([] { checkJointSample({"a", "b"}, {1.0}); }, {"2 names but 1 positions"});
  expectError<InvalidInputError>([] { checkJointSample({"a", "b", "a"}, {1.0, 2.0, 3.0}); }, {"joint 'a' twice"});
  expectError<InvalidInputError>([&] { chain.transform(Eigen::VectorXd::Zero(2)); }, {"2 entries", "3 movable"});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(3);
  q[2] = std::numeric_limits<double>::infinity();
  expectError<InvalidInputError>([&] { chain.forwardKinematics(q); }, {"joint 'joint3'"});
  expectError<InvalidInputError>([&] { chain.jointEdge(0, std::nan("")); }, {"joint 'joint1'"});
  expectError<InvalidInputError>([&] { chain.jointEdge(7, 0.0); }, {"joint index 7"});
}
