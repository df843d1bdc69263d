// surgnav_sim_tracker: a simulated optical tracker for the default scene, and the robot-held ultrasound probe of the
// robot scene (ROS node).
//
// Publishes, at ~rate Hz, every tracked body of the scene that the scripted scenario knows (patient_ref, pointer,
// us_probe; include/surgnav/sim/sim_scenario.h has the timeline) on the body's topic from the scene, in the
// body's message type (PoseStamped / TransformStamped / PoseWithCovarianceStamped), header.frame_id = the body's
// frame_id (the tracker frame), translation divided by the body's unit_scale, stamp = ros::Time::now() at the
// sample (so it follows /clock under use_sim_time). An occluded body is simply not published.
// Pacing is by wall time (absolute deadlines, no drift); the scenario time of sample k is k / rate (then modulo
// the scenario length when looping), so the script and the noise sequence are reproducible for a seed.
// Noise: for a `markers` error model, each marker (scene geometry, in the tracker frame at the true pose) gets
// Gaussian FLE with the scene's marker covariance (fle_rms: sigma = fle_rms / sqrt 3 per axis) and the pose is
// refitted by SVD; for a `fixed` model the pose is perturbed by a draw from its covariance; for `message` by
// 0.25 mm / 1 mrad per axis, carried in the message.
//
// Private parameters:
//   scene (string, required; launch/sim.launch passes $(find surgnav)/config/default_scene.yaml)
//   rate (Hz, default 60, (0, 1000]), seed (int, default 1: occlusion schedule and noise),
//   duration (s of scenario time, 0 = run forever, looping the scenario; default 0),
//   start_delay (s of wall time before the first sample; default 0),
//   noise (bool, default true), occlusions (bool, default true),
//   hold_breath_during_pivot (bool, default true), breathing_amplitude (m, default 0.0015),
//   trace_duration (s, default 53.5; the scenario then lasts 46.5 s + trace_duration),
//   lost_report ("none": an occluded body publishes nothing (default); "nan": a NaN pose, as polaris-style drivers
//       do; "stamp_zero": the last pose with header.stamp 0, as the cisst/CRTK bridges do),
//   robot (bool, default true): simulate the arm when the scene has the kinematic chain 'arm' (below).
// Bodies of message_type PoseArray share one array per topic (each at its index; NaN where a body is occluded).
// Topics (private namespace ~ = /<node name>/):
//   ~ground_truth/<frame> (PoseStamped, per sample, also while occluded): true pose of patient_ref, pointer,
//       us_probe in the tracker frame, same stamp as the measurement;
//   ~ground_truth/pointer_tip_in_ct (PointStamped, frame ct, per sample): true tip in CT;
//   ~ground_truth/ct (PoseStamped, latched, frame patient_ref): the true registration T_patient_ref_ct;
//   ~ground_truth/pointer_tip (PoseStamped, latched, frame pointer): the true tip offset (0, 0, -0.16);
//   ~ground_truth/fiducials_ct, ~ground_truth/fiducials_ref (PoseArray, latched, frames ct / patient_ref):
//       the fiducials in order (index k = "fiducial k"), positions only (orientation identity);
//   ~phase (std_msgs/String, latched, on change): "waiting" (start_delay), "start", "pivot", "transfer",
//       "fiducial <k>" (k 0-based), "trace", then "done" when a finite duration ends.
// Robot (config/robot_us_scene.yaml; include/surgnav/sim/sim_robot.h has the trajectory and the error model): when the
// scene has a kinematic chain named 'arm' with surgnav_arm6's six joints, the arm sweeps the probe over the patient
// (the trajectory's time is the scenario time since the start, not looped) and publishes, per sample and with the
// same stamp as the optical bodies:
//   <joint_states_topic> (sensor_msgs/JointState): the six joints, position = true value + N(0, sigma_position^2),
//       velocity = the true velocity;
//   ~ground_truth/us_image (PoseStamped, frame = the chain's parent): the true image frame (the static edge
//       'us_image' under a chain link), i.e. through the true robot: base, link and image-calibration errors drawn
//       once from the scene's sigmas (seed), fixed for the run (noise:=false: none, and no joint noise);
//   ~ground_truth/us_image_point (PointStamped, chain parent) and ~ground_truth/us_image_point_in_patient_ref
//       (PointStamped, patient_ref; when patient_ref is tracked in the chain's parent frame): the true position of
//       the point of the first watch whose source is us_image (its origin when there is none).
// Parameters: ~robot/joint_names, ~robot/image_point ([x, y, z] in us_image, m), ~robot/base_error and
// ~robot/image_error ([dx, dy, dz, drx, dry, drz], message convention, m, rad), ~robot/origin_errors (strings
// "joint dx dy dz drx dry drz").
// Parameters it sets (for scripts): ~total_duration, ~phase_names, ~phase_starts, ~phase_ends (scenario time,
// s), ~fiducials_ct and ~fiducials_ref (flat [x0, y0, z0, x1, ...], m), ~T_patient_ref_ct
// ([x, y, z, qx, qy, qz, qw]), ~occlusion_schedule (strings "frame start end", scenario time, s).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <geometry_msgs/PointStamped.h>
#include <geometry_msgs/PoseArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/JointState.h>
#include <std_msgs/String.h>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/core/uncertain_transform.h"
#include "surgnav/sim/sim_robot.h"
#include "surgnav/sim/sim_scenario.h"

