// surgnav_sim_tracker: the simulated arm's outputs (JointState and the image's ground truth); see the header comment
// of src/surgnav_sim_tracker.cpp for the topics and parameters.
#pragma once

#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <geometry_msgs/PointStamped.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/JointState.h>
#include <std_msgs/Header.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/sim/sim_robot.h"
#include "surgnav/sim/sim_scenario.h"

namespace surgnav::sim_tracker {

using namespace surgnav::sim;

/// The simulated arm holding the ultrasound probe (sim_robot.h): its JointState, the ground truth of the image, and
/// with a tracked body 'arm_marker' in the scene the marker on its flange (for the hand-eye calibration).
class RobotOutput {
 public:
  RobotOutput(ros::NodeHandle& nh, ros::NodeHandle& pnh, const SceneConfig& scene, const KinematicChainConfig& chain,
              unsigned seed, bool noise)
      : robot_(chain, imageEdge(scene, chain), seed, noise, trajectoryConfig(pnh)), noise_rng_(seeded(seed, 0x10147u)),
        marker_rng_(seeded(seed, 0x3a7cu)), noise_(noise) {
    joint_pub_ = nh.advertise<sensor_msgs::JointState>(chain.joint_states_topic, 100);
    setUpMarker(nh, pnh, scene, chain);
    joint_msg_.name = robot_.chain().movableJointNames();
    const TrackedBodyConfig* ref = scene.findTrackedBody("patient_ref");
    with_ref_ = ref && ref->parent == chain.parent;
    if (robot_.hasImage()) {
      for (const WatchConfig& w : scene.watches) {
        if (w.source == robot_.imageEdge().child) {
          point_ = w.point;
          break;
        }
      }
      image_msg_.header.frame_id = point_msg_.header.frame_id = chain.parent;
      point_ref_msg_.header.frame_id = "patient_ref";
      image_pub_ = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/" + robot_.imageEdge().child, 100);
      point_pub_ = pnh.advertise<geometry_msgs::PointStamped>("ground_truth/" + robot_.imageEdge().child + "_point", 100);
      if (with_ref_) {
        point_ref_pub_ = pnh.advertise<geometry_msgs::PointStamped>(
            "ground_truth/" + robot_.imageEdge().child + "_point_in_patient_ref", 100);
      }
    } else {
      ROS_WARN("surgnav_sim_tracker: no static edge 'us_image' under a link of chain '%s': joint states only",
               chain.name.c_str());
    }
    setParameters(pnh);
    ROS_INFO("surgnav_sim_tracker: robot '%s' (%zu joints) on %s, %s", chain.name.c_str(), joint_msg_.name.size(),
             chain.joint_states_topic.c_str(), noise ? "drawn link/base/image errors and joint noise" : "exact");
  }

  /// One sample at scenario time t (s since the start); T_parent_ref: the true patient reference pose.
  void publish(const ros::Time& stamp, double t, const RigidPose& T_parent_ref) {
    robot_.trajectory().sample(t, q_, qd_);
    if (marker_) publishMarker(stamp, t);
    if (robot_.hasImage()) {
      const RigidPose T = robot_.imagePose(q_);
      const Vec3 p = T * point_;
      image_msg_.header.stamp = point_msg_.header.stamp = point_ref_msg_.header.stamp = stamp;
      image_msg_.pose = ros_conv::toPoseMsg(T.R, T.t);
      image_pub_.publish(image_msg_);
      setPoint(point_msg_, p);
      point_pub_.publish(point_msg_);
      if (with_ref_) {
        setPoint(point_ref_msg_, T_parent_ref.inverse() * p);
        point_ref_pub_.publish(point_ref_msg_);
      }
    }
    const Eigen::VectorXd q_read = robot_.measure(q_, noise_rng_);
    joint_msg_.header.stamp = stamp;
    joint_msg_.position.assign(q_read.data(), q_read.data() + q_read.size());
    joint_msg_.velocity.assign(qd_.data(), qd_.data() + qd_.size());
    joint_pub_.publish(joint_msg_);
  }

