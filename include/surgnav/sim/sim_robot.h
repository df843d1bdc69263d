// The simulated robot of the robot scene (config/robot_us_scene.yaml): a 6-joint arm (config/urdf/surgnav_arm6.urdf)
// holding an ultrasound probe over the patient. ROS-free; the ROS node is src/surgnav_sim_tracker.cpp.
//
// Trajectory (SimArmTrajectory): joint space, q(t) = home + A sin(2 pi s(t) / P) per joint, with the time warp
// s(t) = t^2 / (2 r) for t < r and t - r / 2 after, so the arm starts at rest at home and its velocities ramp up
// linearly over r s (positions and velocities continuous). At the defaults the shoulder pan (20 s period) and the
// wrist sweep the image over about 12 cm along the patient, shoulder lift and elbow move it in and out by about
// 1 cm, and the wrist tilts the probe by up to 7 deg; the tip stays within about 1 cm of the skin. Joint speeds
// stay below 0.07 rad/s (the URDF allows 3.15). The home configuration puts the probe tip on the skin at tracker (0.15, -0.15, -1.435),
// probe axis pointing down (-z), for the robot scene's base registration; a scene with another base puts the
// sweep elsewhere.
//
// The true robot (SimRobot) differs from what the node knows (the URDF and the scene's sigmas) by errors drawn
// ONCE from the scene's own error model (std::mt19937 from the seed), and then fixed for the run:
// - every joint origin with a sigma_origin: [dt; dtheta] ~ N(0, diag(sigma_origin^2)), applied as the core
//   defines it (kinematic_chain.h): t* = t + dt, R* = Exp(dtheta) R in the joint's parent link;
// - the base registration (the chain's attachment T_parent_root): [dt; dtheta] ~ N(0, covariance), t* = t + dt,
//   R* = Exp(dtheta) R in the parent (tracker) frame;
// - the image calibration (the static edge of the image frame under a chain link), likewise in that link.
// Each JointState reading is the true joint value plus fresh N(0, sigma_position^2) noise (measure()).
// The kinematics are the core's: KinematicChain::jointEdge per joint, with the drawn origin error applied on the
// left of the nominal edge.
#pragma once

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/static_edge.h"
#include "surgnav/core/types.h"

namespace surgnav::sim {

/// The chain name the scenario scripts (the scene's kinematic_chains entry).
inline const std::string kSimArmChainName = "arm";
/// The tracked marker on the arm's flange (hand-eye calibration, config/robot_hand_eye_scene.yaml): its frame, the
/// link that holds it, and its true mount T_tool0_marker (what ~calibrate_hand_eye must find as X).
inline const std::string kSimArmMarkerFrame = "arm_marker";
inline const std::string kSimArmMarkerLink = "tool0";
inline RigidPose simArmMarkerMount() { return RigidPose{matrixFromRpy(0.3, -0.2, 0.5), Vec3(0.02, -0.03, 0.08)}; }

/// A square root L (L L^T = C) of a symmetric PSD matrix, robust for semi-definite ones (zero rows allowed).
Mat6 covarianceSqrt(const Mat6& C);

struct SimArmTrajectoryConfig {
  /// rad, chain order (shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3).
  std::vector<double> home{-0.2212, -1.5774, 1.6952, -1.3806, -1.3093, 0.627};
  std::vector<double> amplitude{0.09, 0.025, -0.04, 0.03, 0.07, 0.10};  ///< rad
  std::vector<double> period{20.0, 13.0, 13.0, 17.0, 7.0, 11.0};        ///< s, > 0
  double ramp = 2.0;  ///< s over which the velocities ramp up from rest (>= 0)
  /// Hand-eye poses visited before the sweep (joint offsets from home, rad, chain order; none by default): pose k
  /// is reached by a quintic move of calibration_move s from the previous one (home for the first) and held for
  /// calibration_hold s; after the last, a move back to home, then the sweep (its time starts there, at rest).
  std::vector<std::vector<double>> calibration_poses;
  double calibration_move = 1.5;  ///< s, > 0
  double calibration_hold = 1.0;  ///< s, > 0