using namespace surgnav;
using namespace surgnav::sim;

namespace {

/// One simulated tracked body and its reusable messages.
struct BodyOutput {
  SimBody body = SimBody::Pointer;
  TrackedBodyConfig config;
  ros::Publisher pub;
  ros::Publisher truth_pub;
  // Noise: markers (refit) or a Gaussian in the message convention (fixed / message models).
  std::optional<MarkerPoseSimulator> markers;
  bool isotropic_markers = true;
  BodyErrorModel marker_model;  // isotropic: pose-independent internal covariance
  Mat6 message_cov = Mat6::Zero();
  Mat6 message_cov_sqrt = Mat6::Zero();
  // Messages reused every sample (no per-message allocation of the frame id strings).
  geometry_msgs::PoseStamped pose_msg;
  geometry_msgs::TransformStamped transform_msg;
  geometry_msgs::PoseWithCovarianceStamped pwc_msg;
  geometry_msgs::PoseStamped truth_msg;
  struct ArrayOutput* array = nullptr;  // PoseArray bodies: the shared message of their topic
};

/// One PoseArray topic shared by several bodies (polaris-style drivers).
struct ArrayOutput {
  ros::Publisher pub;
  geometry_msgs::PoseArray msg;
};

/// The simulated arm holding the ultrasound probe (sim_robot.h): its JointState and the ground truth of the image.
class RobotOutput {
 public:
  RobotOutput(ros::NodeHandle& nh, ros::NodeHandle& pnh, const SceneConfig& scene, const KinematicChainConfig& chain,
              unsigned seed, bool noise)
      : robot_(chain, imageEdge(scene, chain), seed, noise), noise_rng_(noiseSeed(seed)) {
    joint_pub_ = nh.advertise<sensor_msgs::JointState>(chain.joint_states_topic, 100);
    joint_msg_.name = robot_.chain().movableJointNames();
    const TrackedBodyConfig* ref = scene.findTrackedBody("patient_ref");
    with_ref_ = ref && ref->parent == chain.parent;
    if (robot_.hasImage()) {
      for (const WatchConfig& w : scene.watches) {
        if (w.source == robot_.imageEdge().child) {
          point_ = w.point;
          break;
        }
      }
      image_msg_.header.frame_id = point_msg_.header.frame_id = chain.parent;
      point_ref_msg_.header.frame_id = "patient_ref";
      image_pub_ = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/" + robot_.imageEdge().child, 100);
      point_pub_ = pnh.advertise<geometry_msgs::PointStamped>("ground_truth/" + robot_.imageEdge().child + "_point", 100);
      if (with_ref_) {
        point_ref_pub_ = pnh.advertise<geometry_msgs::PointStamped>(
            "ground_truth/" + robot_.imageEdge().child + "_point_in_patient_ref", 100);
      }
    } else {
      ROS_WARN("surgnav_sim_tracker: no static edge 'us_image' under a link of chain '%s': joint states only",
               chain.name.c_str());
    }
    setParameters(pnh);
    ROS_INFO("surgnav_sim_tracker: robot '%s' (%zu joints) on %s, %s", chain.name.c_str(), joint_msg_.name.size(),
             chain.joint_states_topic.c_str(), noise ? "drawn link/base/image errors and joint noise" : "exact");
  }

