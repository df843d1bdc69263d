// Tracker input: one subscription per tracked body, validation, and insertion into the frame graph.
// Stamps come from the message header, never the receive time, so playback and live agree.
#include <cmath>

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

namespace {
geometry_msgs::Pose poseFromTransform(const geometry_msgs::Transform& t) {
  geometry_msgs::Pose p;
  p.position.x = t.translation.x;
  p.position.y = t.translation.y;
  p.position.z = t.translation.z;
  p.orientation = t.rotation;
  return p;
}

bool allFinite(const geometry_msgs::Pose& p) {
  return std::isfinite(p.position.x) && std::isfinite(p.position.y) && std::isfinite(p.position.z) &&
         std::isfinite(p.orientation.x) && std::isfinite(p.orientation.y) && std::isfinite(p.orientation.z) &&
         std::isfinite(p.orientation.w);
}
}  // namespace

void NavigationNode::subscribeBodies() {
  for (auto& body_ptr : bodies_) {
    Body* body = body_ptr.get();
    const std::string& topic = body->config.topic;
    switch (body->config.message_type) {
      case TrackerMessageType::PoseStamped:
        body->subscriber = nh_.subscribe<geometry_msgs::PoseStamped>(
            topic, 100, [this, body](const geometry_msgs::PoseStamped::ConstPtr& m) {
              onPose(*body, m->header, m->pose, nullptr);
            }, ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay());
        break;
      case TrackerMessageType::TransformStamped:
        body->subscriber = nh_.subscribe<geometry_msgs::TransformStamped>(
            topic, 100, [this, body](const geometry_msgs::TransformStamped::ConstPtr& m) {
              if (!m->child_frame_id.empty() && m->child_frame_id != body->config.frame) {
                reject(*body, body->rejected_frame_id,
                       "child_frame_id '" + m->child_frame_id + "' (expected '" + body->config.frame + "')");
                return;
              }
              onPose(*body, m->header, poseFromTransform(m->transform), nullptr);
            }, ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay());
        break;
      case TrackerMessageType::PoseWithCovarianceStamped:
        body->subscriber = nh_.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
            topic, 100, [this, body](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& m) {
              onPose(*body, m->header, m->pose.pose, &m->pose.covariance);
            }, ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay());
        break;
    }
  }
}

void NavigationNode::reject(Body& body, std::atomic<std::uint64_t>& counter, const std::string& reason) {
  counter.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(body.mutex);
  body.last_rejection = reason;  // reported by /diagnostics; never logged per message
}

void NavigationNode::onPose(Body& body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                            const boost::array<double, 36>* covariance) {
  body.received.fetch_add(1, std::memory_order_relaxed);
  const TrackedBodyConfig& config = body.config;
  if (header.frame_id != config.frame_id) {
    reject(body, body.rejected_frame_id, "frame_id '" + header.frame_id + "' (expected '" + config.frame_id + "')");
    return;
  }
  if (header.stamp.isZero()) {
    reject(body, body.rejected_stamp, "stamp 0");
    return;
  }
  const double stamp = header.stamp.toSec();
  try {
    if (!allFinite(pose)) {
      // NaN/Inf is how drivers report a lost body: the edge is MISSING until fresh data arrives.
      body.rejected_nan.fetch_add(1, std::memory_order_relaxed);
      body.missing_reports.fetch_add(1, std::memory_order_relaxed);
      noteInsertResult(graph_->markMissing(config.frame, stamp));
      onFrameUpdated(config.frame);
      return;
    }
    ros_conv::RigidPose T;
    try {
      T = ros_conv::toRigid(pose, "pose of '" + config.frame + "'", config.unit_scale);
    } catch (const InvalidInputError& e) {
      reject(body, body.rejected_quaternion, e.what());
      return;
    }
    std::optional<Mat6> cov_message;
    switch (config.error_model.type) {
      case BodyErrorModelType::Fixed:
        break;  // the edge's default covariance
      case BodyErrorModelType::Message:
        cov_message = ros_conv::scaledCovariance(*covariance, config.unit_scale);
        break;
      case BodyErrorModelType::Markers: {
        // The body-frame covariance of the marker fit; anisotropic FLE (tracker frame) depends on the pose.
        const BodyErrorModel model =
            body.anisotropic_markers
                ? markerBodyErrorModel(config.error_model.markers, config.error_model.marker_covariances, T.R)
                : *body.marker_model;
        cov_message = toMessageCovariance(T.R, model.covariance);
        break;
      }
    }
    const InsertResult result = graph_->addTrackedSample(config.frame, stamp, T.R, T.t, cov_message);
    if (result == InsertResult::DroppedOutOfOrder) {
      reject(body, body.rejected_stamp, "stamp older than the newest sample");
      return;
    }
    noteInsertResult(result);
    body.accepted.fetch_add(1, std::memory_order_relaxed);
    {
      std::lock_guard<std::mutex> lock(body.mutex);
      body.recent_stamps.push_back(stamp);
      if (body.recent_stamps.size() > 256) body.recent_stamps.erase(body.recent_stamps.begin(), body.recent_stamps.begin() + 128);
    }
    {
      std::lock_guard<std::mutex> lock(pivot_mutex_);
      if (pivot_collection_ && pivot_collection_->tool == config.frame) {
        pivot_collection_->poses.push_back(ToolPose{T.R, T.t});
        pivot_collection_->last_stamp = stamp;
      }
    }
    if (tf_broadcaster_) {
      tf_broadcaster_->sendTransform(ros_conv::toTransformStamped(UncertainTransform(T.R, T.t), config.parent,
                                                                  config.frame, header.stamp));
    }
    onFrameUpdated(config.frame);
  } catch (const Error& e) {
    reject(body, body.rejected_other, e.what());
  } catch (const std::exception& e) {
    reject(body, body.rejected_other, std::string("unexpected: ") + e.what());
  }
}

void NavigationNode::noteInsertResult(InsertResult result) {
  if (result != InsertResult::TimeJumpCleared) return;
  std::lock_guard<std::mutex> lock(time_jump_mutex_);
  const std::uint64_t jumps = graph_->timeJumps();
  if (jumps > reported_time_jumps_) {
    reported_time_jumps_ = jumps;
    ROS_WARN_STREAM("surgnav: time jumped backwards (bag restart?): tracked buffers cleared, static edges kept ("
                    << jumps << " jump(s) so far)");
  }
}

}  // namespace surgnav
