// surgnav_sim_tracker: the outputs of the scripted tracked bodies (publishers for the scene's message types,
// reusable messages, the noise model of each body); see the header comment of src/surgnav_sim_tracker.cpp.
#pragma once

#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <geometry_msgs/PoseArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <ros/ros.h>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/sim/sim_robot.h"
#include "surgnav/sim/sim_scenario.h"

namespace surgnav::sim_tracker {

using namespace surgnav::sim;

/// One simulated tracked body and its reusable messages.
struct BodyOutput {
  SimBody body = SimBody::Pointer;
  TrackedBodyConfig config;
  ros::Publisher pub;
  ros::Publisher truth_pub;
  // Noise: markers (refit) or a Gaussian in the message convention (fixed / message models).
  std::optional<MarkerPoseSimulator> markers;
  bool isotropic_markers = true;
  BodyErrorModel marker_model;  // isotropic: pose-independent internal covariance
  Mat6 message_cov = Mat6::Zero();
  Mat6 message_cov_sqrt = Mat6::Zero();
  // Messages reused every sample (no per-message allocation of the frame id strings).
  geometry_msgs::PoseStamped pose_msg;
  geometry_msgs::TransformStamped transform_msg;
  geometry_msgs::PoseWithCovarianceStamped pwc_msg;
  geometry_msgs::PoseStamped truth_msg;
  struct ArrayOutput* array = nullptr;  // PoseArray bodies: the shared message of their topic
};

/// One PoseArray topic shared by several bodies (polaris-style drivers).
struct ArrayOutput {
  ros::Publisher pub;
  geometry_msgs::PoseArray msg;
};

inline geometry_msgs::Pose nanPose() {
  geometry_msgs::Pose p;
  p.position.x = p.position.y = p.position.z = std::nan("");
  p.orientation.x = p.orientation.y = p.orientation.z = p.orientation.w = std::nan("");
  return p;
}

/// The output of one scripted tracked body: its publishers (PoseArray bodies share their topic's entry of
/// `arrays`), reusable messages and noise model.
inline std::unique_ptr<BodyOutput> makeBodyOutput(ros::NodeHandle& nh, ros::NodeHandle& pnh, const TrackedBodyConfig& tb,
                                           SimBody b, bool noise,
                                           std::map<std::string, std::unique_ptr<ArrayOutput>>& arrays) {
  auto out = std::make_unique<BodyOutput>();
  out->body = b;
  out->config = tb;
  const std::string frame_id = tb.frame_id.empty() ? tb.parent : tb.frame_id;
  switch (tb.message_type) {
    case TrackerMessageType::PoseStamped:
      out->pub = nh.advertise<geometry_msgs::PoseStamped>(tb.topic, 100);
      break;
    case TrackerMessageType::TransformStamped:
      out->pub = nh.advertise<geometry_msgs::TransformStamped>(tb.topic, 100);
      break;
    case TrackerMessageType::PoseWithCovarianceStamped:
      out->pub = nh.advertise<geometry_msgs::PoseWithCovarianceStamped>(tb.topic, 100);
      break;
    case TrackerMessageType::PoseArray: {
      auto& a = arrays[tb.topic];
      if (!a) {
        a = std::make_unique<ArrayOutput>();
        a->pub = nh.advertise<geometry_msgs::PoseArray>(tb.topic, 100);
        a->msg.header.frame_id = frame_id;
      }
      if (a->msg.poses.size() <= static_cast<std::size_t>(tb.index)) a->msg.poses.resize(tb.index + 1, nanPose());
      out->array = a.get();
      break;
    }
  }
  out->pose_msg.header.frame_id = frame_id;
  out->transform_msg.header.frame_id = frame_id;
  out->transform_msg.child_frame_id = tb.frame;
  out->pwc_msg.header.frame_id = frame_id;
  out->truth_msg.header.frame_id = tb.parent;
  out->truth_pub = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/" + tb.frame, 100);

  const BodyErrorModelConfig& em = tb.error_model;
  if (em.type == BodyErrorModelType::Markers) {
    out->markers.emplace(em.markers, em.marker_covariances);
    out->isotropic_markers = isIsotropicFle(em.marker_covariances);  // the node's rule (body_error_model.h)
    if (out->isotropic_markers) {
      out->marker_model = markerBodyErrorModel(em.markers, em.marker_covariances, Mat3::Identity(), em.fit);
    }
  } else if (em.type == BodyErrorModelType::Fixed) {
    out->message_cov = em.covariance;
  } else {
    Vec6 sig;
    sig << 2.5e-4, 2.5e-4, 2.5e-4, 1e-3, 1e-3, 1e-3;
    out->message_cov = sig.cwiseAbs2().asDiagonal();
  }
  out->message_cov_sqrt = covarianceSqrt(out->message_cov);
  ROS_INFO("surgnav_sim_tracker: %s on %s (%s, %s noise)", tb.frame.c_str(), tb.topic.c_str(),
           toString(tb.message_type).c_str(), noise ? toString(em.type).c_str() : "no");
  return out;
}

/// The outputs of the scene's tracked bodies that the scenario scripts (the others are warned about).
inline std::vector<std::unique_ptr<BodyOutput>> makeBodyOutputs(ros::NodeHandle& nh, ros::NodeHandle& pnh,
                                                         const SceneConfig& scene, bool noise,
                                                         std::map<std::string, std::unique_ptr<ArrayOutput>>& arrays) {
  std::vector<std::unique_ptr<BodyOutput>> bodies;
  for (const TrackedBodyConfig& tb : scene.tracked_bodies) {
    SimBody b;
    if (!bodyFromFrameName(tb.frame, b)) {
      if (tb.frame == kSimArmMarkerFrame) continue;  // the arm's marker: RobotOutput (robot_output.h)
      ROS_WARN("surgnav_sim_tracker: the scenario does not script tracked body '%s' (topic %s): not simulated",
               tb.frame.c_str(), tb.topic.c_str());
      continue;
    }
    bodies.push_back(makeBodyOutput(nh, pnh, tb, b, noise, arrays));
  }
  return bodies;
}

}  // namespace surgnav::sim_tracker
