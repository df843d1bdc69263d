// Kinematic chain uncertainty against the exact perturbed chain: Monte Carlo of 1e5 perturbed chains
// (joint readings and origins drawn from their sigmas) for the probe-holding arm and for a chain with every
// joint type and skew axes; and the linearised worst case against an independent Jacobian, the box vertex
// that maximises each axis, and random vertices.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include <Eigen/Eigenvalues>

#include "kinematic_test_helpers.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/kinematic_chain.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;
using namespace surgnav::test;

namespace {

struct Case {
  std::string name;
  KinematicChain chain;
  Eigen::VectorXd q;  // rad, m
  Vec3 q_tip;         // the tool point in the tip link (m)
};

// The arm holding the probe: encoder-class reading errors, calibration-class origin errors, a less certain
// hand-made probe mount, and explicit bounds on the probe length. Tool point: the probe tip.
Case armCase() {
  Case c{"surgnav_arm6", KinematicChain::fromUrdfFile(urdfPath("config/urdf/surgnav_arm6.urdf"), "base_link", "probe_tip"),
         Eigen::VectorXd(6), Vec3::Zero()};
  c.q << 0.4, -1.1, 1.3, -1.6, -1.4, 0.7;
  for (const std::string& name : c.chain.movableJointNames()) {
    JointErrorModel e;
    e.sigma_position = 2e-4;
    e.sigma_origin << 1e-4, 1e-4, 1e-4, 2e-4, 2e-4, 2e-4;
    c.chain.setJointError(name, e);
  }
  JointErrorModel mount;
  mount.sigma_origin << 2e-4, 3e-4, 2e-4, 1e-3, 5e-4, 8e-4;
  c.chain.setJointError("probe_mount_joint", mount);
  JointErrorModel probe;
  probe.sigma_origin << 5e-5, 5e-5, 1e-4, 0, 0, 0;
  probe.bound_origin = Vec6(1e-4, 1e-4, 2.5e-4, 0, 0, 0);  // explicit worst case, not 3 sigma
  c.chain.setJointError("probe_tip_joint", probe);
  return c;
}

// Revolute, prismatic and continuous joints on skew axes, with larger errors (rotation errors to 3e-3 rad) and a
// tool point off the tip link's origin.
Case mixedCase() {
  Case c{"mixed_axes", KinematicChain::fromUrdfFile(urdfPath("test/data/urdf/mixed_axes.urdf"), "base", "tip"),
         Eigen::VectorXd(4), Vec3(0.03, -0.02, 0.05)};
  c.q << 0.7, 0.12, -2.2, 0.9;
  int n = 0;
  for (const ChainJoint& j : c.chain.joints()) {
    JointErrorModel e;
    if (j.movable()) e.sigma_position = (j.type == JointType::kPrismatic) ? 5e-4 : 1e-3 * (1 + n % 3);
    e.sigma_origin << 3e-4, 2e-4, 4e-4, 1e-3, 2e-3, 5e-4;
    if (n % 2) e.bound_position = j.movable() ? std::optional<double>(2e-3) : std::nullopt;
    c.chain.setJointError(j.name, e);
    ++n;
  }
  return c;
}

double relativeFrobenius(const Eigen::MatrixXd& estimate, const Eigen::MatrixXd& reference) {
  return (estimate - reference).norm() / reference.norm();
}

// Message-convention error [dt; dtheta] (root frame) of a perturbed pose against the nominal one.
Vec6 messageError(const Eigen::Isometry3d& T_star, const UncertainTransform& T) {
  Vec6 m;
  m << T_star.translation() - T.translation(), logSO3(orthonormalizeSvd(T_star.linear() * T.rotation().transpose()));
  return m;
}

}  // namespace

