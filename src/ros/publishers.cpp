// What the node publishes: ErrorBound and PoseWithCovarianceStamped per watch, RViz ellipsoids, /tf_static,
// and per-body /diagnostics.
#include <algorithm>

#include <Eigen/Eigenvalues>
#include <visualization_msgs/MarkerArray.h>

#include "surgnav/ErrorBound.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

void NavigationNode::onFrameUpdated(const std::string& frame) {
  for (auto& watch : watches_) {
    if (watch->config.mode != WatchMode::OnUpdate) continue;
    bool on_chain;
    {
      std::lock_guard<std::mutex> lock(watch->mutex);
      // Until a chain has been walked, any update may matter.
      on_chain = watch->last_path.empty() ||
                 std::find(watch->last_path.begin(), watch->last_path.end(), frame) != watch->last_path.end();
    }
    if (on_chain) evaluateWatch(*watch, true);
  }
}

void NavigationNode::evaluateWatch(Watch& watch, bool publish) {
  const WatchConfig& c = watch.config;
  const LookupResult result = graph_->tryLookup(c.target, c.source, 0.0, c.point, c.confidence);
  const ErrorBound msg = ros_conv::toErrorBound(*graph_, result, c.name, c.target, c.source, c.point, c.confidence);
  {
    std::lock_guard<std::mutex> lock(watch.mutex);
    if (result.ok()) watch.last_path = msg.path;
    const bool changed = !watch.published || watch.last_valid != msg.valid;
    // One message per chain state: a valid result is published once per stamp (two bodies updating at the
    // same stamp give one message), a validity change always.
    if (!publish && !changed) return;
    if (msg.valid && watch.published && watch.last_valid && msg.header.stamp.toSec() == watch.last_stamp) return;
    watch.published = true;
    watch.last_valid = msg.valid;
    watch.last_stamp = msg.header.stamp.toSec();
  }
  error_bounds_publisher_.publish(msg);
  if (!msg.valid) return;  // an invalid chain is never published as a pose
  watch.pose_publisher.publish(ros_conv::toPoseWithCovarianceStamped(result.T_target_source, c.target, msg.header.stamp));
  publishMarkers(watch, result);
}

void NavigationNode::publishMarkers(const Watch& watch, const LookupResult& result) {
  if (markers_publisher_.getNumSubscribers() == 0) return;
  const WatchConfig& c = watch.config;
  // The confidence ellipsoid: semi-axes sqrt(chi2inv(conf, 3) lambda_i) along the eigenvectors of Sigma_x.
  Eigen::SelfAdjointEigenSolver<Mat3> eig(result.point.point.covariance);
  Mat3 axes = eig.eigenvectors();
  if (axes.determinant() < 0) axes.col(2) = -axes.col(2);
  const double q = chi2inv3(c.confidence);
  visualization_msgs::MarkerArray array;
  visualization_msgs::Marker m;
  m.header.frame_id = c.target;
  m.header.stamp = ros_conv::toRosTime(result.stamp);
  m.ns = c.name;
  m.id = 0;
  m.type = visualization_msgs::Marker::SPHERE;
  m.action = visualization_msgs::Marker::ADD;
  m.pose = ros_conv::toPoseMsg(axes, result.point.point.position);
  m.scale.x = 2.0 * std::sqrt(q * std::max(eig.eigenvalues()[0], 0.0));
  m.scale.y = 2.0 * std::sqrt(q * std::max(eig.eigenvalues()[1], 0.0));
  m.scale.z = 2.0 * std::sqrt(q * std::max(eig.eigenvalues()[2], 0.0));
  m.color.r = 1.0f;
  m.color.g = 0.4f;
  m.color.a = 0.5f;
  m.lifetime = ros::Duration(0.5);
  array.markers.push_back(m);
  markers_publisher_.publish(array);
}

void NavigationNode::publishStaticTransforms() {
  std::vector<geometry_msgs::TransformStamped> transforms;
  for (const StaticEdgeInfo& edge : graph_->staticEdges()) {
    transforms.push_back(ros_conv::toTransformStamped(edge.T_parent_child, edge.parent, edge.child,
                                                      ros::Time::now().isZero() ? ros::Time(0) : ros::Time::now()));
  }
  tf_static_broadcaster_->sendTransform(transforms);
}

void NavigationNode::publishDiagnostics() {
  diagnostic_msgs::DiagnosticArray array;
  array.header.stamp = ros::Time::now();
  const std::vector<FrameInfo> frames = graph_->listFrames();
  for (const auto& body : bodies_) {
    diagnostic_msgs::DiagnosticStatus status;
    status.name = "surgnav: " + body->config.frame;
    status.hardware_id = body->config.topic;
    const auto info = std::find_if(frames.begin(), frames.end(),
                                   [&](const FrameInfo& f) { return f.name == body->config.frame; });
    double rate = 0.0;
    std::string last_rejection;
    {
      std::lock_guard<std::mutex> lock(body->mutex);
      const auto& s = body->recent_stamps;
      if (s.size() >= 2 && s.back() > s.front()) rate = (s.size() - 1) / (s.back() - s.front());
      last_rejection = body->last_rejection;
    }
    const bool valid = info != frames.end() && info->valid;
    status.level = valid ? diagnostic_msgs::DiagnosticStatus::OK : diagnostic_msgs::DiagnosticStatus::WARN;
    status.message = valid ? "tracking" : (info == frames.end() || info->sample_count == 0 ? "no data" : "stale or missing");
    auto kv = [&status](const std::string& key, const std::string& value) {
      diagnostic_msgs::KeyValue k;
      k.key = key;
      k.value = value;
      status.values.push_back(k);
    };
    kv("rate (Hz)", std::to_string(rate));
    kv("age (s)", info != frames.end() ? std::to_string(info->age) : "n/a");
    kv("received", std::to_string(body->received.load()));
    kv("accepted", std::to_string(body->accepted.load()));
    kv("rejected NaN/Inf (missing reports)", std::to_string(body->rejected_nan.load()));
    kv("rejected quaternion", std::to_string(body->rejected_quaternion.load()));
    kv("rejected frame_id", std::to_string(body->rejected_frame_id.load()));
    kv("rejected stamp", std::to_string(body->rejected_stamp.load()));
    kv("rejected other", std::to_string(body->rejected_other.load()));
    kv("last rejection", last_rejection);
    array.status.push_back(status);
  }
  diagnostics_publisher_.publish(array);
}

}  // namespace surgnav