  /// One sample at scenario time t (s since the start); T_parent_ref: the true patient reference pose.
  void publish(const ros::Time& stamp, double t, const RigidPose& T_parent_ref) {
    robot_.trajectory().sample(t, q_, qd_);
    if (robot_.hasImage()) {
      const RigidPose T = robot_.imagePose(q_);
      const Vec3 p = T * point_;
      image_msg_.header.stamp = point_msg_.header.stamp = point_ref_msg_.header.stamp = stamp;
      image_msg_.pose = ros_conv::toPoseMsg(T.R, T.t);
      image_pub_.publish(image_msg_);
      setPoint(point_msg_, p);
      point_pub_.publish(point_msg_);
      if (with_ref_) {
        setPoint(point_ref_msg_, T_parent_ref.inverse() * p);
        point_ref_pub_.publish(point_ref_msg_);
      }
    }
    const Eigen::VectorXd q_read = robot_.measure(q_, noise_rng_);
    joint_msg_.header.stamp = stamp;
    joint_msg_.position.assign(q_read.data(), q_read.data() + q_read.size());
    joint_msg_.velocity.assign(qd_.data(), qd_.data() + qd_.size());
    joint_pub_.publish(joint_msg_);
  }

 private:
  static const StaticEdge* imageEdge(const SceneConfig& scene, const KinematicChainConfig& chain) {
    const StaticEdge* e = scene.findStaticEdge("us_image");
    if (!e) return nullptr;
    const std::vector<std::string> links = chain.chain->linkNames();
    return std::find(links.begin(), links.end(), e->parent) == links.end() ? nullptr : e;
  }
  // The joint noise has its own stream: the optical noise sequence of a seed is the same with or without a robot.
  static std::mt19937 noiseSeed(unsigned seed) {
    std::seed_seq seq{seed, 0x10147u};
    return std::mt19937(seq);
  }
  static void setPoint(geometry_msgs::PointStamped& m, const Vec3& p) {
    m.point.x = p.x();
    m.point.y = p.y();
    m.point.z = p.z();
  }
  static std::vector<double> asVector(const Vec6& v) { return std::vector<double>(v.data(), v.data() + 6); }

  void setParameters(ros::NodeHandle& pnh) const {
    pnh.setParam("robot/joint_names", joint_msg_.name);
    pnh.setParam("robot/image_point", std::vector<double>{point_.x(), point_.y(), point_.z()});
    pnh.setParam("robot/base_error", asVector(robot_.errors().base));
    pnh.setParam("robot/image_error", asVector(robot_.errors().image));
    std::vector<std::string> origins;
    const auto& joints = robot_.chain().joints();
    for (std::size_t i = 0; i < joints.size(); ++i) {
      const Vec6& e = robot_.errors().origin[i];
      if (e.isZero()) continue;
      char buf[256];
      std::snprintf(buf, sizeof buf, "%s %.9g %.9g %.9g %.9g %.9g %.9g", joints[i].name.c_str(), e(0), e(1), e(2),
                    e(3), e(4), e(5));
      origins.emplace_back(buf);
    }
    pnh.setParam("robot/origin_errors", origins);
  }

  SimRobot robot_;
  std::mt19937 noise_rng_;
  bool with_ref_ = false;
  Vec3 point_ = Vec3::Zero();
  Eigen::VectorXd q_, qd_;
  ros::Publisher joint_pub_, image_pub_, point_pub_, point_ref_pub_;
  sensor_msgs::JointState joint_msg_;
  geometry_msgs::PoseStamped image_msg_;
  geometry_msgs::PointStamped point_msg_, point_ref_msg_;
};

geometry_msgs::Pose nanPose() {
  geometry_msgs::Pose p;
  p.position.x = p.position.y = p.position.z = std::nan("");
  p.orientation.x = p.orientation.y = p.orientation.z = p.orientation.w = std::nan("");
  return p;
}

template <typename T>
T param(ros::NodeHandle& nh, const std::string& name, const T& def) {
  T v;
  nh.param<T>(name, v, def);
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "surgnav_sim_tracker");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    const double rate = param<double>(pnh, "rate", 60.0);
    const int seed = param<int>(pnh, "seed", 1);
    const std::string scene_path = param<std::string>(pnh, "scene", "");
    const double duration = param<double>(pnh, "duration", 0.0);
    const double start_delay = param<double>(pnh, "start_delay", 0.0);
    const bool noise = param<bool>(pnh, "noise", true);
    const bool occlusions = param<bool>(pnh, "occlusions", true);
    if (!(rate > 0.0 && rate <= 1000.0)) throw InvalidInputError("~rate must be in (0, 1000] Hz");
    if (!(duration >= 0.0) || !std::isfinite(duration)) throw InvalidInputError("~duration must be >= 0 s");
    if (!(start_delay >= 0.0) || !std::isfinite(start_delay)) throw InvalidInputError("~start_delay must be >= 0 s");
    if (scene_path.empty()) {
      throw InvalidInputError("~scene is not set (launch/sim.launch passes $(find surgnav)/config/default_scene.yaml)");
    }