 private:
  // ~robot/hand_eye_poses (int, default 0): that many hand-eye poses before the sweep (sim_robot.h), each reached in
  // ~robot/calibration_move s (default 1.5) and held ~robot/calibration_hold s (default 1.0).
  static SimArmTrajectoryConfig trajectoryConfig(ros::NodeHandle& pnh) {
    SimArmTrajectoryConfig c;
    int n = 0;
    pnh.param("robot/hand_eye_poses", n, 0);
    if (n < 0 || n > 200) throw InvalidInputError("~robot/hand_eye_poses must be in [0, 200], got " + std::to_string(n));
    c.calibration_poses = SimArmTrajectoryConfig::handEyePoses(n);
    pnh.param("robot/calibration_move", c.calibration_move, c.calibration_move);
    pnh.param("robot/calibration_hold", c.calibration_hold, c.calibration_hold);
    return c;
  }

  // The marker: the scene's body 'arm_marker' (PoseStamped, in the chain's parent frame), on tool0 at
  // simArmMarkerMount(), measured with its own error model (markers: FLE and refit; fixed: a Gaussian draw).
  void setUpMarker(ros::NodeHandle& nh, ros::NodeHandle& pnh, const SceneConfig& scene, const KinematicChainConfig& chain) {
    const TrackedBodyConfig* tb = scene.findTrackedBody(kSimArmMarkerFrame);
    if (!tb) return;
    if (tb->parent != chain.parent || tb->message_type != TrackerMessageType::PoseStamped) {
      ROS_WARN("surgnav_sim_tracker: '%s' must be a PoseStamped body in '%s' to be simulated: not simulated",
               tb->frame.c_str(), chain.parent.c_str());
      return;
    }
    marker_ = *tb;
    marker_pub_ = nh.advertise<geometry_msgs::PoseStamped>(tb->topic, 100);
    marker_msg_.header.frame_id = tb->frame_id.empty() ? tb->parent : tb->frame_id;
    const BodyErrorModelConfig& em = tb->error_model;
    if (em.type == BodyErrorModelType::Markers) {
      marker_sim_.emplace(em.markers, em.marker_covariances);
    } else {
      marker_cov_sqrt_ = covarianceSqrt(em.covariance);
    }
    hand_eye_pub_ = pnh.advertise<std_msgs::Header>("robot/hand_eye_pose", 1000, true);
    const RigidPose base = robot_.linkPose(robot_.trajectory().position(0.0), robot_.chain().rootLink());
    pnh.setParam("robot/true_base", poseParam(base));
    pnh.setParam("robot/true_marker_mount", poseParam(simArmMarkerMount()));
    pnh.setParam("robot/marker_link", kSimArmMarkerLink);
    pnh.setParam("robot/hand_eye_poses", static_cast<int>(robot_.trajectory().config().calibration_poses.size()));
    ROS_INFO("surgnav_sim_tracker: marker '%s' on link '%s' (%s), %zu hand-eye poses", tb->frame.c_str(),
             kSimArmMarkerLink.c_str(), tb->topic.c_str(), robot_.trajectory().config().calibration_poses.size());
  }

