// Start-up of the surgnav node: scene, graph, calibration file, publishers, services, timers, spinners.
#include "surgnav/ros/navigation_node.h"

#include <algorithm>
#include <cstdint>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <visualization_msgs/MarkerArray.h>

#include "surgnav/Consistency.h"
#include "surgnav/ErrorBound.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/scene_graph.h"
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
  loadScene();
  buildGraph();
  advertise();
  subscribeBodies();
  ROS_INFO_STREAM("surgnav: scene '" << scene_.source_name << "' resolved:\n" << describeScene(scene_));
}

void NavigationNode::spin() {
  ros::AsyncSpinner tracker_spinner(1, &tracker_queue_);
  ros::AsyncSpinner long_spinner(kMaxLongCalls + 1, &long_queue_);
  ros::AsyncSpinner service_spinner(2);
  tracker_spinner.start();
  long_spinner.start();
  service_spinner.start();
  ros::waitForShutdown();
}

void NavigationNode::loadScene() {
  std::string scene_path;
  if (!pnh_.getParam("scene", scene_path) || scene_path.empty()) {
    throw ConfigError("parameter '" + pnh_.resolveName("scene") + "' (path of the scene YAML) is not set");
  }
  // Kinematic chains may name their URDF by a parameter (robot_description, as robot_state_publisher does).
  scene_ = loadSceneConfigFile(scene_path, [this](const std::string& param) {
    std::string urdf;
    if (!nh_.getParam(param, urdf) || urdf.empty()) {
      throw ConfigError("parameter '" + nh_.resolveName(param) + "' (the robot's URDF) is not set");
    }
    return urdf;
  });
  // The calibration file: the parameter overrides the scene; "none" disables persistence.
  calibration_path_ = scene_.calibration_file;
  std::string param_path;
  if (pnh_.getParam("calibration_file", param_path) && !param_path.empty()) {
    calibration_path_ = param_path == "none" ? "" : resolveConfigPath(param_path, "");
  }
}

void NavigationNode::buildGraph() {
  graph_ = buildFrameGraph(scene_, /*external_clock=*/true, &chains_);
  for (const auto& chain : chains_) {
    std::vector<FrameId> frames;
    for (const std::string& link : chain->chain().linkNames()) frames.push_back(graph_->frameId(link));
    chain_frames_.push_back(std::move(frames));
  }
  for (const TrackedBodyConfig& config : scene_.tracked_bodies) {
    auto body = std::make_unique<Body>(config);
    body->frame = graph_->frameId(config.frame);
    bodies_.push_back(std::move(body));
  }
  for (const StaticEdge& edge : scene_.static_edges) {
    if (edge.placeholder) {
      ROS_WARN_STREAM("surgnav: '" << edge.child << "' has only a placeholder edge from '" << edge.parent
                                   << "': chains through it are UNCALIBRATED until it is registered");
    }
  }
  store_ = std::make_unique<CalibrationStore>(*graph_, scene_, calibration_path_);
  monitor_ = std::make_unique<ConsistencyMonitor>(scene_.consistency_checks);
  if (calibration_path_.empty()) {
    ROS_WARN("surgnav: no calibration file: calibrations and registrations will not be persisted");
    return;
  }
  for (const std::string& line : store_->load()) {
    if (line.rfind("SKIPPED", 0) == 0) {
      ROS_ERROR_STREAM("surgnav: " << line);
    } else {
      ROS_INFO_STREAM("surgnav: " << line);
    }
  }
  for (const StoredRelation& r : store_->relations()) {
    if (monitor_->find(r.name) == monitor_->size()) {
      ROS_WARN_STREAM("surgnav: stored relation '" << r.name << "' has no consistency check in the scene: unused");
      continue;
    }
    monitor_->setExpected(r.name, r.relation);
    ROS_INFO_STREAM("surgnav: consistency check '" << r.name << "' armed with the relation captured " << r.relation.provenance.date);
  }
  const CalibrationLoadResult& loaded = store_->loadResult();
  switch (loaded.source) {
    case CalibrationSource::None:
      ROS_INFO_STREAM("surgnav: no calibration file yet at '" << calibration_path_ << "' (first start)");
      break;
    case CalibrationSource::Backup:
      ROS_ERROR_STREAM("surgnav: calibration file refused (" << loaded.main_error << "); loaded the last good copy '"
                                                             << loaded.path_used << "'");
      break;
    case CalibrationSource::Main:
      ROS_INFO_STREAM("surgnav: loaded " << loaded.data.entries.size() << " calibration(s) from '"
                                         << loaded.path_used << "'");
      break;
  }
}

