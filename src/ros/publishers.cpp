// What the node publishes, as the session hands it over (SessionListener): ErrorBound, pose and RViz ellipsoid per
// watch, ~consistency, /tf, /tf_static, /diagnostics and the log. Watches and diagnostics run on the tracker thread.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <visualization_msgs/MarkerArray.h>

#include "surgnav/ImageGeometries.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

void NavigationNode::watchUpdated(const SessionWatch& watch) {
  const WatchConfig& c = watch.config;
  WatchOutput& out = watch_outputs_[watch.index];
  ros_conv::fillErrorBound(watch.result, c.name, c.target, c.source, c.point, c.confidence, out.message);
  out.message.pixel = c.pixel;
  error_bounds_publisher_.publish(out.message);
  if (!watch.result.ok()) return;  // an invalid chain is never published as a pose
  if (out.pose_publisher.getNumSubscribers() > 0) {
    geometry_msgs::PoseWithCovarianceStamped& pose = out.pose_message;
    pose.header.frame_id = c.target;
    pose.header.stamp = out.message.header.stamp;
    pose.pose.pose = ros_conv::toPoseMsg(out.message.transform);
    pose.pose.covariance = out.message.pose_covariance;  // the same convention and frame: converted once
    out.pose_publisher.publish(pose);
  }
  publishMarkers(watch);
}

void NavigationNode::checkUpdated(const CheckState& check) { consistency_publisher_.publish(ros_conv::toConsistency(check)); }

void NavigationNode::bodySample(std::size_t i, const TrackedBodyConfig&, Stamp stamp, const RigidPose& T) {
  geometry_msgs::TransformStamped& ts = body_tf_[i].transforms[0];
  ts.header.stamp = ros_conv::toRosTime(stamp);
  ts.transform = ros_conv::toTransformMsg(T.R, T.t);
  tf_publisher_.publish(body_tf_[i]);
}

void NavigationNode::chainSample(const KinematicChainEdges&, Stamp stamp,
                                 const std::vector<std::pair<const ChainJoint*, RigidPose>>& links) {
  // /tf for the links, as robot_state_publisher would (exact poses at the reading's stamp).
  tf2_msgs::TFMessage tfs;
  tfs.transforms.reserve(links.size());
  for (const auto& [joint, T] : links) {
    tfs.transforms.push_back(
        ros_conv::toTransformStamped(T, joint->parent_link, joint->child_link, ros_conv::toRosTime(stamp)));
  }
  tf_publisher_.publish(tfs);
}

void NavigationNode::staticEdgesChanged(const std::vector<StaticEdge>& edges) {
  const ros::Time stamp = ros::Time::now();
  std::vector<geometry_msgs::TransformStamped> transforms;
  transforms.reserve(edges.size());
  ImageGeometries images;
  for (const StaticEdge& edge : edges) {
    transforms.push_back(ros_conv::toTransformStamped(edge, stamp));
    if (edge.image) images.images.push_back(ros_conv::toImageGeometry(edge, stamp));
  }
  tf_static_broadcaster_->sendTransform(transforms);
  image_geometry_publisher_.publish(images);
}

void NavigationNode::log(LogLevel level, const std::string& text) {
  switch (level) {
    case LogLevel::Info: ROS_INFO_STREAM("surgnav: " << text); break;
    case LogLevel::Warn: ROS_WARN_STREAM("surgnav: " << text); break;
    case LogLevel::Error: ROS_ERROR_STREAM("surgnav: " << text); break;
  }
}

void NavigationNode::publishMarkers(const SessionWatch& watch) {
  if (markers_publisher_.getNumSubscribers() == 0) return;
  const WatchConfig& c = watch.config;
  const LookupResult& r = watch.result;
  const ConfidenceEllipsoid e = confidenceEllipsoid(r.point.point.covariance, c.confidence);
  visualization_msgs::MarkerArray array;
  visualization_msgs::Marker m;
  m.header.frame_id = c.target;
  m.header.stamp = ros_conv::toRosTime(r.stamp);
  m.ns = c.name;
  m.id = 0;
  m.type = visualization_msgs::Marker::SPHERE;
  m.action = visualization_msgs::Marker::ADD;
  m.pose = ros_conv::toPoseMsg(e.axes, r.point.point.position);
  m.scale.x = 2.0 * e.semi_axes(0);
  m.scale.y = 2.0 * e.semi_axes(1);
  m.scale.z = 2.0 * e.semi_axes(2);
  m.color.r = 1.0f;
  m.color.g = 0.4f;
  m.color.a = 0.5f;
  m.lifetime = ros::Duration(0.5);
  array.markers.push_back(m);
  markers_publisher_.publish(array);
}

void NavigationNode::publishDiagnostics() {
  diagnostic_msgs::DiagnosticArray array;
  array.header.stamp = ros::Time::now();
  for (const BodyHealth& h : session_->bodyHealth()) array.status.push_back(ros_conv::toDiagnosticStatus(h));
  for (const ChainHealth& h : session_->chainHealth()) array.status.push_back(ros_conv::toDiagnosticStatus(h));
  for (std::size_t i = 0; i < session_->monitor().size(); ++i) {
    array.status.push_back(ros_conv::toDiagnosticStatus(session_->monitor().state(i)));
  }
  array.status.push_back(ros_conv::toDiagnosticStatus(session_->calibrationHealth()));
  diagnostics_publisher_.publish(array);
}

}  // namespace surgnav
