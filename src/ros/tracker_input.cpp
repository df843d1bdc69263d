// Tracker input: one subscription per tracked body (one per PoseArray topic), the tracker-input rules of the
// core (tracked_body.h), and the updates that follow an accepted sample. Everything here runs on the tracker
// thread. Stamps come from the message header, never the receive time, so playback and live agree.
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

void NavigationNode::subscribeBodies() {
  const auto hints = ros::TransportHints().tcpNoDelay();
  std::map<std::string, std::vector<Body*>> arrays;  // PoseArray topic -> its bodies
  for (auto& body_ptr : bodies_) {
    Body* body = body_ptr.get();
    const TrackedBodyConfig& config = body->input.config();
    const std::string& topic = config.topic;
    body->tf.transforms.resize(1);
    body->tf.transforms[0].header.frame_id = config.parent;
    body->tf.transforms[0].child_frame_id = config.frame;
    switch (config.message_type) {
      case TrackerMessageType::PoseStamped:
        body->subscriber = tracker_nh_.subscribe<geometry_msgs::PoseStamped>(
            topic, kTrackerQueue, [this, body](const geometry_msgs::PoseStamped::ConstPtr& m) {
              onTrackerMessage(*body, m->header, m->pose, nullptr);
            }, ros::VoidConstPtr(), hints);
        break;
      case TrackerMessageType::TransformStamped:
        body->subscriber = tracker_nh_.subscribe<geometry_msgs::TransformStamped>(
            topic, kTrackerQueue, [this, body](const geometry_msgs::TransformStamped::ConstPtr& m) {
              const std::string& frame = body->input.config().frame;
              if (!m->child_frame_id.empty() && m->child_frame_id != frame) {
                body->input.refuse(SampleOutcome::RejectedFrameId,
                                   "child_frame_id '" + m->child_frame_id + "' (expected '" + frame + "')");
                return;
              }
              onTrackerMessage(*body, m->header, ros_conv::toPoseMsg(m->transform), nullptr);
            }, ros::VoidConstPtr(), hints);
        break;
      case TrackerMessageType::PoseWithCovarianceStamped:
        body->subscriber = tracker_nh_.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
            topic, kTrackerQueue, [this, body](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& m) {
              onTrackerMessage(*body, m->header, m->pose.pose, &m->pose.covariance);
            }, ros::VoidConstPtr(), hints);
        break;
      case TrackerMessageType::PoseArray:
        arrays[topic].push_back(body);
        break;
    }
    if (!config.fit_error_topic.empty()) {
      body->fit_error_subscriber = tracker_nh_.subscribe<std_msgs::Float64>(
          config.fit_error_topic, 10, [body](const std_msgs::Float64::ConstPtr& m) { body->input.setFitError(m->data); },
          ros::VoidConstPtr(), hints);
    }
  }
  // Robots: one JointState topic per kinematic chain.
  for (std::size_t i = 0; i < chains_.size(); ++i) {
    joint_state_subscribers_.push_back(tracker_nh_.subscribe<sensor_msgs::JointState>(
        chains_[i]->config().joint_states_topic, kTrackerQueue,
        [this, i](const sensor_msgs::JointState::ConstPtr& m) { onJointState(i, m->header, m->name, m->position); },
        ros::VoidConstPtr(), hints));
  }
  // polaris-style drivers: one PoseArray for every tool, each body at its index.
  for (auto& [topic, bodies] : arrays) {
    array_subscribers_.push_back(tracker_nh_.subscribe<geometry_msgs::PoseArray>(
        topic, kTrackerQueue, [this, bodies = bodies](const geometry_msgs::PoseArray::ConstPtr& m) {
          for (Body* body : bodies) {
            const std::size_t index = static_cast<std::size_t>(body->input.config().index);
            if (index >= m->poses.size()) {
              body->input.refuse(SampleOutcome::RejectedOther, "the PoseArray has " + std::to_string(m->poses.size()) +
                                                                   " poses, no index " + std::to_string(index));
              continue;
            }
            onTrackerMessage(*body, m->header, m->poses[index], nullptr);
          }
        }, ros::VoidConstPtr(), hints));
  }
}