TEST(KinematicChainMonteCarlo, ToolPointCovarianceAndBoundsAgreeWithPerturbedChains) {
  const int kSamples = 100000;
  const double kChi2_95 = chi2inv3(0.95);
  std::mt19937 rng(20240611);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (const Case& c : {armCase(), mixedCase()}) {
    SCOPED_TRACE(c.name);
    const std::vector<ErrorComponent> components = errorComponents(c.chain);
    Eigen::VectorXd sigma(components.size());
    for (std::size_t k = 0; k < components.size(); ++k) sigma[k] = componentSigma(c.chain, components[k]);
    const UncertainTransform T = c.chain.transform(c.q);
    const PointErrorReport report = pointErrorReport(T, c.q_tip, 0.95);
    const Mat3 info = report.point.covariance.inverse();

    Mat3 S_x = Mat3::Zero();
    Mat6 S_pose = Mat6::Zero();
    int inside_ellipsoid = 0, inside_sphere = 0;
    Eigen::VectorXd e(components.size());
    for (int s = 0; s < kSamples; ++s) {
      for (Eigen::Index k = 0; k < e.size(); ++k) e[k] = sigma[k] * n01(rng);
      const Eigen::Isometry3d T_star = perturbedPose(c.chain, c.q, components, e);
      const Vec3 dx = T_star * c.q_tip - report.point.position;
      S_x += dx * dx.transpose();
      const Vec6 m = messageError(T_star, T);
      S_pose += m * m.transpose();
      if (dx.dot(info * dx) <= kChi2_95) ++inside_ellipsoid;
      if (dx.norm() <= report.position.bound) ++inside_sphere;
    }
    S_x /= kSamples;
    S_pose /= kSamples;
    const double point_error = relativeFrobenius(report.point.covariance, S_x);
    const double pose_error = relativeFrobenius(T.messageCovariance(), S_pose);
    const Vec3 ev_predicted = Eigen::SelfAdjointEigenSolver<Mat3>(report.point.covariance).eigenvalues();
    const Vec3 ev_sampled = Eigen::SelfAdjointEigenSolver<Mat3>(S_x).eigenvalues();
    const double eigen_error = ((ev_predicted - ev_sampled).array() / ev_sampled.array()).abs().maxCoeff();
    const double f_ellipsoid = double(inside_ellipsoid) / kSamples, f_sphere = double(inside_sphere) / kSamples;
    std::printf("[ measured ] %s: tool point covariance rel. Frobenius %.4f, max rel. eigenvalue %.4f; "
                "pose covariance rel. Frobenius %.4f; 95%% ellipsoid holds %.4f, 95%% sphere (r = %.3g m) holds %.4f; "
                "rms %.3g m\n",
                c.name.c_str(), point_error, eigen_error, pose_error, f_ellipsoid, report.position.bound, f_sphere,
                report.position.rms);
    EXPECT_LT(point_error, 0.03);
    EXPECT_LT(eigen_error, 0.03);
    EXPECT_LT(pose_error, 0.03);
    EXPECT_GE(f_sphere, 0.95);
    EXPECT_NEAR(f_ellipsoid, 0.95, 0.005);  // the ellipsoid is tight: a loose covariance would not pass
    EXPECT_NEAR(report.position.rms, std::sqrt(S_x.trace()), 0.03 * report.position.rms);
  }
}

