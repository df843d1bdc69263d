// Serial kinematic chains read from URDF: the ROS-free core of robot-held tools (doc/conventions.md section 8).
//
// The chain is the path of joints from root_link down to tip_link. Joint i is the edge
//   T_parent_child(q) = T_origin * M(q),
// with T_origin = [R, t] from the joint's <origin rpy xyz> (R = Rz(yaw) Ry(pitch) Rx(roll)) and, for the unit
// axis a (in the joint frame, which URDF makes the child link's frame),
//   M(q) = [Rot(a, q), 0]  revolute, continuous (q in rad)
//   M(q) = [I, a q]        prismatic (q in m)
//   M    = identity        fixed.
//
// Errors of joint i (all optional, zero = exact):
// - the reading: q* = q + dq, |dq| <= b_q, sigma_position (rad or m) about / along the axis;
// - the origin: t* = t + dt, R* = Exp(dtheta) R, [dt; dtheta] in the message convention of the PARENT link
//   (doc/conventions.md section 3), sigma_origin over [dx, dy, dz, drx, dry, drz] (m, rad).
// Bounds default to b = k sigma (k = boundSigmas(), 3 unless set; doc/conventions.md section 4). Every joint
// reading and every origin is a separate error source of the returned UncertainTransform, so the chain's
// linearised worst case sum |J| b is exact over every component, and the covariance is the first-order
// parametric sensitivity of the chain (errors of different joints independent).
//
// Joint limits are reported, not enforced. Mimic joints, and floating or planar joints on the chain, are
// refused (ConfigError naming the joint). Joints off the root -> tip path are ignored whatever their type.
#pragma once

#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

enum class JointType { kRevolute, kContinuous, kPrismatic, kFixed };

/// The URDF spelling of a joint type ("revolute", "continuous", "prismatic", "fixed").
const char* jointTypeName(JointType type);

/// Limits as the URDF gives them (reported, not enforced).
struct JointLimits {
  double lower = -std::numeric_limits<double>::infinity();  ///< rad or m; -inf for continuous and fixed joints
  double upper = std::numeric_limits<double>::infinity();   ///< rad or m; +inf for continuous and fixed joints
  double velocity = 0.0;  ///< rad/s or m/s; 0 when the URDF has no <limit>
  double effort = 0.0;    ///< N m or N; 0 when the URDF has no <limit>
};

/// Error model of one joint (scene key joint_errors, doc/conventions.md section 8).
struct JointErrorModel {
  /// Standard deviation of the reading: rad about the axis (revolute, continuous) or m along it (prismatic).
  /// Must be 0 for a fixed joint.
  double sigma_position = 0.0;
  /// Standard deviations of the origin error [dx, dy, dz (m), drx, dry, drz (rad)], message convention in the
  /// joint's parent link (t* = t + dt, R* = Exp(dtheta) R). A link length error is dx (or dy, dz) of the NEXT
  /// joint's origin.
  Vec6 sigma_origin = Vec6::Zero();
  /// Explicit worst-case bound on the reading (rad or m); default k * sigma_position.
  std::optional<double> bound_position;
  /// Explicit worst-case bounds on the origin components (m, rad); default k * sigma_origin.
  std::optional<Vec6> bound_origin;
};

/// One joint of the chain as parsed from the URDF.
struct ChainJoint {
  std::string name;
  JointType type = JointType::kFixed;
  std::string parent_link;
  std::string child_link;
  Mat3 R_parent_joint = Mat3::Identity();  ///< origin rotation, R = Rz(yaw) Ry(pitch) Rx(roll)
  Vec3 t_parent_joint = Vec3::Zero();      ///< origin translation (m), in the parent link
  Vec3 axis = Vec3::UnitX();  ///< unit axis in the joint (= child link) frame; unused for a fixed joint
  JointLimits limits;
  JointErrorModel error;

  bool movable() const { return type != JointType::kFixed; }
};

/// The most joints one JointState may carry (a whole robot cell has a few dozen).
constexpr std::size_t kMaxJointSampleSize = 1000;
/// Checks a sensor_msgs/JointState-style sample: as many names as positions (InvalidInputError naming both
/// lengths), at most kMaxJointSampleSize of them, and no name given twice (InvalidInputError naming the joint).
void checkJointSample(const std::vector<std::string>& names, const std::vector<double>& positions);

class KinematicChain {
 public:
  /// Parses the URDF file at `path` and extracts the chain root_link -> tip_link. ConfigError (naming the file,
  /// link or joint) when the file cannot be read or does not parse, a link is unknown, tip_link is not below
  /// root_link, or a joint on the chain has an unsupported type, a zero axis or a non-finite origin.
  /// root_link == tip_link gives an empty chain (the identity).
  static KinematicChain fromUrdfFile(const std::string& path, const std::string& root_link,
                                     const std::string& tip_link);
  /// As fromUrdfFile, from the URDF XML text itself (a robot_description parameter).
  static KinematicChain fromUrdfString(const std::string& urdf_xml, const std::string& root_link,
                                       const std::string& tip_link);