  /// n deterministic hand-eye poses spreading the hand's rotation over tens of degrees about every axis (the wrist
  /// joints +-0.6 rad, the arm joints +-0.2 rad, a low-discrepancy pattern), the arm lifted by 0.1 rad at the shoulder and the elbow so
  /// that the probe stays 1 to 30 cm above the skin.
  static std::vector<std::vector<double>> handEyePoses(int n);

  /// Throws InvalidInputError naming the field on a wrong length, a non-finite value, a period <= 0 or ramp < 0.
  void validate() const;
};

/// The scripted joint trajectory of surgnav_arm6 (see the file comment).
class SimArmTrajectory {
 public:
  /// The six joints it scripts, in chain order.
  static const std::vector<std::string>& jointNames();

  explicit SimArmTrajectory(const SimArmTrajectoryConfig& config = SimArmTrajectoryConfig());

  const SimArmTrajectoryConfig& config() const { return config_; }
  /// Joint positions (rad) and velocities (rad/s) at time t >= 0 (s since the start; t < 0 is t = 0).
  void sample(double t, Eigen::VectorXd& q, Eigen::VectorXd& qd) const;
  /// s the hand-eye poses take, the return to home included (0 without them); the sweep starts then.
  double calibrationDuration() const;
  /// The hand-eye pose held at t (index into calibration_poses), or -1 while moving or sweeping.
  int heldPose(double t) const;
  Eigen::VectorXd position(double t) const;
  Eigen::VectorXd velocity(double t) const;

 private:
  SimArmTrajectoryConfig config_;
};

/// Errors of the true robot, drawn once (message convention, see the file comment).
struct SimRobotErrors {
  std::vector<Vec6> origin;   ///< per joint of KinematicChain::joints(), [dt; dtheta] in the parent link
  Vec6 base = Vec6::Zero();   ///< of T_parent_root (the chain's attachment), parent frame
  Vec6 image = Vec6::Zero();  ///< of T_link_image (the image calibration), in its parent link
};

class SimRobot {
 public:
  /// chain: the scene's chain entry (loaded URDF with the joint errors, attachment); image_edge: the static edge
  /// of the image frame, whose parent must be a link of the chain (nullptr: no image). The chain must have the
  /// six movable joints the trajectory scripts (InvalidInputError naming the chain and the joint otherwise).
  /// draw_errors = false: the true robot is the nominal one and measure() adds no noise.
  SimRobot(const KinematicChainConfig& chain, const StaticEdge* image_edge, unsigned seed, bool draw_errors = true,
           const SimArmTrajectoryConfig& trajectory = SimArmTrajectoryConfig());

  const KinematicChainConfig& config() const { return config_; }
  const KinematicChain& chain() const { return *config_.chain; }
  const SimArmTrajectory& trajectory() const { return trajectory_; }
  const SimRobotErrors& errors() const { return errors_; }
  bool hasImage() const { return has_image_; }
  /// The image frame's static edge (valid when hasImage()).
  const StaticEdge& imageEdge() const { return image_edge_; }

  /// Pose of `link` (a chain link) in the chain's parent frame for joint values q (chain order), through the base
  /// attachment: with the drawn errors (true = true) or as the node computes it from the URDF (true = false).
  /// InvalidInputError naming the link when it is not on the chain.
  RigidPose linkPose(const Eigen::VectorXd& q, const std::string& link, bool true_robot = true) const;
  /// T_parent_image: the image frame in the chain's parent frame (requires hasImage()).
  RigidPose imagePose(const Eigen::VectorXd& q, bool true_robot = true) const;
  /// One JointState reading of the true joint values: q + N(0, sigma_position^2) per joint (none without errors).
  Eigen::VectorXd measure(const Eigen::VectorXd& q_true, std::mt19937& rng) const;

 private:
  KinematicChainConfig config_;
  SimArmTrajectory trajectory_;
  SimRobotErrors errors_;
  bool draw_errors_ = true;
  bool has_image_ = false;
  StaticEdge image_edge_;
  std::vector<double> sigma_position_;  // per movable joint, chain order
};

/// Applies a message-convention error [dt; dtheta] to a pose: t* = t + dt, R* = Exp(dtheta) R.
RigidPose perturbed(const RigidPose& T, const Vec6& error);

}  // namespace surgnav::sim
