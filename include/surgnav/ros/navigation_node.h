// The surgnav node: ROS glue over the core (frame graph, write path, tracker-input rules, registration, pivot
// calibration): subscriptions, services, published error bounds, tf, diagnostics.
//
// Threads and queues (so that no service can starve tracking, and no watch publishes out of order):
// - the tracker queue, one thread: every tracker subscription, the clock timer, the watch timers and the
//   diagnostics timer. All watch evaluation and publication happens here, in order, so per watch the published
//   stamps never decrease and a valid message never follows an invalid one computed later. Watch state needs
//   no lock; no lock is held across a publish.
// - the service queue (the global queue), two threads: the quick services (lookup, register_points,
//   calibrate_pivot, set_transform, list_frames, save_calibration, lock).
// - the long queue, kMaxLongCalls + 1 threads: collect_point (which waits for a still window, at most
//   kMaxDuration s), verify_point and capture_relation; a call beyond kMaxLongCalls running at once is refused
//   at once.
// The frame graph and the write path (CalibrationStore) are thread-safe; the node's own shared state is the
// pivot collector (thread-safe) and counters (atomics).
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <std_srvs/SetBool.h>
#include <std_srvs/Trigger.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include "surgnav/CalibratePivot.h"
#include "surgnav/ErrorBound.h"
#include "surgnav/CaptureRelation.h"
#include "surgnav/CollectPoint.h"
#include "surgnav/ListFrames.h"
#include "surgnav/LookupPose.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/SetTransform.h"
#include "surgnav/VerifyPoint.h"
#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency_check.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/still_window.h"
#include "surgnav/core/tracked_body.h"

namespace surgnav {

class NavigationNode {
 public:
  /// Largest number of poses, points, weights or targets in one request.
  static constexpr std::size_t kMaxRequestItems = 100000;
  /// Longest wait of a service (collect_point duration and timeout), s.
  static constexpr double kMaxDuration = 60.0;
  /// Long services (collect_point) running at once.
  static constexpr int kMaxLongCalls = 4;

  NavigationNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~NavigationNode();

  /// Loads and validates the scene and the calibration file, builds the graph, advertises everything.
  /// Throws surgnav::ConfigError (naming the entry or file) on a bad scene: main() exits non-zero. A stored
  /// calibration that does not fit the scene does not stop the node (it is skipped and reported).
  void initialize();
  /// Starts the three spinners and returns when ROS shuts down.
  void spin();

 private:
  template <class Srv>
  using Event = ros::ServiceEvent<typename Srv::Request, typename Srv::Response>;

  struct Body {
    explicit Body(const TrackedBodyConfig& config) : input(config) {}
    TrackedBody input;
    FrameId frame = kNoFrame;
    ros::Subscriber subscriber, fit_error_subscriber;
    tf2_msgs::TFMessage tf;  // its /tf message, frame names set once: per sample only the pose and stamp change
  };
  // Touched only by the tracker thread.
  struct Watch {
    WatchConfig config;
    ros::Publisher pose_publisher;
    LookupResult result;             // reused: no allocation per evaluation
    ErrorBound message;              // reused likewise (ros_conv::fillErrorBound)
    geometry_msgs::PoseWithCovarianceStamped pose_message;
    std::vector<FrameId> last_path;  // the chain at the last successful evaluation
    bool published = false, last_valid = false;
    std::string last_status;
    double last_stamp = -1.0;
  };

  // Start-up (navigation_node.cpp)
  void loadScene();
  void buildGraph();
  void advertise();

  // Tracker input (tracker_input.cpp)
  void subscribeBodies();
  void onTrackerMessage(Body& body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
                        const boost::array<double, 36>* covariance);
  /// Follows the ROS clock (sim time under playback); warns once per backwards time jump.
  void followClock();
  /// Re-evaluates and publishes the on_update watches whose chain holds `frame` (or one of `frames`).
  void onFrameUpdated(FrameId frame);
  void onFramesUpdated(const std::vector<FrameId>& frames);
  /// A robot's JointState: into its chain's buffer, /tf for its links, the watches through it.
  void onJointState(std::size_t chain, const std_msgs::Header& header, const std::vector<std::string>& names,
                    const std::vector<double>& positions);