TEST(KinematicChainWorstCase, ExactOverEveryJointAndOriginComponent) {
  std::mt19937 rng(99);
  std::bernoulli_distribution coin(0.5);
  for (const Case& c : {armCase(), mixedCase()}) {
    SCOPED_TRACE(c.name);
    const std::vector<ErrorComponent> components = errorComponents(c.chain);
    const Eigen::Index n = static_cast<Eigen::Index>(components.size());
    Eigen::VectorXd b(n);
    for (Eigen::Index k = 0; k < n; ++k) b[k] = componentBound(c.chain, components[static_cast<std::size_t>(k)]);
    const UncertainTransform T = c.chain.transform(c.q);
    const PointErrorReport report = pointErrorReport(T, c.q_tip);
    const Vec3 x0 = T.transformPoint(c.q_tip);
    auto displacement = [&](const Eigen::VectorXd& e) -> Vec3 {
      return perturbedPose(c.chain, c.q, components, e) * c.q_tip - x0;
    };
    auto rotation = [&](const Eigen::VectorXd& e) -> Vec3 {
      return messageError(perturbedPose(c.chain, c.q, components, e), T).tail<3>();
    };

    // An independent Jacobian of the tool point and of dtheta by central differences of the exact chain.
    Eigen::MatrixXd J_x(3, n), J_r(3, n);
    for (Eigen::Index k = 0; k < n; ++k) {
      const double h = 1e-6;
      Eigen::VectorXd e = Eigen::VectorXd::Zero(n);
      e[k] = h;
      const Vec3 xp = displacement(e), rp = rotation(e);
      e[k] = -h;
      J_x.col(k) = (xp - displacement(e)) / (2 * h);
      J_r.col(k) = (rp - rotation(e)) / (2 * h);
    }
    const Vec3 c_x = J_x.cwiseAbs() * b, c_r = J_r.cwiseAbs() * b;
    const double axes_error = (c_x - report.point.worst_case_axes).norm() / c_x.norm();
    EXPECT_LE(axes_error, 1e-6);
    EXPECT_LE((c_r - T.orientationWorstCaseAxes()).norm(), 1e-6 * c_r.norm());

    // The vertex sign(J_j) b attains c_j: the plain displacement at the vertex to first order (the remainder is
    // second order, relative size about the sum of the rotation bounds theta_sum), the symmetric difference
    // (dx(v) - dx(-v)) / 2, which cancels the second-order term, to third order (about theta_sum^2).
    double theta_sum = 0.0;
    for (Eigen::Index k = 0; k < n; ++k) {
      const ErrorComponent& ec = components[static_cast<std::size_t>(k)];
      const bool rotary_reading = ec.component == 6 && c.chain.joints()[ec.joint].type != JointType::kPrismatic;
      if (rotary_reading || (ec.component >= 3 && ec.component < 6)) theta_sum += b[k];
    }
    double vertex_error = 0.0, vertex_error_plain = 0.0;
    for (int j = 0; j < 3; ++j) {
      const Eigen::VectorXd v = J_x.row(j).transpose().cwiseSign().cwiseProduct(b);
      const double symmetric = 0.5 * (displacement(v)[j] - displacement(-v)[j]);
      vertex_error = std::max(vertex_error, std::abs(symmetric - report.point.worst_case_axes[j]) / c_x.norm());
      vertex_error_plain =
          std::max(vertex_error_plain, std::abs(displacement(v)[j] - report.point.worst_case_axes[j]) / c_x.norm());
    }
    EXPECT_LE(vertex_error, 0.1 * theta_sum * theta_sum);
    EXPECT_LE(vertex_error_plain, 0.2 * theta_sum);

    // No random vertex of the box exceeds the bound, per axis or in norm (second order allowed).
    double largest_ratio = 0.0;
    for (int s = 0; s < 20000; ++s) {
      Eigen::VectorXd v(n);
      for (Eigen::Index k = 0; k < n; ++k) v[k] = coin(rng) ? b[k] : -b[k];
      const Vec3 dx = displacement(v);
      for (int j = 0; j < 3; ++j) largest_ratio = std::max(largest_ratio, std::abs(dx[j]) / report.point.worst_case_axes[j]);
      EXPECT_LE(dx.norm(), report.position.worst_case * (1 + 0.2 * theta_sum));
    }
    EXPECT_LE(largest_ratio, 1 + 0.2 * theta_sum);
    std::printf("[ measured ] %s: %d error components, rotation bounds sum %.3g rad, worst case %.3g m; "
                "|c - |J|b| / |c| = %.2e; argmax vertex attains c_j to %.2e (symmetric) / %.2e (plain) of |c|; "
                "largest random-vertex |dx_j| / c_j = %.3f\n",
                c.name.c_str(), int(n), theta_sum, report.position.worst_case, axes_error, vertex_error,
                vertex_error_plain, largest_ratio);
  }
}