    SimScenarioConfig sc_config;
    sc_config.seed = static_cast<unsigned>(seed);
    sc_config.hold_breath_during_pivot =
        param<bool>(pnh, "hold_breath_during_pivot", sc_config.hold_breath_during_pivot);
    sc_config.breathing_amplitude = param<double>(pnh, "breathing_amplitude", sc_config.breathing_amplitude);
    sc_config.trace_duration = param<double>(pnh, "trace_duration", sc_config.trace_duration);
    if (!occlusions) sc_config.occlusion_count = {{0, 0, 0}};
    const SimScenario scenario(sc_config);

    const std::string lost_report = param<std::string>(pnh, "lost_report", "none");
    if (lost_report != "none" && lost_report != "nan" && lost_report != "stamp_zero") {
      throw InvalidInputError("~lost_report must be none, nan or stamp_zero, got '" + lost_report + "'");
    }
    const SceneConfig scene = loadSceneConfigFile(scene_path);
    std::vector<std::unique_ptr<BodyOutput>> bodies;
    std::map<std::string, std::unique_ptr<ArrayOutput>> arrays;
    for (const TrackedBodyConfig& tb : scene.tracked_bodies) {
      SimBody b;
      if (!bodyFromFrameName(tb.frame, b)) {
        ROS_WARN("surgnav_sim_tracker: the scenario does not script tracked body '%s' (topic %s): not simulated",
                 tb.frame.c_str(), tb.topic.c_str());
        continue;
      }
      auto out = std::make_unique<BodyOutput>();
      out->body = b;
      out->config = tb;
      const std::string frame_id = tb.frame_id.empty() ? tb.parent : tb.frame_id;
      switch (tb.message_type) {
        case TrackerMessageType::PoseStamped:
          out->pub = nh.advertise<geometry_msgs::PoseStamped>(tb.topic, 100);
          break;
        case TrackerMessageType::TransformStamped:
          out->pub = nh.advertise<geometry_msgs::TransformStamped>(tb.topic, 100);
          break;
        case TrackerMessageType::PoseWithCovarianceStamped:
          out->pub = nh.advertise<geometry_msgs::PoseWithCovarianceStamped>(tb.topic, 100);
          break;
        case TrackerMessageType::PoseArray: {
          auto& a = arrays[tb.topic];
          if (!a) {
            a = std::make_unique<ArrayOutput>();
            a->pub = nh.advertise<geometry_msgs::PoseArray>(tb.topic, 100);
            a->msg.header.frame_id = frame_id;
          }
          if (a->msg.poses.size() <= static_cast<std::size_t>(tb.index)) a->msg.poses.resize(tb.index + 1, nanPose());
          out->array = a.get();
          break;
        }
      }
      out->pose_msg.header.frame_id = frame_id;
      out->transform_msg.header.frame_id = frame_id;
      out->transform_msg.child_frame_id = tb.frame;
      out->pwc_msg.header.frame_id = frame_id;
      out->truth_msg.header.frame_id = tb.parent;
      out->truth_pub = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/" + tb.frame, 100);

      const BodyErrorModelConfig& em = tb.error_model;
      if (em.type == BodyErrorModelType::Markers) {
        out->markers.emplace(em.markers, em.marker_covariances);
        out->isotropic_markers = isIsotropicFle(em.marker_covariances);  // the node's rule (body_error_model.h)
        if (out->isotropic_markers) {
          out->marker_model = markerBodyErrorModel(em.markers, em.marker_covariances, Mat3::Identity(), em.fit);
        }
      } else if (em.type == BodyErrorModelType::Fixed) {
        out->message_cov = em.covariance;
      } else {
        Vec6 sig;
        sig << 2.5e-4, 2.5e-4, 2.5e-4, 1e-3, 1e-3, 1e-3;
        out->message_cov = sig.cwiseAbs2().asDiagonal();
      }
      out->message_cov_sqrt = covarianceSqrt(out->message_cov);
      ROS_INFO("surgnav_sim_tracker: %s on %s (%s, %s noise)", tb.frame.c_str(), tb.topic.c_str(),
               toString(tb.message_type).c_str(), noise ? toString(em.type).c_str() : "no");
      bodies.push_back(std::move(out));
    }
    std::unique_ptr<RobotOutput> robot;
    const bool simulate_robot = param<bool>(pnh, "robot", true);
    for (const KinematicChainConfig& chain : scene.kinematic_chains) {
      if (chain.name == kSimArmChainName && simulate_robot) {
        robot = std::make_unique<RobotOutput>(nh, pnh, scene, chain, static_cast<unsigned>(seed), noise);
      } else if (chain.name == kSimArmChainName) {
        ROS_INFO("surgnav_sim_tracker: ~robot is false: kinematic chain '%s' not simulated", chain.name.c_str());
      } else {
        ROS_WARN("surgnav_sim_tracker: the scenario does not script kinematic chain '%s' (topic %s): not simulated",
                 chain.name.c_str(), chain.joint_states_topic.c_str());
      }
    }
    if (bodies.empty() && !robot) {
      throw InvalidInputError("scene '" + scene_path + "' has no body or robot the scenario scripts");
    }

