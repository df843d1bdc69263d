// Start-up of the surgnav node: scene, session, publishers, services, timers, spinners.
#include "surgnav/ros/navigation_node.h"

#include <algorithm>
#include <cstdint>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <visualization_msgs/MarkerArray.h>

#include "surgnav/Consistency.h"
#include "surgnav/ImageGeometries.h"
#include "surgnav/core/errors.h"
#include "surgnav/ros/conversions.h"

namespace surgnav {

NavigationNode::NavigationNode(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), tracker_nh_(nh), tracker_pnh_(pnh), long_pnh_(pnh) {
  tracker_nh_.setCallbackQueue(&tracker_queue_);
  tracker_pnh_.setCallbackQueue(&tracker_queue_);
  long_pnh_.setCallbackQueue(&long_queue_);
}

NavigationNode::~NavigationNode() = default;

void NavigationNode::initialize() {
  std::string scene_path;
  if (!pnh_.getParam("scene", scene_path) || scene_path.empty()) {
    throw ConfigError("parameter '" + pnh_.resolveName("scene") + "' (path of the scene YAML) is not set");
  }
  // Kinematic chains may name their URDF by a parameter (robot_description, as robot_state_publisher does).
  SceneConfig scene = loadSceneConfigFile(scene_path, [this](const std::string& param) {
    std::string urdf;
    if (!nh_.getParam(param, urdf) || urdf.empty()) {
      throw ConfigError("parameter '" + nh_.resolveName(param) + "' (the robot's URDF) is not set");
    }
    return urdf;
  });
  // The calibration file: the parameter overrides the scene; "none" disables persistence.
  std::string calibration_path = scene.calibration_file;
  std::string param_path;
  if (pnh_.getParam("calibration_file", param_path) && !param_path.empty()) {
    calibration_path = param_path == "none" ? "" : resolveConfigPath(param_path, "");
  }
  advertise(scene.watches.size());
  ROS_INFO_STREAM("surgnav: scene '" << scene.source_name << "' resolved:\n" << describeScene(scene));
  session_ = std::make_unique<NavigationSession>(std::move(scene), calibration_path, *this);
  session_->start();
  for (std::size_t i = 0; i < session_->watchCount(); ++i) {
    WatchOutput out;
    out.pose_publisher =
        pnh_.advertise<geometry_msgs::PoseWithCovarianceStamped>(session_->watch(i).config.name + "/pose", 10);
    watch_outputs_.push_back(std::move(out));
  }
  advertiseServices();
  subscribe();
  startTimers();
}

void NavigationNode::advertise(std::size_t watches) {
  // One topic for every watch: at a 1 kHz tracker each on_update watch adds ~1000 messages/s, so the outgoing queue
  // holds ~1 s per watch (the load benchmark lost messages in 100 ms stalls of the machine with a fixed 100).
  const auto error_bounds_queue = static_cast<std::uint32_t>(std::max<std::size_t>(100, 1000 * watches));
  error_bounds_publisher_ = pnh_.advertise<ErrorBound>("error_bounds", error_bounds_queue);
  markers_publisher_ = pnh_.advertise<visualization_msgs::MarkerArray>("markers", 10);
  diagnostics_publisher_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  consistency_publisher_ = pnh_.advertise<Consistency>("consistency", 100);
  tf_publisher_ = nh_.advertise<tf2_msgs::TFMessage>("/tf", 100);
  image_geometry_publisher_ = pnh_.advertise<ImageGeometries>("image_geometry", 1, /*latch=*/true);
  tf_static_broadcaster_ = std::make_unique<tf2_ros::StaticTransformBroadcaster>();
}

void NavigationNode::startTimers() {
  // The session clock follows ROS time (sim time under playback), so bodies that stop reporting go STALE and the
  // watches say so even when no sample arrives.
  double clock_rate = 20.0;
  pnh_.param("clock_rate", clock_rate, clock_rate);
  if (!(clock_rate > 0.0 && clock_rate <= 1000.0)) throw ConfigError("parameter 'clock_rate' must be in (0, 1000] Hz");
  timers_.push_back(tracker_pnh_.createTimer(ros::Duration(1.0 / clock_rate), [this](const ros::TimerEvent&) {
    session_->tick(ros_conv::toStamp(ros::Time::now()));
  }));
  for (std::size_t i = 0; i < session_->watchCount(); ++i) {
    const double rate = session_->watch(i).config.rate;
    if (rate <= 0.0) continue;
    timers_.push_back(tracker_pnh_.createTimer(ros::Duration(1.0 / rate),
                                               [this, i](const ros::TimerEvent&) { session_->evaluateWatch(i, true); }));
  }
  timers_.push_back(
      tracker_pnh_.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { publishDiagnostics(); }));
}

void NavigationNode::spin() {
  ros::AsyncSpinner tracker_spinner(1, &tracker_queue_);
  ros::AsyncSpinner long_spinner(NavigationSession::kMaxLongCalls + 1, &long_queue_);
  ros::AsyncSpinner service_spinner(2);
  tracker_spinner.start();
  long_spinner.start();
  service_spinner.start();
  ros::waitForShutdown();
}

}  // namespace surgnav