  // Watches and publishers (publishers.cpp)
  /// Evaluates a watch at the latest common time. Publishes when `publish` is true, or when its validity or
  /// status changed since the last publication (a body went stale between samples).
  void evaluateWatch(Watch& watch, bool publish);
  void publishStaticTransforms(const std::vector<StaticEdge>& edges);
  void publishMarkers(const Watch& watch);
  void publishDiagnostics();
  /// Evaluates the consistency checks an update of `frames` can change (all when empty), publishes ~consistency
  /// and logs a check that starts or stops failing. Tracker thread.
  void evaluateChecks(const std::vector<FrameId>& frames);

  // Services (services.cpp)
  bool onLookup(LookupPose::Request& req, LookupPose::Response& res);
  bool onRegisterPoints(Event<RegisterPoints>& event);
  bool onCalibratePivot(Event<CalibratePivot>& event);
  bool onCollectPoint(CollectPoint::Request& req, CollectPoint::Response& res);
  bool onVerifyPoint(VerifyPoint::Request& req, VerifyPoint::Response& res);
  bool onCaptureRelation(Event<CaptureRelation>& event);
  /// The tip `point` of tip_frame in reference_frame averaged over a still window (collect_point, verify_point);
  /// throws (naming the frames and the last problem) when none comes within the timeout.
  StillWindow::Average collectStill(const std::string& tip_frame, const std::string& reference_frame,
                                    const Vec3& point, double duration, double max_motion, double timeout);
  /// Admits one long call (at most kMaxLongCalls at once); false = refused, with `message`.
  bool admitLongCall(std::string& message);
  bool onSetTransform(Event<SetTransform>& event);
  bool onListFrames(ListFrames::Request& req, ListFrames::Response& res);
  bool onSaveCalibration(Event<std_srvs::Trigger>& event);
  bool onLock(Event<std_srvs::SetBool>& event);
  /// The write path; throws (the message) when the write is refused.
  std::string write(const std::string& service, const std::string& caller, const StaticEdge& edge, bool store);

  ros::NodeHandle nh_, pnh_;
  ros::CallbackQueue tracker_queue_, long_queue_;
  ros::NodeHandle tracker_nh_, tracker_pnh_, long_pnh_;  // nh_/pnh_ on those queues
  SceneConfig scene_;
  std::string calibration_path_;
  std::unique_ptr<FrameGraph> graph_;
  std::unique_ptr<CalibrationStore> store_;
  std::vector<std::unique_ptr<Body>> bodies_;
  std::vector<std::unique_ptr<Watch>> watches_;
  std::vector<std::shared_ptr<KinematicChainEdges>> chains_;
  std::unique_ptr<ConsistencyMonitor> monitor_;
  std::vector<std::vector<FrameId>> chain_frames_;  // per chain: its link frames
  std::vector<ros::Subscriber> joint_state_subscribers_;
  PivotCollector pivot_;
  std::atomic<int> long_calls_{0};
  std::uint64_t reported_time_jumps_ = 0;  // tracker thread

  ros::Publisher error_bounds_publisher_, markers_publisher_, diagnostics_publisher_, consistency_publisher_;
  ros::Publisher tf_publisher_;  // /tf, as tf2_ros::TransformBroadcaster does, with the bodies' messages reused
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> tf_static_broadcaster_;  // used under the store's lock
  std::vector<ros::ServiceServer> services_;
  ros::Timer clock_timer_, diagnostics_timer_;
  std::vector<ros::Timer> watch_timers_;
  std::vector<ros::Subscriber> array_subscribers_;  // PoseArray topics shared by several bodies
};

}  // namespace surgnav
