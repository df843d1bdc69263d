// Test-side reference implementations for kinematic chains, written from the definitions only
// (doc/conventions.md sections 3 and 8), independent of the chain's propagation code.
#pragma once

#include <string>
#include <vector>

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>

#include "surgnav/core/kinematic_chain.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace test {

inline std::string urdfPath(const std::string& relative) { return std::string(SURGNAV_SOURCE_DIR) + "/" + relative; }

/// One error component of the chain: joint `joint`, origin component 0..5 ([dx dy dz drx dry drz]) or 6 for
/// the reading.
struct ErrorComponent {
  std::size_t joint;
  int component;
};

/// Every component that the chain's error models make non-zero (sigma or bound > 0), in chain order.
inline std::vector<ErrorComponent> errorComponents(const KinematicChain& chain) {
  std::vector<ErrorComponent> out;
  for (std::size_t i = 0; i < chain.joints().size(); ++i) {
    const JointErrorModel& e = chain.joints()[i].error;
    for (int k = 0; k < 6; ++k) {
      if (e.sigma_origin[k] > 0.0 || (e.bound_origin && (*e.bound_origin)[k] > 0.0)) out.push_back({i, k});
    }
    if (chain.joints()[i].movable() && (e.sigma_position > 0.0 || e.bound_position.value_or(0.0) > 0.0)) {
      out.push_back({i, 6});
    }
  }
  return out;
}

inline double componentSigma(const KinematicChain& chain, const ErrorComponent& c) {
  const JointErrorModel& e = chain.joints()[c.joint].error;
  return c.component == 6 ? e.sigma_position : e.sigma_origin[c.component];
}

inline double componentBound(const KinematicChain& chain, const ErrorComponent& c) {
  const JointErrorModel& e = chain.joints()[c.joint].error;
  const double k = chain.boundSigmas();
  if (c.component == 6) return e.bound_position.value_or(k * e.sigma_position);
  return e.bound_origin ? (*e.bound_origin)[c.component] : k * e.sigma_origin[c.component];
}

/// T_root_tip of the chain with every error applied exactly: origin i is [Exp(dtheta) R, t + dt] (parent link
/// frame), joint i is at q_i + dq_i. `errors[n]` is the value of components[n].
inline Eigen::Isometry3d perturbedPose(const KinematicChain& chain, const Eigen::VectorXd& q,
                                       const std::vector<ErrorComponent>& components,
                                       const Eigen::VectorXd& errors) {
  const std::size_t n = chain.joints().size();
  std::vector<Vec6> m(n, Vec6::Zero());
  std::vector<double> dq(n, 0.0);
  for (std::size_t c = 0; c < components.size(); ++c) {
    if (components[c].component == 6) {
      dq[components[c].joint] += errors[static_cast<Eigen::Index>(c)];
    } else {
      m[components[c].joint][components[c].component] += errors[static_cast<Eigen::Index>(c)];
    }
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Index k = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const ChainJoint& j = chain.joints()[i];
    Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
    T_parent_joint.linear() = expSO3(m[i].tail<3>()) * j.R_parent_joint;
    T_parent_joint.translation() = j.t_parent_joint + m[i].head<3>();
    Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
    if (j.movable()) {
      const double value = q[k++] + dq[i];
      if (j.type == JointType::kPrismatic) {
        M.translation() = value * j.axis;
      } else {
        M.linear() = rodrigues(j.axis, value);
      }
    }
    T = T * T_parent_joint * M;
  }
  return T;
}

/// The KDL chain of the parsed joints (as kdl_parser builds it: each segment is its joint's origin, the joint
/// axis expressed in the parent link and placed at the origin).
inline KDL::Chain kdlChain(const KinematicChain& chain) {
  KDL::Chain kdl;
  for (const ChainJoint& j : chain.joints()) {
    const Mat3& R = j.R_parent_joint;
    const KDL::Frame F_parent_joint(
        KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
        KDL::Vector(j.t_parent_joint.x(), j.t_parent_joint.y(), j.t_parent_joint.z()));
    const Vec3 a = j.axis;
    const KDL::Vector axis_parent = F_parent_joint.M * KDL::Vector(a.x(), a.y(), a.z());
    KDL::Joint joint(j.name, KDL::Joint::Fixed);
    if (j.type == JointType::kPrismatic) {
      joint = KDL::Joint(j.name, F_parent_joint.p, axis_parent, KDL::Joint::TransAxis);
    } else if (j.movable()) {
      joint = KDL::Joint(j.name, F_parent_joint.p, axis_parent, KDL::Joint::RotAxis);
    }
    kdl.addSegment(KDL::Segment(j.child_link, joint, F_parent_joint));
  }
  return kdl;
}

}  // namespace test
}  // namespace surgnav