void NavigationNode::followClock() {
  const ros::Time now = ros::Time::now();
  if (now.isZero()) return;  // sim time before the first /clock
  if (graph_->setCurrentTime(now.toSec()) != InsertResult::TimeJumpCleared) return;
  // A new timeline: the watches' "stamps never decrease" starts over with it.
  for (auto& watch : watches_) {
    watch->published = false;
    watch->last_stamp = -1.0;
  }
  const std::uint64_t jumps = graph_->timeJumps();
  if (jumps > reported_time_jumps_) {
    reported_time_jumps_ = jumps;
    ROS_WARN_STREAM("surgnav: time jumped backwards (bag restart?): tracked buffers cleared, static edges kept ("
                    << jumps << " jump(s) so far)");
  }
}

void NavigationNode::onTrackerMessage(Body& body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                                      const boost::array<double, 36>* covariance) {
  followClock();  // a restarting bag is noticed at its first message, not at the next clock tick
  const ros::Time now = ros::Time::now();
  RigidPose T_tracker_body;
  const SampleOutcome outcome =
      body.input.ingest(*graph_, ros_conv::toTrackerMessage(header, pose, covariance, now.toSec()), &T_tracker_body);
  if (outcome == SampleOutcome::Accepted) {
    pivot_.add(body.input.config().frame, T_tracker_body);
    geometry_msgs::TransformStamped& ts = body.tf.transforms[0];
    ts.header.stamp = header.stamp;
    ts.transform = ros_conv::toTransformMsg(T_tracker_body.R, T_tracker_body.t);
    tf_publisher_.publish(body.tf);
  }
  if (outcome == SampleOutcome::Accepted || outcome == SampleOutcome::Lost) onFrameUpdated(body.frame);
}

void NavigationNode::onJointState(std::size_t chain, const std_msgs::Header& header,
                                  const std::vector<std::string>& names, const std::vector<double>& positions) {
  followClock();
  KinematicChainEdges& c = *chains_[chain];
  const JointStateOutcome outcome = c.insert(*graph_, header.stamp.toSec(), names, positions);
  if (outcome == JointStateOutcome::Rejected) return;  // counted, named in /diagnostics
  if (outcome == JointStateOutcome::Accepted) {
    // /tf for the links, as robot_state_publisher would (exact poses at the reading's stamp).
    std::vector<std::pair<const ChainJoint*, RigidPose>> links;
    Stamp stamp = 0.0;
    if (c.newestLinkTransforms(links, stamp)) {
      tf2_msgs::TFMessage tfs;
      tfs.transforms.reserve(links.size());
      for (const auto& [joint, T] : links) {
        tfs.transforms.push_back(ros_conv::toTransformStamped(T, joint->parent_link, joint->child_link, header.stamp));
      }
      tf_publisher_.publish(tfs);
    }
  }
  onFramesUpdated(chain_frames_[chain]);
}

void NavigationNode::onFramesUpdated(const std::vector<FrameId>& frames) {
  evaluateChecks(frames);  // first: a guarded watch reflects the check of the same update
  for (auto& watch : watches_) {
    if (watch->config.mode != WatchMode::OnUpdate) continue;
    const std::vector<FrameId>& path = watch->last_path;
    bool on_chain = path.empty();
    for (std::size_t k = 0; !on_chain && k < frames.size(); ++k) {
      on_chain = std::find(path.begin(), path.end(), frames[k]) != path.end();
    }
    if (on_chain) evaluateWatch(*watch, true);
  }
}

void NavigationNode::onFrameUpdated(FrameId frame) {
  if (monitor_->size() > 0) evaluateChecks({frame});
  for (auto& watch : watches_) {
    if (watch->config.mode != WatchMode::OnUpdate) continue;
    // Until a chain has been walked, any update may matter.
    const std::vector<FrameId>& path = watch->last_path;
    if (path.empty() || std::find(path.begin(), path.end(), frame) != path.end()) evaluateWatch(*watch, true);
  }
}

}  // namespace surgnav