void NavigationNode::advertise() {
  // One topic for every watch: at a 1 kHz tracker each on_update watch adds ~1000 messages/s, so the outgoing queue
  // holds ~1 s per watch (the load benchmark lost messages in 100 ms stalls of the machine with a fixed 100).
  const auto error_bounds_queue = static_cast<std::uint32_t>(std::max<std::size_t>(100, 1000 * scene_.watches.size()));
  error_bounds_publisher_ = pnh_.advertise<ErrorBound>("error_bounds", error_bounds_queue);
  markers_publisher_ = pnh_.advertise<visualization_msgs::MarkerArray>("markers", 10);
  diagnostics_publisher_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  consistency_publisher_ = pnh_.advertise<Consistency>("consistency", 100);
  tf_publisher_ = nh_.advertise<tf2_msgs::TFMessage>("/tf", 100);
  tf_static_broadcaster_ = std::make_unique<tf2_ros::StaticTransformBroadcaster>();
  // /tf_static follows every change of the write path, under its lock (one broadcaster call at a time).
  store_->setChangeCallback([this](const std::vector<StaticEdge>& edges) { publishStaticTransforms(edges); });
  std::vector<StaticEdge> edges;
  for (StaticEdge& e : graph_->staticEdges())
    if (!e.placeholder) edges.push_back(std::move(e));
  publishStaticTransforms(edges);

  for (const WatchConfig& config : scene_.watches) {
    auto watch = std::make_unique<Watch>();
    watch->config = config;
    watch->pose_publisher = pnh_.advertise<geometry_msgs::PoseWithCovarianceStamped>(config.name + "/pose", 10);
    if (config.rate > 0.0) {
      Watch* w = watch.get();
      watch_timers_.push_back(tracker_pnh_.createTimer(ros::Duration(1.0 / config.rate),
                                                       [this, w](const ros::TimerEvent&) { evaluateWatch(*w, true); }));
    }
    watches_.push_back(std::move(watch));
  }

  services_.push_back(pnh_.advertiseService("lookup", &NavigationNode::onLookup, this));
  services_.push_back(pnh_.advertiseService("register_points", &NavigationNode::onRegisterPoints, this));
  services_.push_back(pnh_.advertiseService("calibrate_pivot", &NavigationNode::onCalibratePivot, this));
  services_.push_back(pnh_.advertiseService("set_transform", &NavigationNode::onSetTransform, this));
  services_.push_back(pnh_.advertiseService("list_frames", &NavigationNode::onListFrames, this));
  services_.push_back(pnh_.advertiseService("save_calibration", &NavigationNode::onSaveCalibration, this));
  services_.push_back(pnh_.advertiseService("lock", &NavigationNode::onLock, this));
  services_.push_back(long_pnh_.advertiseService("collect_point", &NavigationNode::onCollectPoint, this));
  services_.push_back(long_pnh_.advertiseService("verify_point", &NavigationNode::onVerifyPoint, this));
  services_.push_back(long_pnh_.advertiseService("capture_relation", &NavigationNode::onCaptureRelation, this));

  // The graph clock follows ROS time (sim time under playback), so bodies that stop reporting go STALE and
  // the watches say so even when no sample arrives.
  double clock_rate = 20.0;
  pnh_.param("clock_rate", clock_rate, clock_rate);
  if (!(clock_rate > 0.0 && clock_rate <= 1000.0)) throw ConfigError("parameter 'clock_rate' must be in (0, 1000] Hz");
  clock_timer_ = tracker_pnh_.createTimer(ros::Duration(1.0 / clock_rate), [this](const ros::TimerEvent&) {
    followClock();
    evaluateChecks({});
    for (auto& watch : watches_) evaluateWatch(*watch, false);
  });
  diagnostics_timer_ =
      tracker_pnh_.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { publishDiagnostics(); });
}

}  // namespace surgnav
