#include "surgnav/sim/sim_robot.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav::sim {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

void requireFinite(const std::vector<double>& v, const char* field) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw InvalidInputError(std::string("sim arm trajectory: ") + field + "[" + std::to_string(i) + "] is not finite");
    }
  }
}

Vec6 standardNormal6(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Vec6 z;
  for (int i = 0; i < 6; ++i) z(i) = normal(rng);
  return z;
}

}  // namespace

Mat6 covarianceSqrt(const Mat6& C) {
  Eigen::SelfAdjointEigenSolver<Mat6> eig(0.5 * (C + C.transpose()));
  return eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
}

RigidPose perturbed(const RigidPose& T, const Vec6& error) {
  return RigidPose{expSO3(error.tail<3>()) * T.R, T.t + error.head<3>()};
}

// ----- trajectory -----

void SimArmTrajectoryConfig::validate() const {
  const std::size_t n = SimArmTrajectory::jointNames().size();
  auto length = [n](const std::vector<double>& v, const char* field) {
    if (v.size() != n) {
      throw InvalidInputError(std::string("sim arm trajectory: ") + field + " has " + std::to_string(v.size()) +
                              " values for " + std::to_string(n) + " joints");
    }
  };
  length(home, "home");
  length(amplitude, "amplitude");
  length(period, "period");
  requireFinite(home, "home");
  requireFinite(amplitude, "amplitude");
  requireFinite(period, "period");
  for (std::size_t i = 0; i < n; ++i) {
    if (!(period[i] > 0.0)) {
      throw InvalidInputError("sim arm trajectory: period[" + std::to_string(i) + "] (" +
                              SimArmTrajectory::jointNames()[i] + ") must be > 0 s");
    }
  }
  if (!std::isfinite(ramp) || ramp < 0.0) throw InvalidInputError("sim arm trajectory: ramp must be finite and >= 0 s");
  for (std::size_t k = 0; k < calibration_poses.size(); ++k) {
    const std::string field = "calibration_poses[" + std::to_string(k) + "]";
    length(calibration_poses[k], field.c_str());
    requireFinite(calibration_poses[k], field.c_str());
  }
  if (!(std::isfinite(calibration_move) && calibration_move > 0.0 && std::isfinite(calibration_hold) &&
        calibration_hold > 0.0)) {
    throw InvalidInputError("sim arm trajectory: calibration_move and calibration_hold must be finite and > 0 s");
  }
}

std::vector<std::vector<double>> SimArmTrajectoryConfig::handEyePoses(int n) {
  // Per joint an amplitude and an irrational step: pose k offsets joint i by a_i sin(2 pi k phi_i + i), so the n
  // poses cover each joint's range without a pattern shared between joints (rotation about every axis).
  const double amplitude[6] = {0.2, 0.12, 0.15, 0.6, 0.6, 0.6};
  const double step[6] = {0.6180339887, 0.4142135624, 0.7320508076, 0.2360679775, 0.3166247904, 0.6457513111};
  std::vector<std::vector<double>> poses;
  for (int k = 0; k < n; ++k) {
    std::vector<double> q(6);
    for (int i = 0; i < 6; ++i) q[i] = amplitude[i] * std::sin(kTwoPi * (k + 1) * step[i] + i);
    q[1] -= 0.1;  // shoulder lift and elbow: the probe off the skin (1 to 30 cm) while the hand turns
    q[2] -= 0.1;
    poses.push_back(q);
  }
  return poses;
}

const std::vector<std::string>& SimArmTrajectory::jointNames() {
  static const std::vector<std::string> names{"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                              "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  return names;
}

SimArmTrajectory::SimArmTrajectory(const SimArmTrajectoryConfig& config) : config_(config) { config_.validate(); }

double SimArmTrajectory::calibrationDuration() const {
  const std::size_t n = config_.calibration_poses.size();
  return n == 0 ? 0.0 : n * (config_.calibration_move + config_.calibration_hold) + config_.calibration_move;
}

int SimArmTrajectory::heldPose(double t) const {
  const SimArmTrajectoryConfig& c = config_;
  if (t < 0.0 || t >= calibrationDuration() - c.calibration_move) return -1;
  const double slot = c.calibration_move + c.calibration_hold;
  const int k = static_cast<int>(t / slot);
  return t - k * slot >= c.calibration_move ? k : -1;
}

void SimArmTrajectory::sample(double t, Eigen::VectorXd& q, Eigen::VectorXd& qd) const {
  const SimArmTrajectoryConfig& c = config_;
  t = std::max(t, 0.0);
  const std::size_t n_poses = c.calibration_poses.size();
  if (t < calibrationDuration()) {
    // The hand-eye poses: a quintic move from the previous pose (home before the first, home after the last).
    const double slot = c.calibration_move + c.calibration_hold;
    const std::size_t k = std::min(static_cast<std::size_t>(t / slot), n_poses);
    const double tau = std::min((t - k * slot) / c.calibration_move, 1.0);
    const double s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    const double ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / c.calibration_move;
    const std::size_t n = c.home.size();
    q.resize(n);
    qd.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double from = k == 0 ? 0.0 : c.calibration_poses[k - 1][i];
      const double to = k < n_poses ? c.calibration_poses[k][i] : 0.0;
      q(i) = c.home[i] + from + s * (to - from);
      qd(i) = tau < 1.0 ? ds * (to - from) : 0.0;
    }
    return;
  }
  t -= calibrationDuration();
  // Time warp: s' = t / r while ramping (the velocities grow linearly from rest), then 1.
  const double r = c.ramp;
  const double s = t < r ? 0.5 * t * t / r : t - 0.5 * r;
  const double ds = t < r ? t / r : 1.0;
  const std::size_t n = c.home.size();
  q.resize(n);
  qd.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double w = kTwoPi / c.period[i];
    q(i) = c.home[i] + c.amplitude[i] * std::sin(w * s);
    qd(i) = c.amplitude[i] * w * std::cos(w * s) * ds;
  }
}

