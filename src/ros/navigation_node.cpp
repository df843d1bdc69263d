// Start-up of the surgnav node: scene, calibration file, graph, publishers, services, timers.
#include "surgnav/ros/navigation_node.h"

#include <visualization_msgs/MarkerArray.h>

#include <geometry_msgs/PoseWithCovarianceStamped.h>

#include "surgnav/ErrorBound.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

NavigationNode::NavigationNode(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

void NavigationNode::initialize() {
  loadScene();
  buildGraph();
  advertise();
  subscribeBodies();
  ROS_INFO_STREAM("surgnav: scene '" << scene_.source_name << "' resolved:\n" << describeScene(scene_));
}

void NavigationNode::loadScene() {
  std::string scene_path;
  if (!pnh_.getParam("scene", scene_path) || scene_path.empty()) {
    throw ConfigError("parameter '" + pnh_.resolveName("scene") + "' (path of the scene YAML) is not set");
  }
  scene_ = loadSceneConfigFile(scene_path);
  // The calibration file: the parameter overrides the scene; "none" disables persistence.
  calibration_path_ = scene_.calibration_file;
  std::string param_path;
  if (pnh_.getParam("calibration_file", param_path) && !param_path.empty()) {
    calibration_path_ = param_path == "none" ? "" : resolveConfigPath(param_path, "");
  }
  if (calibration_path_.empty()) {
    ROS_WARN("surgnav: no calibration file: calibrations and registrations will not be persisted");
    return;
  }
  const CalibrationLoadResult loaded = loadCalibrationWithFallback(calibration_path_);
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
  calibration_data_ = loaded.data;
  for (const std::string& line : applyCalibration(scene_, calibration_data_)) ROS_INFO_STREAM("surgnav: " << line);
}

void NavigationNode::buildGraph() {
  FrameGraphConfig graph_config;
  graph_ = std::make_unique<FrameGraph>(graph_config);
  for (const FrameConfig& frame : scene_.frames) graph_->addFrame(frame.name);

  for (const TrackedBodyConfig& config : scene_.tracked_bodies) {
    auto body = std::make_unique<Body>();
    body->config = config;
    TrackedEdgeConfig edge;
    edge.max_age = config.max_age > 0.0 ? config.max_age : std::numeric_limits<double>::infinity();
    edge.buffer_duration = scene_.interpolation.buffer_duration;
    edge.max_interpolation_gap = scene_.interpolation.max_gap;
    edge.extrapolation_tolerance = scene_.interpolation.extrapolation_tolerance;
    edge.bound_sigmas = scene_.bound_sigmas;
    const BodyErrorModelConfig& model = config.error_model;
    if (model.type == BodyErrorModelType::Fixed) {
      edge.default_covariance = model.covariance;
      edge.bounds = model.bounds;
    } else if (model.type == BodyErrorModelType::Markers) {
      bool isotropic = true;
      const Mat3& C0 = model.marker_covariances.front();
      for (const Mat3& C : model.marker_covariances) {
        isotropic = isotropic && (C - C0).cwiseAbs().maxCoeff() <= 1e-15 &&
                    (C - C(0, 0) * Mat3::Identity()).cwiseAbs().maxCoeff() <= 1e-15;
      }
      body->anisotropic_markers = !isotropic;
      body->marker_model = isotropic ? markerBodyErrorModel(model.markers, model.fle_rms)
                                     : markerBodyErrorModel(model.markers, model.marker_covariances);
    }
    graph_->setTracked(config.parent, config.frame, edge);
    bodies_.push_back(std::move(body));
  }

  for (const StaticEdgeConfig& edge : scene_.static_edges) {
    if (edge.placeholder) {
      // A placeholder (an identity CT registration, say) is never reported as valid: the child stays
      // unconnected until a registration or calibration replaces it.
      graph_->addFrame(edge.parent);
      graph_->addFrame(edge.child);
      ROS_WARN_STREAM("surgnav: '" << edge.child << "' has only a placeholder edge from '" << edge.parent
                                   << "': chains through it are NOT_CONNECTED until it is registered");
      continue;
    }
    StaticProvenance provenance;
    provenance.method = "config";
    if (const CalibrationEntry* entry = calibration_data_.find(edge.child)) {
      provenance.method = entry->provenance.method;
      provenance.sample_count = static_cast<int>(entry->provenance.samples);
      provenance.residual = entry->provenance.residual;
    }
    graph_->addStatic(edge.parent, edge.child, edge.rotation, edge.translation, edge.covariance, edge.bounds,
                      provenance);
  }
}

void NavigationNode::advertise() {
  error_bounds_publisher_ = pnh_.advertise<ErrorBound>("error_bounds", 100);
  markers_publisher_ = pnh_.advertise<visualization_msgs::MarkerArray>("markers", 10);
  diagnostics_publisher_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  tf_broadcaster_ = std::make_unique<tf2_ros::TransformBroadcaster>();
  tf_static_broadcaster_ = std::make_unique<tf2_ros::StaticTransformBroadcaster>();
  publishStaticTransforms();

  for (const WatchConfig& config : scene_.watches) {
    auto watch = std::make_unique<Watch>();
    watch->config = config;
    watch->pose_publisher = pnh_.advertise<geometry_msgs::PoseWithCovarianceStamped>(config.name + "/pose", 10);
    if (config.rate > 0.0) {
      Watch* w = watch.get();
      watch_timers_.push_back(pnh_.createTimer(ros::Duration(1.0 / config.rate),
                                               [this, w](const ros::TimerEvent&) { evaluateWatch(*w, true); }));
    }
    watches_.push_back(std::move(watch));
  }

  services_.push_back(pnh_.advertiseService("lookup", &NavigationNode::onLookup, this));
  services_.push_back(pnh_.advertiseService("register_points", &NavigationNode::onRegisterPoints, this));
  services_.push_back(pnh_.advertiseService("calibrate_pivot", &NavigationNode::onCalibratePivot, this));
  services_.push_back(pnh_.advertiseService("collect_point", &NavigationNode::onCollectPoint, this));
  services_.push_back(pnh_.advertiseService("set_transform", &NavigationNode::onSetTransform, this));
  services_.push_back(pnh_.advertiseService("list_frames", &NavigationNode::onListFrames, this));
  services_.push_back(pnh_.advertiseService("save_calibration", &NavigationNode::onSaveCalibration, this));

  // The graph clock follows ROS time (sim time under playback), so bodies that stop reporting go STALE and
  // the watches say so even when no sample arrives.
  double clock_rate = 20.0;
  pnh_.param("clock_rate", clock_rate, clock_rate);
  if (!(clock_rate > 0.0)) throw ConfigError("parameter 'clock_rate' must be > 0 Hz");
  clock_timer_ = pnh_.createTimer(ros::Duration(1.0 / clock_rate), [this](const ros::TimerEvent&) {
    const ros::Time now = ros::Time::now();
    if (now.isZero()) return;  // sim time before the first /clock
    noteInsertResult(graph_->setCurrentTime(now.toSec()));
    for (auto& watch : watches_) evaluateWatch(*watch, false);
  });
  diagnostics_timer_ = pnh_.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { publishDiagnostics(); });
}

}  // namespace surgnav
