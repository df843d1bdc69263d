// What the node publishes: ErrorBound and PoseWithCovarianceStamped per watch, RViz ellipsoids, /tf_static,
// and /diagnostics. Watches and diagnostics run on the tracker thread only (navigation_node.h).
#include <algorithm>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <visualization_msgs/MarkerArray.h>

#include "surgnav/ErrorBound.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

void NavigationNode::evaluateWatch(Watch& watch, bool publish) {
  const WatchConfig& c = watch.config;
  graph_->tryLookup(c.target, c.source, 0.0, c.point, c.confidence, watch.result);
  if (watch.result.ok()) {
    // A guarded watch is invalid while one of its consistency checks fails.
    if (const CheckState* failing = monitor_->failingGuard(c.name)) {
      watch.last_path = watch.result.path;
      watch.result.status = LookupStatus::Inconsistent;
      watch.result.message = failing->message;
    }
  }
  const LookupResult& r = watch.result;
  if (r.ok()) watch.last_path = r.path;
  const bool valid = r.ok();
  const char* status = toString(r.status);
  const bool changed = !watch.published || watch.last_valid != valid || watch.last_status != status;
  if (!publish && !changed) return;
  // Per watch, stamps never decrease: a result about data older than what was already published (a valid chain
  // whose common time lags an invalid verdict) is not published.
  if (watch.published && r.stamp < watch.last_stamp) return;
  // One valid message per chain state: two bodies updating at the same stamp give one message.
  if (valid && watch.published && watch.last_valid && r.stamp == watch.last_stamp) return;
  watch.published = true;
  watch.last_valid = valid;
  watch.last_status = status;
  watch.last_stamp = r.stamp;
  ErrorBound& msg = watch.message;
  ros_conv::fillErrorBound(r, c.name, c.target, c.source, c.point, c.confidence, msg);
  error_bounds_publisher_.publish(msg);
  if (!valid) return;  // an invalid chain is never published as a pose
  if (watch.pose_publisher.getNumSubscribers() > 0) {
    geometry_msgs::PoseWithCovarianceStamped& pose = watch.pose_message;
    pose.header.frame_id = c.target;
    pose.header.stamp = msg.header.stamp;
    pose.pose.pose = ros_conv::toPoseMsg(msg.transform);
    pose.pose.covariance = msg.pose_covariance;  // the same convention and frame: converted once
    watch.pose_publisher.publish(pose);
  }
  publishMarkers(watch);
}

void NavigationNode::evaluateChecks(const std::vector<FrameId>& frames) {
  for (std::size_t i = 0; i < monitor_->size(); ++i) {
    bool affected = frames.empty();
    for (std::size_t k = 0; !affected && k < frames.size(); ++k) affected = monitor_->dependsOn(i, frames[k]);
    if (!affected) continue;
    const std::string previous_status = monitor_->state(i).status;
    const bool changed = monitor_->evaluate(i, *graph_);
    const CheckState& s = monitor_->state(i);
    if (changed) {
      if (s.consistent) {
        ROS_INFO_STREAM("surgnav: consistency check '" << s.config.name << "' is consistent again (d2 = "
                                                        << s.discrepancy.d2 << ")");
      } else {
        ROS_ERROR_STREAM("surgnav: " << s.message);
      }
    }
    // On every update of its chain, and on a status change seen by the clock.
    if (frames.empty() && s.status == previous_status) continue;
    consistency_publisher_.publish(ros_conv::toConsistency(s));
  }
}

void NavigationNode::publishMarkers(const Watch& watch) {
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

void NavigationNode::publishStaticTransforms(const std::vector<StaticEdge>& edges) {
  const ros::Time stamp = ros::Time::now();
  std::vector<geometry_msgs::TransformStamped> transforms;
  transforms.reserve(edges.size());
  for (const StaticEdge& edge : edges) transforms.push_back(ros_conv::toTransformStamped(edge, stamp));
  tf_static_broadcaster_->sendTransform(transforms);
}

void NavigationNode::publishDiagnostics() {
  diagnostic_msgs::DiagnosticArray array;
  array.header.stamp = ros::Time::now();
  const std::vector<FrameInfo> frames = graph_->listFrames();
  for (const auto& body : bodies_) {
    BodyHealth health = body->input.health();
    const auto info = std::find_if(frames.begin(), frames.end(), [&](const FrameInfo& f) { return f.name == health.frame; });
    if (info != frames.end()) {
      health.status = info->status;
      health.age = info->newest_stamp > 0.0 ? info->age : -1.0;
    }
    array.status.push_back(ros_conv::toDiagnosticStatus(health));
  }
  for (const auto& chain : chains_) array.status.push_back(ros_conv::toDiagnosticStatus(chain->health(graph_->now())));
  for (std::size_t i = 0; i < monitor_->size(); ++i) array.status.push_back(ros_conv::toDiagnosticStatus(monitor_->state(i)));
  // The write path: where the calibrations came from, skipped entries, the lock.
  diagnostic_msgs::DiagnosticStatus cal;
  cal.name = "surgnav: calibration";
  cal.hardware_id = calibration_path_.empty() ? "(none)" : calibration_path_;
  const std::vector<SkippedEntry> skipped = store_->skipped();
  const bool from_backup = store_->loadResult().source == CalibrationSource::Backup;
  cal.level = (!skipped.empty() || from_backup || store_->auditErrors() > 0) ? diagnostic_msgs::DiagnosticStatus::ERROR
                                                                             : diagnostic_msgs::DiagnosticStatus::OK;
  cal.message = !skipped.empty() ? std::to_string(skipped.size()) + " stored calibration(s) skipped (do not fit the scene)"
                : from_backup    ? "calibration file refused: running on its last good backup"
                                 : (calibration_path_.empty() ? "not persisting (no calibration file)" : "ok");
  cal.values.push_back(ros_conv::keyValue("locked", store_->locked() ? "true" : "false"));
  cal.values.push_back(ros_conv::keyValue("loaded from", toString(store_->loadResult().source) + " " +
                                                             store_->loadResult().path_used));
  cal.values.push_back(ros_conv::keyValue("audit file", store_->auditPath()));
  cal.values.push_back(ros_conv::keyValue("audit lines not written", std::to_string(store_->auditErrors())));
  cal.values.push_back(ros_conv::keyValue("time jumps (tracked buffers cleared)", std::to_string(graph_->timeJumps())));
  for (const SkippedEntry& s : skipped) cal.values.push_back(ros_conv::keyValue("skipped " + s.edge.name(), s.reason));
  array.status.push_back(cal);
  diagnostics_publisher_.publish(array);
}

}  // namespace surgnav
