// The surgnav node: ROS glue over the navigation session (core/include/surgnav/core/navigation_session.h), which
// decides everything. The node subscribes, converts messages, calls the session and publishes what the session
// hands back (it is the session's SessionListener).
//
// Threads and queues (so that no service can starve tracking, and no watch publishes out of order):
// - the tracker queue, one thread: every tracker and JointState subscription, the clock timer, the watch timers
//   and the diagnostics timer. All watch evaluation and publication happens here, in order; no lock is held across
//   a publish.
// - the service queue (the global queue), two threads: the quick services (lookup, register_points,
//   calibrate_pivot, set_transform, list_frames, save_calibration, lock).
// - the long queue, kMaxLongCalls + 1 threads: collect_point, verify_point and capture_relation; a call beyond
//   kMaxLongCalls running at once is refused at once (by the session).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include "surgnav/ErrorBound.h"
#include "surgnav/core/navigation_session.h"

namespace surgnav {

class NavigationNode : public SessionListener {
 public:
  NavigationNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~NavigationNode() override;

  /// Loads the scene (ConfigError naming the entry or file on a bad one: main() exits non-zero), builds the session,
  /// loads the calibration file, advertises and subscribes.
  void initialize();
  /// Starts the three spinners and returns when ROS shuts down.
  void spin();

 private:
  // Per watch: its publisher and reused messages (tracker thread only).
  struct WatchOutput {
    ros::Publisher pose_publisher;
    ErrorBound message;
    geometry_msgs::PoseWithCovarianceStamped pose_message;
  };

  // SessionListener (publishers.cpp)
  void watchUpdated(const SessionWatch& watch) override;
  void checkUpdated(const CheckState& check) override;
  void bodySample(std::size_t index, const TrackedBodyConfig& body, Stamp stamp,
                  const RigidPose& T_parent_body) override;
  void chainSample(const KinematicChainEdges& chain, Stamp stamp,
                   const std::vector<std::pair<const ChainJoint*, RigidPose>>& links) override;
  void staticEdgesChanged(const std::vector<StaticEdge>& edges) override;
  void log(LogLevel level, const std::string& text) override;
  void publishMarkers(const SessionWatch& watch);
  void publishDiagnostics();
  void advertise(std::size_t watches);
  void startTimers();

  // Tracker input (tracker_input.cpp)
  void subscribe();
  void onTrackerMessage(std::size_t body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                        const boost::array<double, 36>* covariance);

  // Services (services.cpp)
  void advertiseServices();

  ros::NodeHandle nh_, pnh_;
  ros::CallbackQueue tracker_queue_, long_queue_;
  ros::NodeHandle tracker_nh_, tracker_pnh_, long_pnh_;  // nh_/pnh_ on those queues
  std::unique_ptr<NavigationSession> session_;
  std::vector<WatchOutput> watch_outputs_;
  std::vector<tf2_msgs::TFMessage> body_tf_;  // per body its /tf message, frame names set once
  std::vector<ros::Subscriber> subscribers_;
  ros::Publisher error_bounds_publisher_, markers_publisher_, diagnostics_publisher_, consistency_publisher_;
  ros::Publisher image_geometry_publisher_;  // latched ~image_geometry, every image frame's pixel geometry
  ros::Publisher tf_publisher_;  // /tf, as tf2_ros::TransformBroadcaster does, with the bodies' messages reused
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> tf_static_broadcaster_;  // under the write path's lock
  std::vector<ros::ServiceServer> services_;
  std::vector<ros::Timer> timers_;
};

}  // namespace surgnav