  // The marker's measurement, and the stamp of each hand-eye pose (announced once, half-way into its hold).
  void publishMarker(const ros::Time& stamp, double t) {
    RigidPose T = robot_.linkPose(q_, kSimArmMarkerLink) * simArmMarkerMount();
    if (noise_) {
      if (marker_sim_) {
        T = marker_sim_->measure(T, marker_rng_);
      } else {
        std::normal_distribution<double> normal(0.0, 1.0);
        Vec6 z;
        for (int i = 0; i < 6; ++i) z(i) = normal(marker_rng_);
        T = perturbed(T, marker_cov_sqrt_ * z);
      }
    }
    marker_msg_.header.stamp = stamp;
    marker_msg_.pose = ros_conv::toPoseMsg(T.R, T.t / marker_->unit_scale);
    marker_pub_.publish(marker_msg_);
    const SimArmTrajectoryConfig& c = robot_.trajectory().config();
    const int k = robot_.trajectory().heldPose(t);
    const double into = t - k * (c.calibration_move + c.calibration_hold) - c.calibration_move;
    if (k >= 0 && k == announced_ && into >= 0.5 * c.calibration_hold) {
      std_msgs::Header h;
      h.seq = static_cast<uint32_t>(k);
      h.stamp = stamp;
      h.frame_id = "hand_eye_pose";
      hand_eye_pub_.publish(h);
      ++announced_;
    }
  }

  static std::vector<double> poseParam(const RigidPose& T) {
    const Eigen::Quaterniond q(T.R);
    return {T.t.x(), T.t.y(), T.t.z(), q.x(), q.y(), q.z(), q.w()};
  }

  static const StaticEdge* imageEdge(const SceneConfig& scene, const KinematicChainConfig& chain) {
    const StaticEdge* e = scene.findStaticEdge("us_image");
    if (!e) return nullptr;
    const std::vector<std::string> links = chain.chain->linkNames();
    return std::find(links.begin(), links.end(), e->parent) == links.end() ? nullptr : e;
  }
  // The joint and marker noise have their own streams: the optical noise sequence of a seed is the same with or
  // without a robot.
  static std::mt19937 seeded(unsigned seed, unsigned salt) {
    std::seed_seq seq{seed, salt};
    return std::mt19937(seq);
  }
  static void setPoint(geometry_msgs::PointStamped& m, const Vec3& p) {
    m.point.x = p.x();
    m.point.y = p.y();
    m.point.z = p.z();
  }
  static std::vector<double> asVector(const Vec6& v) { return std::vector<double>(v.data(), v.data() + 6); }

  void setParameters(ros::NodeHandle& pnh) const {
    pnh.setParam("robot/joint_names", joint_msg_.name);
    pnh.setParam("robot/image_point", std::vector<double>{point_.x(), point_.y(), point_.z()});
    pnh.setParam("robot/base_error", asVector(robot_.errors().base));
    pnh.setParam("robot/image_error", asVector(robot_.errors().image));
    std::vector<std::string> origins;
    const auto& joints = robot_.chain().joints();
    for (std::size_t i = 0; i < joints.size(); ++i) {
      const Vec6& e = robot_.errors().origin[i];
      if (e.isZero()) continue;
      char buf[256];
      std::snprintf(buf, sizeof buf, "%s %.9g %.9g %.9g %.9g %.9g %.9g", joints[i].name.c_str(), e(0), e(1), e(2),
                    e(3), e(4), e(5));
      origins.emplace_back(buf);
    }
    pnh.setParam("robot/origin_errors", origins);
  }

  SimRobot robot_;
  std::mt19937 noise_rng_;
  std::mt19937 marker_rng_;  // its own stream: the joint noise of a seed is the same with or without a marker
  bool noise_ = true;
  std::optional<TrackedBodyConfig> marker_;
  std::optional<MarkerPoseSimulator> marker_sim_;
  Mat6 marker_cov_sqrt_ = Mat6::Zero();
  int announced_ = 0;
  ros::Publisher marker_pub_, hand_eye_pub_;
  geometry_msgs::PoseStamped marker_msg_;
  bool with_ref_ = false;
  Vec3 point_ = Vec3::Zero();
  Eigen::VectorXd q_, qd_;
  ros::Publisher joint_pub_, image_pub_, point_pub_, point_ref_pub_;
  sensor_msgs::JointState joint_msg_;
  geometry_msgs::PoseStamped image_msg_;
  geometry_msgs::PointStamped point_msg_, point_ref_msg_;
};

}  // namespace surgnav::sim_tracker
