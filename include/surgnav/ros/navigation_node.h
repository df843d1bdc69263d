// The surgnav node: tracker input, services, published error bounds, tf, diagnostics and persistence,
// over the ROS-free core (frame graph, registration, pivot calibration).
//
// Threads: an AsyncSpinner (4 threads) serves tracker callbacks, services and timers concurrently. The frame
// graph is itself thread-safe (readers do not block each other); the node's own state (counters, watches,
// live collections, the calibration data) is guarded by the small mutexes below, never held across a
// graph query or a file write, so a slow service (collect_point waits for data, a save fsyncs) cannot stall
// tracker input.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>

#include "surgnav/CalibratePivot.h"
#include "surgnav/CollectPoint.h"
#include "surgnav/ListFrames.h"
#include "surgnav/LookupPose.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/SetTransform.h"
#include "surgnav/core/body_error_model.h"
#include "surgnav/core/calibration_file.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/scene_config.h"

namespace surgnav {

class NavigationNode {
 public:
  NavigationNode(ros::NodeHandle nh, ros::NodeHandle pnh);

  /// Loads and validates the scene and the calibration file, builds the graph, advertises everything.
  /// Throws surgnav::ConfigError (naming the entry or file) on a bad configuration: main() exits non-zero.
  void initialize();

 private:
  // Per tracked body: configuration, error model and health counters.
  struct Body {
    TrackedBodyConfig config;
    std::optional<BodyErrorModel> marker_model;  // Markers error model (isotropic FLE: body-frame covariance)
    bool anisotropic_markers = false;            // per-marker covariances in the tracker frame: refit per pose
    ros::Subscriber subscriber;
    std::atomic<std::uint64_t> received{0}, accepted{0}, rejected_nan{0}, rejected_quaternion{0},
        rejected_frame_id{0}, rejected_stamp{0}, rejected_other{0}, missing_reports{0};
    std::mutex mutex;              // guards the fields below
    std::string last_rejection;    // reason of the latest rejected message (for diagnostics)
    std::vector<double> recent_stamps;  // for the rate estimate
  };
  struct Watch {
    WatchConfig config;
    ros::Publisher pose_publisher;
    std::mutex mutex;
    std::vector<std::string> last_path;  // frames of the chain at the last evaluation
    bool published = false, last_valid = false;
    double last_stamp = -1.0;
  };
  // A live pivot collection.
  struct PivotCollection {
    std::string tool;
    std::vector<ToolPose> poses;
    double last_stamp = 0.0;
  };

  // Start-up (navigation_node.cpp)
  void loadScene();
  void buildGraph();
  void advertise();

  // Tracker input (tracker_input.cpp)
  void subscribeBodies();
  void onPose(Body& body, const std_msgs::Header& header, const geometry_msgs::Pose& pose,
              const boost::array<double, 36>* covariance);
  void reject(Body& body, std::atomic<std::uint64_t>& counter, const std::string& reason);
  /// Warns once per backwards time jump (the graph cleared its tracked buffers).
  void noteInsertResult(InsertResult result);
  /// Re-evaluates and publishes the watches whose chain holds `frame` (on_update watches).
  void onFrameUpdated(const std::string& frame);

  // Publishing (publishers.cpp)
  /// Evaluates a watch at the latest common time. Publishes when `publish` is true, or when its validity
  /// changed since the last publication (a body went stale between samples).
  void evaluateWatch(Watch& watch, bool publish);
  void publishStaticTransforms();
  void publishMarkers(const Watch& watch, const LookupResult& result);
  void publishDiagnostics();

  // Services (services.cpp)
  bool onLookup(LookupPose::Request& req, LookupPose::Response& res);
  bool onRegisterPoints(RegisterPoints::Request& req, RegisterPoints::Response& res);
  bool onCalibratePivot(CalibratePivot::Request& req, CalibratePivot::Response& res);
  bool onCollectPoint(CollectPoint::Request& req, CollectPoint::Response& res);
  bool onSetTransform(SetTransform::Request& req, SetTransform::Response& res);
  bool onListFrames(ListFrames::Request& req, ListFrames::Response& res);
  bool onSaveCalibration(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);

  // Static edges and persistence (persistence.cpp)
  /// Creates or replaces the static edge parent -> child in the graph (TreeStructureError for a tracked
  /// child, a loop, or a second parent when `allow_reparent` is false), republishes /tf_static, and when
  /// `store` persists it. Returns a note for the service message.
  std::string storeStaticEdge(const std::string& parent, const std::string& child, const UncertainTransform& T,
                              const std::optional<Vec6>& bounds, const CalibrationProvenance& provenance,
                              bool store);
  std::string saveCalibration();

  ros::NodeHandle nh_, pnh_;
  SceneConfig scene_;
  std::string calibration_path_;
  std::unique_ptr<FrameGraph> graph_;
  std::vector<std::unique_ptr<Body>> bodies_;
  std::vector<std::unique_ptr<Watch>> watches_;

  std::mutex calibration_mutex_;   // guards calibration_data_ and serialises saves
  CalibrationData calibration_data_;

  std::mutex pivot_mutex_;
  std::optional<PivotCollection> pivot_collection_;

  ros::Publisher error_bounds_publisher_, markers_publisher_, diagnostics_publisher_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> tf_broadcaster_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> tf_static_broadcaster_;
  std::vector<ros::ServiceServer> services_;
  ros::Timer clock_timer_, diagnostics_timer_;
  std::vector<ros::Timer> watch_timers_;
  std::uint64_t reported_time_jumps_ = 0;
  std::mutex time_jump_mutex_;
  double pivot_max_gap_ = 0.0;
};

}  // namespace surgnav