  const std::string& robotName() const { return robot_name_; }
  const std::string& rootLink() const { return root_link_; }
  const std::string& tipLink() const { return tip_link_; }
  /// The joints from root_link to tip_link: joints()[0].parent_link == rootLink(), the last child is tipLink().
  const std::vector<ChainJoint>& joints() const { return joints_; }
  /// root_link, then the child link of every joint, in chain order.
  std::vector<std::string> linkNames() const;
  /// Index in joints() of the joint called `name`; ConfigError naming it when it is not on the chain.
  std::size_t jointIndex(const std::string& name) const;
  /// Number of movable (non-fixed) joints: the length of a joint-value vector q.
  std::size_t dof() const { return movable_names_.size(); }
  /// Names of the movable joints in chain order (the order of q).
  const std::vector<std::string>& movableJointNames() const { return movable_names_; }
  /// The index in q of joints()[joint], -1 for a fixed joint.
  int positionIndex(std::size_t joint) const { return position_index_.at(joint); }
  /// The joint index of the k-th movable joint (the inverse of positionIndex).
  std::size_t movableJointIndex(std::size_t k) const {
    for (std::size_t i = 0; i < position_index_.size(); ++i)
      if (position_index_[i] == static_cast<int>(k)) return i;
    return position_index_.size();
  }

  /// Sets the error model of joint `name` (ConfigError naming the joint and field when it is not on the chain,
  /// a sigma or bound is negative or not finite, or a fixed joint is given a position error).
  void setJointError(const std::string& name, const JointErrorModel& error);
  /// Multiplier k in b = k sigma for errors without explicit bounds (finite, >= 0; default 3).
  void setBoundSigmas(double k);
  double boundSigmas() const { return bound_sigmas_; }

  /// The movable joints' positions in chain order, taken by name from a JointState-style sample (any order,
  /// names not on the chain ignored). InvalidInputError naming the joint when one is missing or not finite,
  /// and as checkJointSample.
  Eigen::VectorXd positionsFromSample(const std::vector<std::string>& names,
                                      const std::vector<double>& positions) const;

  /// Exact pose T_root_tip for q (movable joints in chain order, rad or m). InvalidInputError when q has the
  /// wrong length (naming both) or a non-finite entry (naming the joint).
  RigidPose forwardKinematics(const Eigen::VectorXd& q) const;
  RigidPose forwardKinematics(const std::vector<std::string>& names,
                                      const std::vector<double>& positions) const;

  /// The edge T_parent_child(q) of joints()[index] (q ignored for a fixed joint) with the covariance of its
  /// origin and reading errors and one error source for each (see the file comment).
  UncertainTransform jointEdge(std::size_t index, double q) const;
  /// As above with `extra_variance` (rad^2 or m^2, >= 0) added to the reading's variance and k sqrt(extra) to its
  /// bound: the motion term of a joint moving at the reading's time uncertainty (motion.h).
  UncertainTransform jointEdge(std::size_t index, double q, double extra_variance) const;
  /// T_root_tip(q) = product of the joint edges, with covariance and every joint's error sources.
  UncertainTransform transform(const Eigen::VectorXd& q) const;
  UncertainTransform transform(const std::vector<std::string>& names, const std::vector<double>& positions) const;

 private:
  KinematicChain() = default;
  static KinematicChain fromUrdf(const std::string& urdf_xml, const std::string& source,
                                 const std::string& root_link, const std::string& tip_link);
  void checkPositions(const Eigen::VectorXd& q) const;
  void rebuildErrors(std::size_t index);
  // The reading error E of joint `index` with this variance and bound (the identity when both are 0).
  UncertainTransform readingError(std::size_t index, double variance, double bound) const;
  // jointEdge without the checks.
  UncertainTransform edge(std::size_t index, double q) const;
  // M(q) of joint `index`, exact.
  void jointMotion(std::size_t index, double q, Mat3* R, Vec3* t) const;

  std::string robot_name_;
  std::string root_link_;
  std::string tip_link_;
  std::vector<ChainJoint> joints_;
  std::vector<std::string> movable_names_;
  std::vector<int> position_index_;  // per joint: its index in q, -1 for a fixed joint
  double bound_sigmas_ = kDefaultBoundSigmas;
  // Per joint, built from its error model: T_origin with the origin error, and the reading error as a
  // transform at the identity (M(q + dq) = M(q) * E(dq)), so that jointEdge = T_origin * M(q) * E.
  std::vector<UncertainTransform> T_parent_joint_;
  std::vector<UncertainTransform> E_reading_;
};

}  // namespace surgnav