Eigen::VectorXd SimArmTrajectory::position(double t) const {
  Eigen::VectorXd q, qd;
  sample(t, q, qd);
  return q;
}

Eigen::VectorXd SimArmTrajectory::velocity(double t) const {
  Eigen::VectorXd q, qd;
  sample(t, q, qd);
  return qd;
}

// ----- the true robot -----

SimRobot::SimRobot(const KinematicChainConfig& chain, const StaticEdge* image_edge, unsigned seed, bool draw_errors,
                   const SimArmTrajectoryConfig& trajectory)
    : config_(chain), trajectory_(trajectory), draw_errors_(draw_errors) {
  const std::string what = "sim robot: kinematic chain '" + config_.name + "'";
  if (!config_.chain) throw InvalidInputError(what + ": no chain loaded");
  const KinematicChain& kc = *config_.chain;
  const std::vector<std::string>& scripted = SimArmTrajectory::jointNames();
  const std::vector<std::string>& movable = kc.movableJointNames();
  for (std::size_t i = 0; i < std::max(scripted.size(), movable.size()); ++i) {
    if (i >= movable.size() || i >= scripted.size() || movable[i] != scripted[i]) {
      std::ostringstream s;
      s << what << ": the scenario scripts the joints of surgnav_arm6 in order (joint " << i + 1 << " '"
        << (i < scripted.size() ? scripted[i] : "(none)") << "'), the chain has '"
        << (i < movable.size() ? movable[i] : "(none)") << "' there";
      throw InvalidInputError(s.str());
    }
  }
  if (image_edge) {
    const std::vector<std::string> links = kc.linkNames();
    if (std::find(links.begin(), links.end(), image_edge->parent) == links.end()) {
      throw InvalidInputError(what + ": the image frame '" + image_edge->child + "' hangs off '" + image_edge->parent +
                              "', which is not a link of the chain");
    }
    has_image_ = true;
    image_edge_ = *image_edge;
  }
  for (const ChainJoint& j : kc.joints()) {
    if (j.movable()) sigma_position_.push_back(j.error.sigma_position);
  }

  // The fixed errors, in one order (joints in chain order, base, image), from their own stream of the seed.
  errors_.origin.assign(kc.joints().size(), Vec6::Zero());
  if (!draw_errors_) return;
  std::seed_seq seq{seed, 0x20b07u};
  std::mt19937 rng(seq);
  for (std::size_t i = 0; i < kc.joints().size(); ++i) {
    errors_.origin[i] = kc.joints()[i].error.sigma_origin.cwiseProduct(standardNormal6(rng));
  }
  errors_.base = covarianceSqrt(config_.attachment.covariance()) * standardNormal6(rng);
  if (has_image_) errors_.image = covarianceSqrt(image_edge_.covariance()) * standardNormal6(rng);
}

RigidPose SimRobot::linkPose(const Eigen::VectorXd& q, const std::string& link, bool true_robot) const {
  const KinematicChain& kc = *config_.chain;
  if (q.size() != static_cast<Eigen::Index>(kc.dof())) {
    throw InvalidInputError("sim robot: " + std::to_string(q.size()) + " joint values for " + std::to_string(kc.dof()) +
                            " joints of chain '" + config_.name + "'");
  }
  RigidPose T = config_.attachment.transform().pose();
  if (true_robot) T = perturbed(T, errors_.base);
  if (link == kc.rootLink()) return T;
  for (std::size_t i = 0; i < kc.joints().size(); ++i) {
    const int k = kc.positionIndex(i);
    const UncertainTransform E = kc.jointEdge(i, k < 0 ? 0.0 : q(k));
    RigidPose edge{E.rotation(), E.translation()};
    if (true_robot) {
      // The origin error acts on T_origin only: [Exp(dth) R_o, t_o + dt] M(q) = L * (T_origin M(q)) with
      // L = [Exp(dth), t_o + dt - Exp(dth) t_o] (the rotation about the joint's origin point, then the shift).
      const ChainJoint& j = kc.joints()[i];
      const Mat3 dR = expSO3(errors_.origin[i].tail<3>());
      const RigidPose L{dR, j.t_parent_joint + errors_.origin[i].head<3>() - dR * j.t_parent_joint};
      edge = L * edge;
    }
    T = T * edge;
    if (kc.joints()[i].child_link == link) return T;
  }
  throw InvalidInputError("sim robot: '" + link + "' is not a link of chain '" + config_.name + "'");
}

RigidPose SimRobot::imagePose(const Eigen::VectorXd& q, bool true_robot) const {
  if (!has_image_) throw InvalidInputError("sim robot: chain '" + config_.name + "' holds no image frame");
  RigidPose T_link_image = image_edge_.transform().pose();
  if (true_robot) T_link_image = perturbed(T_link_image, errors_.image);
  return linkPose(q, image_edge_.parent, true_robot) * T_link_image;
}

Eigen::VectorXd SimRobot::measure(const Eigen::VectorXd& q_true, std::mt19937& rng) const {
  Eigen::VectorXd q = q_true;
  if (!draw_errors_) return q;
  std::normal_distribution<double> normal(0.0, 1.0);
  for (Eigen::Index i = 0; i < q.size() && i < static_cast<Eigen::Index>(sigma_position_.size()); ++i) {
    q(i) += sigma_position_[i] * normal(rng);
  }
  return q;
}

}  // namespace surgnav::sim
