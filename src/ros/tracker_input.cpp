// Tracker input: one subscription per tracked body (one per PoseArray topic) and per robot's JointState topic, each
// converted and handed to the session. Everything here runs on the tracker thread. Stamps come from the message
// header (exact nanoseconds), never the receive time, so playback and live agree.
#include <map>

#include <geometry_msgs/PoseArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <sensor_msgs/JointState.h>
#include <std_msgs/Float64.h>

#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

namespace {
// Messages held per tracker subscription: 1 s of a 1 kHz body. A stall of the tracker thread (a loaded machine)
// then delays samples rather than losing them (roscpp drops the oldest of a full queue, silently); a sample
// processed late is judged by max_age like any late sample (STALE), and the buffer keeps the whole history.
constexpr std::uint32_t kTrackerQueue = 1000;
}  // namespace

void NavigationNode::onTrackerMessage(std::size_t body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                      const boost::array<double, 36>* covariance) {
  session_->ingest(body, ros_conv::toTrackerMessage(header, pose, covariance, ros_conv::toStamp(ros::Time::now())));
}

void NavigationNode::subscribe() {
  const auto hints = ros::TransportHints().tcpNoDelay();
  std::map<std::string, std::vector<std::size_t>> arrays;  // PoseArray topic -> its bodies
  const SceneConfig& scene = session_->scene();
  for (std::size_t i = 0; i < scene.tracked_bodies.size(); ++i) {
    const TrackedBodyConfig& config = scene.tracked_bodies[i];
    tf2_msgs::TFMessage tf;
    tf.transforms.resize(1);
    tf.transforms[0].header.frame_id = config.parent;
    tf.transforms[0].child_frame_id = config.frame;
    body_tf_.push_back(std::move(tf));
    switch (config.message_type) {
      case TrackerMessageType::PoseStamped:
        subscribers_.push_back(tracker_nh_.subscribe<geometry_msgs::PoseStamped>(
            config.topic, kTrackerQueue,
            [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) { onTrackerMessage(i, m->header, m->pose, nullptr); },
            ros::VoidConstPtr(), hints));
        break;
      case TrackerMessageType::TransformStamped:
        subscribers_.push_back(tracker_nh_.subscribe<geometry_msgs::TransformStamped>(
            config.topic, kTrackerQueue, [this, i, frame = config.frame](const geometry_msgs::TransformStamped::ConstPtr& m) {
              if (!m->child_frame_id.empty() && m->child_frame_id != frame) {
                session_->refuse(i, SampleOutcome::RejectedFrameId,
                                 "child_frame_id '" + m->child_frame_id + "' (expected '" + frame + "')");
                return;
              }
              onTrackerMessage(i, m->header, ros_conv::toPoseMsg(m->transform), nullptr);
            },
            ros::VoidConstPtr(), hints));
        break;
      case TrackerMessageType::PoseWithCovarianceStamped:
        subscribers_.push_back(tracker_nh_.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
            config.topic, kTrackerQueue,
            [this, i](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& m) {
              onTrackerMessage(i, m->header, m->pose.pose, &m->pose.covariance);
            },
            ros::VoidConstPtr(), hints));
        break;
      case TrackerMessageType::PoseArray:
        arrays[config.topic].push_back(i);
        break;
    }
    if (!config.fit_error_topic.empty()) {
      subscribers_.push_back(tracker_nh_.subscribe<std_msgs::Float64>(
          config.fit_error_topic, 10, [this, i](const std_msgs::Float64::ConstPtr& m) { session_->setFitError(i, m->data); },
          ros::VoidConstPtr(), hints));
    }
  }
  // Robots: one JointState topic per kinematic chain.
  for (std::size_t i = 0; i < scene.kinematic_chains.size(); ++i) {
    subscribers_.push_back(tracker_nh_.subscribe<sensor_msgs::JointState>(
        scene.kinematic_chains[i].joint_states_topic, kTrackerQueue,
        [this, i](const sensor_msgs::JointState::ConstPtr& m) {
          session_->ingestJointState(i, ros_conv::toStamp(m->header.stamp), m->name, m->position,
                                     ros_conv::toStamp(ros::Time::now()));
        },
        ros::VoidConstPtr(), hints));
  }
  // polaris-style drivers: one PoseArray for every tool, each body at its index.
  for (auto& [topic, bodies] : arrays) {
    subscribers_.push_back(tracker_nh_.subscribe<geometry_msgs::PoseArray>(
        topic, kTrackerQueue,
        [this, bodies = bodies](const geometry_msgs::PoseArray::ConstPtr& m) {
          for (std::size_t i : bodies) {
            const auto index = static_cast<std::size_t>(session_->scene().tracked_bodies[i].index);
            if (index >= m->poses.size()) {
              session_->refuse(i, SampleOutcome::RejectedOther, "the PoseArray has " + std::to_string(m->poses.size()) +
                                                                    " poses, no index " + std::to_string(index));
              continue;
            }
            onTrackerMessage(i, m->header, m->poses[index], nullptr);
          }
        },
        ros::VoidConstPtr(), hints));
  }
}

}  // namespace surgnav
