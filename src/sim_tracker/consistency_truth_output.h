// surgnav_sim_tracker: the ground truth of the consistency scenario (landmark, the relation of the two patient
// references, the bump); see the header comment of src/surgnav_sim_tracker.cpp for the topics.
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

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/sim/sim_robot.h"
#include "surgnav/sim/sim_scenario.h"

namespace surgnav::sim_tracker {

using namespace surgnav::sim;

std::vector<double> poseVector(const RigidPose& T) {
  const Eigen::Vector4d q = quaternionToXyzw(quaternionFromMatrix(T.R));
  return {T.t.x(), T.t.y(), T.t.z(), q(0), q(1), q(2), q(3)};
}

/// The ground truth of the consistency scenario: the landmark, the relation patient_ref -> patient_ref2 and the bump.
class ConsistencyTruthOutput {
 public:
  ConsistencyTruthOutput(ros::NodeHandle& pnh, const SimScenario& scenario, bool with_ref2)
      : scenario_(scenario), with_ref2_(with_ref2) {
    landmark_pub_ = pnh.advertise<geometry_msgs::PointStamped>("ground_truth/landmark_ct", 1, true);
    const Vec3 l = scenario.landmarkCt();
    pnh.setParam("landmark_ct", std::vector<double>{l.x(), l.y(), l.z()});
    if (with_ref2_) {
      relation_pub_ = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/patient_ref2_in_patient_ref", 100);
      relation_msg_.header.frame_id = "patient_ref";
    }
    const SimScenarioConfig& c = scenario.config();
    if (c.bumpEnabled()) {
      bump_pub_ = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/bump", 1, true);
      const Vec6 z = scenario.bumpRelationChange();
      pnh.setParam("bump/displacement", poseVector(scenario.bumpDisplacement(c.bump_time + c.bump_duration)));
      pnh.setParam("bump/relation_change", std::vector<double>(z.data(), z.data() + 6));
      ROS_INFO("surgnav_sim_tracker: bump of patient_ref at %.3f s: %.3f mm, %.3f deg over %.3f s (the relation to "
               "patient_ref2 changes by %.3f mm, %.3f deg)", c.bump_time, c.bump_translation * 1e3,
               c.bump_rotation * 180.0 / M_PI, c.bump_duration, z.head<3>().norm() * 1e3,
               z.tail<3>().norm() * 180.0 / M_PI);
    }
  }

  /// The latched landmark, once the clock runs.
  void publishStatic(const ros::Time& now) {
    geometry_msgs::PointStamped m;
    m.header.stamp = now;
    m.header.frame_id = "ct";
    const Vec3 l = scenario_.landmarkCt();
    m.point.x = l.x();
    m.point.y = l.y();
    m.point.z = l.z();
    landmark_pub_.publish(m);
  }

  /// One sample at `elapsed` s since the start; ct_pub: the latched true registration, republished after the bump.
  void publish(const ros::Time& stamp, double elapsed, const SimTruth& truth, ros::Publisher& ct_pub) {
    if (with_ref2_) {
      relation_msg_.header.stamp = stamp;
      relation_msg_.pose = ros_conv::toPoseMsg(truth.T_patient_ref_ref2.R, truth.T_patient_ref_ref2.t);
      relation_pub_.publish(relation_msg_);
    }
    const SimScenarioConfig& c = scenario_.config();
    if (!c.bumpEnabled()) return;
    const RigidPose B = scenario_.bumpDisplacement(c.bump_time + c.bump_duration);
    if (!bump_announced_ && elapsed >= c.bump_time) {
      bump_announced_ = true;
      geometry_msgs::PoseStamped m;
      m.header.stamp = stamp;
      m.header.frame_id = "patient_ref";
      m.pose = ros_conv::toPoseMsg(B.R, B.t);
      bump_pub_.publish(m);
      ROS_WARN("surgnav_sim_tracker: t = %.3f s: patient_ref bumped", elapsed);
    }
    if (!registration_moved_ && elapsed >= c.bump_time + c.bump_duration) {
      registration_moved_ = true;
      const RigidPose T = B.inverse() * scenario_.T_patient_ref_ct();
      geometry_msgs::PoseStamped m;
      m.header.stamp = stamp;
      m.header.frame_id = "patient_ref";
      m.pose = ros_conv::toPoseMsg(T.R, T.t);
      ct_pub.publish(m);
    }
  }

 private:
  const SimScenario& scenario_;
  bool with_ref2_ = false;
  bool bump_announced_ = false, registration_moved_ = false;
  ros::Publisher landmark_pub_, relation_pub_, bump_pub_;
  geometry_msgs::PoseStamped relation_msg_;
};

}  // namespace surgnav::sim_tracker