    // ----- ground truth that does not change: latched -----
    ros::Publisher phase_pub = pnh.advertise<std_msgs::String>("phase", 1, true);
    ros::Publisher tip_ct_pub = pnh.advertise<geometry_msgs::PointStamped>("ground_truth/pointer_tip_in_ct", 100);
    ros::Publisher ct_pub = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/ct", 1, true);
    ros::Publisher tip_pub = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/pointer_tip", 1, true);
    ros::Publisher fid_ct_pub = pnh.advertise<geometry_msgs::PoseArray>("ground_truth/fiducials_ct", 1, true);
    ros::Publisher fid_ref_pub = pnh.advertise<geometry_msgs::PoseArray>("ground_truth/fiducials_ref", 1, true);

    std_msgs::String phase_msg;
    phase_msg.data = "waiting";
    phase_pub.publish(phase_msg);

    // Parameters for scripts.
    {
      std::vector<std::string> names;
      std::vector<double> starts, ends;
      for (const SimPhase& p : scenario.phases()) {
        names.push_back(p.name);
        starts.push_back(p.start);
        ends.push_back(p.end);
      }
      pnh.setParam("total_duration", scenario.totalDuration());
      pnh.setParam("phase_names", names);
      pnh.setParam("phase_starts", starts);
      pnh.setParam("phase_ends", ends);
      std::vector<double> fct, fref;
      for (std::size_t k = 0; k < scenario.fiducialsCt().size(); ++k) {
        for (int i = 0; i < 3; ++i) {
          fct.push_back(scenario.fiducialsCt()[k](i));
          fref.push_back(scenario.fiducialsRef()[k](i));
        }
      }
      pnh.setParam("fiducials_ct", fct);
      pnh.setParam("fiducials_ref", fref);
      const RigidPose& T = scenario.T_patient_ref_ct();
      const Eigen::Vector4d q = quaternionToXyzw(quaternionFromMatrix(T.R));
      pnh.setParam("T_patient_ref_ct", std::vector<double>{T.t.x(), T.t.y(), T.t.z(), q(0), q(1), q(2), q(3)});
      std::vector<std::string> occ;
      for (const SimOcclusion& o : scenario.occlusions()) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "%s %.3f %.3f", frameName(o.body), o.start, o.end);
        occ.emplace_back(buf);
        ROS_INFO("surgnav_sim_tracker: occlusion of %s in [%.3f, %.3f) s", frameName(o.body), o.start, o.end);
      }
      pnh.setParam("occlusion_schedule", occ);
    }

    if (start_delay > 0.0) ros::WallDuration(start_delay).sleep();
    // Under use_sim_time, wait for the first /clock message so that no sample is stamped 0.
    while (ros::ok() && !ros::Time::isValid()) ros::WallDuration(0.01).sleep();
    if (!ros::ok()) return 0;
    while (ros::ok() && ros::Time::now().isZero()) ros::WallDuration(0.01).sleep();

    {
      const ros::Time now = ros::Time::now();
      geometry_msgs::PoseStamped ct;
      ct.header.stamp = now;
      ct.header.frame_id = "patient_ref";
      ct.pose = ros_conv::toPoseMsg(scenario.T_patient_ref_ct().R, scenario.T_patient_ref_ct().t);
      ct_pub.publish(ct);
      geometry_msgs::PoseStamped tip;
      tip.header.stamp = now;
      tip.header.frame_id = "pointer";
      tip.pose = ros_conv::toPoseMsg(Mat3::Identity(), kPointerTipOffset);
      tip_pub.publish(tip);
      geometry_msgs::PoseArray fct, fref;
      fct.header.stamp = fref.header.stamp = now;
      fct.header.frame_id = "ct";
      fref.header.frame_id = "patient_ref";
      for (std::size_t k = 0; k < scenario.fiducialsCt().size(); ++k) {
        geometry_msgs::Pose p;
        p = ros_conv::toPoseMsg(Mat3::Identity(), scenario.fiducialsCt()[k]);
        fct.poses.push_back(p);
        p = ros_conv::toPoseMsg(Mat3::Identity(), scenario.fiducialsRef()[k]);
        fref.poses.push_back(p);
      }
      fid_ct_pub.publish(fct);
      fid_ref_pub.publish(fref);
    }

    std::seed_seq seq{static_cast<unsigned>(seed), 0x5eedu};
    std::mt19937 rng(seq);
    std::normal_distribution<double> normal(0.0, 1.0);
    geometry_msgs::PointStamped tip_ct_msg;
    tip_ct_msg.header.frame_id = "ct";
    SimTruth truth;

    const double period = 1.0 / rate;
    const double total = scenario.totalDuration();
    ROS_INFO("surgnav_sim_tracker: %zu bodies at %.1f Hz, seed %d, scenario %.1f s, %s", bodies.size(), rate, seed,
             total, duration > 0.0 ? ("duration " + std::to_string(duration) + " s").c_str() : "looping");

    int last_phase = -1;
    long last_loop = -1;
    ros::WallTime t0 = ros::WallTime::now();
    long k0 = 0;  // sample index at t0 (pacing restarts after a long stall)
    for (long k = 0; ros::ok(); ++k) {
      const double elapsed = static_cast<double>(k) * period;  // scenario time since the start, s
      if (duration > 0.0 && elapsed >= duration) break;
      // Pace by absolute deadlines (no drift); after a stall of more than 0.2 s restart the pacing.
      const ros::WallTime deadline = t0 + ros::WallDuration(static_cast<double>(k - k0) * period);
      const ros::WallTime wall_now = ros::WallTime::now();
      if (deadline > wall_now) {
        (deadline - wall_now).sleep();
      } else if ((wall_now - deadline).toSec() > 0.2) {
        ROS_WARN_THROTTLE(5.0, "surgnav_sim_tracker: %.3f s behind schedule, restarting the pacing",
                          (wall_now - deadline).toSec());
        t0 = wall_now;
        k0 = k;
      }
      const long loop = static_cast<long>(std::floor(elapsed / total));
      const double ts = elapsed - static_cast<double>(loop) * total;
      scenario.truth(ts, truth);
      if (truth.phase != last_phase || loop != last_loop) {
        phase_msg.data = scenario.phases()[truth.phase].name;
        phase_pub.publish(phase_msg);
        ROS_INFO("surgnav_sim_tracker: t = %.2f s: phase '%s'", ts, phase_msg.data.c_str());
        last_phase = truth.phase;
        last_loop = loop;
      }
      const ros::Time stamp = ros::Time::now();

      for (auto& out : bodies) {
        const RigidPose& T_true = truth.pose(out->body);
        out->truth_msg.header.stamp = stamp;
        out->truth_msg.pose = ros_conv::toPoseMsg(T_true.R, T_true.t);
        out->truth_pub.publish(out->truth_msg);
        if (!truth.isVisible(out->body)) {
          // What the driver sends for a tool it cannot see.
          if (out->array) {
            out->array->msg.poses[out->config.index] = nanPose();
          } else if (lost_report == "nan" && out->config.message_type == TrackerMessageType::PoseStamped) {
            out->pose_msg.header.stamp = stamp;
            out->pose_msg.pose = nanPose();
            out->pub.publish(out->pose_msg);
          } else if (lost_report == "stamp_zero" && out->config.message_type == TrackerMessageType::PoseStamped) {
            out->pose_msg.header.stamp = ros::Time(0);
            out->pub.publish(out->pose_msg);
          }
          continue;
        }

        RigidPose T = T_true;
        Mat6 cov_message = out->message_cov;
        if (out->markers) {
          if (noise) T = out->markers->measure(T_true, rng);
          const BodyErrorModel model =
              out->isotropic_markers
                  ? out->marker_model
                  : markerBodyErrorModel(out->config.error_model.markers, out->config.error_model.marker_covariances,
                                         T.R, out->config.error_model.fit);
          if (out->config.message_type == TrackerMessageType::PoseWithCovarianceStamped) {
            cov_message = toMessageCovariance(T.R, model.covariance);
          }
        } else if (noise) {
          Vec6 z;
          for (int i = 0; i < 6; ++i) z(i) = normal(rng);
          const Vec6 m = out->message_cov_sqrt * z;  // [dt; dtheta], tracker frame: T_true = (t + dt, Exp(dth) R)
          T.t = T_true.t - m.head<3>();
          T.R = expSO3(-m.tail<3>()) * T_true.R;
        }
        const double s = out->config.unit_scale;
        const Vec3 t_msg = T.t / s;
        switch (out->config.message_type) {
          case TrackerMessageType::PoseStamped:
            out->pose_msg.header.stamp = stamp;
            out->pose_msg.pose = ros_conv::toPoseMsg(T.R, t_msg);
            out->pub.publish(out->pose_msg);
            break;
          case TrackerMessageType::TransformStamped:
            out->transform_msg.header.stamp = stamp;
            out->transform_msg.transform = ros_conv::toTransformMsg(T.R, t_msg);
            out->pub.publish(out->transform_msg);
            break;
          case TrackerMessageType::PoseWithCovarianceStamped: {
            out->pwc_msg.header.stamp = stamp;
            out->pwc_msg.pose.pose = ros_conv::toPoseMsg(T.R, t_msg);
            // In message units: the translation blocks scale by 1/s (the node multiplies back by s).
            for (int i = 0; i < 6; ++i) {
              for (int j = 0; j < 6; ++j) {
                const double f = (i < 3 ? 1.0 / s : 1.0) * (j < 3 ? 1.0 / s : 1.0);
                out->pwc_msg.pose.covariance[6 * i + j] = f * cov_message(i, j);
              }
            }
            out->pub.publish(out->pwc_msg);
            break;
          }
          case TrackerMessageType::PoseArray:
            out->array->msg.poses[out->config.index] = ros_conv::toPoseMsg(T.R, t_msg);
            break;
        }
      }
      for (auto& [topic, a] : arrays) {
        a->msg.header.stamp = stamp;
        a->pub.publish(a->msg);
      }
      tip_ct_msg.header.stamp = stamp;
      tip_ct_msg.point.x = truth.tip_ct.x();
      tip_ct_msg.point.y = truth.tip_ct.y();
      tip_ct_msg.point.z = truth.tip_ct.z();
      tip_ct_pub.publish(tip_ct_msg);
      if (robot) robot->publish(stamp, elapsed, truth.pose(SimBody::PatientRef));
    }

    if (ros::ok()) {
      phase_msg.data = "done";
      phase_pub.publish(phase_msg);
      ROS_INFO("surgnav_sim_tracker: duration %.1f s reached: done", duration);
      ros::WallDuration(0.5).sleep();  // let the latched "done" reach the subscribers
    }
    return 0;
  } catch (const std::exception& e) {
    ROS_FATAL("surgnav_sim_tracker: %s", e.what());
    return 1;
  }
}
