// surgnav_sim_tracker: a simulated optical tracker for the default scene, and the robot-held ultrasound probe of the
// robot scene (ROS node).
//
// Publishes, at ~rate Hz, every tracked body of the scene that the scripted scenario knows (patient_ref, pointer,
// us_probe, patient_ref2; include/surgnav/sim/sim_scenario.h has the timeline) on the body's topic from the scene,
// in the body's message type (PoseStamped / TransformStamped / PoseWithCovarianceStamped), header.frame_id = the body's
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
//   trace_duration (s, default 53.5; the scenario then lasts 46.5 s + trace_duration, plus 2 x (1.5 s +
//       landmark_rest_duration) with landmark rests),
//   lost_report ("none": an occluded body publishes nothing (default); "nan": a NaN pose, as polaris-style drivers
//       do; "stamp_zero": the last pose with header.stamp 0, as the cisst/CRTK bridges do),
//   robot (bool, default true): simulate the arm when the scene has the kinematic chain 'arm' (below),
//   landmark_rest_duration (s, default 0 = none): the pointer rests this long on the landmark before and after the
//       trace (phases "landmark 0", "landmark 1"), landmark ([x, y, z], m, patient_ref before any bump; default
//       the scenario's, inside the fiducials),
//   bump/time (s since the start, not looped; default -1 = no bump), bump/duration (s, default 0.05),
//   bump/translation (m, default 0), bump/direction ([x, y, z], patient_ref, default [0, 1, 0]), bump/rotation
//       (rad, default 0), bump/axis ([x, y, z], patient_ref, default [1, 0, 0]): the scripted bump of patient_ref
//       relative to the patient (sim_scenario.h); the reference stays displaced afterwards.
// Bodies of message_type PoseArray share one array per topic (each at its index; NaN where a body is occluded).
// Topics (private namespace ~ = /<node name>/):
//   ~ground_truth/<frame> (PoseStamped, per sample, also while occluded): true pose of patient_ref, pointer,
//       us_probe, patient_ref2 in the tracker frame, same stamp as the measurement;
//   ~ground_truth/pointer_tip_in_ct (PointStamped, frame ct, per sample): true tip in CT;
//   ~ground_truth/ct (PoseStamped, latched, frame patient_ref): the true registration T_patient_ref_ct (a bump
//       changes it: republished below);
//   ~ground_truth/pointer_tip (PoseStamped, latched, frame pointer): the true tip offset (0, 0, -0.16);
//   ~ground_truth/fiducials_ct, ~ground_truth/fiducials_ref (PoseArray, latched, frames ct / patient_ref):
//       the fiducials in order (index k = "fiducial k"), positions only (orientation identity);
//   ~phase (std_msgs/String, latched, on change): "waiting" (start_delay), "start", "pivot", "transfer",
//       "fiducial <k>" (k 0-based), "landmark <k>", "trace", then "done" when a finite duration ends;
//   ~ground_truth/landmark_ct (PointStamped, latched, frame ct): the landmark of the verification rests;
//   ~ground_truth/patient_ref2_in_patient_ref (PoseStamped, frame patient_ref, per sample; when the scene has
//       patient_ref2): the true relation the consistency check tests;
//   ~ground_truth/bump (PoseStamped, latched, frame patient_ref; with a bump): published once, stamped with the
//       first sample at or after bump/time: the whole displacement B = T_patient_ref_before_bumped (the bumped
//       reference in its place before the bump); ~ground_truth/ct is then republished (B^-1 T_patient_ref_ct)
//       when the displacement is complete.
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
// ([x, y, z, qx, qy, qz, qw]), ~occlusion_schedule (strings "frame start end", scenario time, s), ~landmark_ct
// ([x, y, z], m), and with a bump ~bump/displacement ([x, y, z, qx, qy, qz, qw], B) and ~bump/relation_change
// ([dx, dy, dz, drx, dry, drz]: the change of T_patient_ref_patient_ref2 in the check's convention, consistency.h,
// m and rad).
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
#include "sim_tracker/body_output.h"
#include "sim_tracker/consistency_truth_output.h"
#include "sim_tracker/robot_output.h"

using namespace surgnav;
using namespace surgnav::sim;
using namespace surgnav::sim_tracker;

namespace {

template <typename T>
T param(ros::NodeHandle& nh, const std::string& name, const T& def) {
  T v;
  nh.param<T>(name, v, def);
  return v;
}

/// A 3-vector parameter ([x, y, z]); InvalidInputError naming it when it has another length.
Vec3 param3(ros::NodeHandle& nh, const std::string& name, const Vec3& def) {
  std::vector<double> v;
  if (!nh.getParam(name, v)) return def;
  if (v.size() != 3) {
    throw InvalidInputError("~" + name + " must be [x, y, z], got " + std::to_string(v.size()) + " values");
  }
  return Vec3(v[0], v[1], v[2]);
}

/// The scenario's settings from the private parameters (the header comment lists them).
SimScenarioConfig scenarioConfig(ros::NodeHandle& pnh, unsigned seed) {
  SimScenarioConfig c;
  c.seed = seed;
  c.hold_breath_during_pivot = param<bool>(pnh, "hold_breath_during_pivot", c.hold_breath_during_pivot);
  c.breathing_amplitude = param<double>(pnh, "breathing_amplitude", c.breathing_amplitude);
  c.trace_duration = param<double>(pnh, "trace_duration", c.trace_duration);
  if (!param<bool>(pnh, "occlusions", true)) c.occlusion_count = {{0, 0, 0, 0}};
  c.landmark_rest_duration = param<double>(pnh, "landmark_rest_duration", c.landmark_rest_duration);
  c.landmark_ref = param3(pnh, "landmark", c.landmark_ref);
  c.bump_time = param<double>(pnh, "bump/time", c.bump_time);
  c.bump_duration = param<double>(pnh, "bump/duration", c.bump_duration);
  c.bump_translation = param<double>(pnh, "bump/translation", c.bump_translation);
  c.bump_direction = param3(pnh, "bump/direction", c.bump_direction);
  c.bump_rotation = param<double>(pnh, "bump/rotation", c.bump_rotation);
  c.bump_axis = param3(pnh, "bump/axis", c.bump_axis);
  return c;
}

/// The node's own settings (the header comment lists them).
struct NodeSettings {
  double rate = 60.0;
  int seed = 1;
  std::string scene_path;
  double duration = 0.0;
  double start_delay = 0.0;
  bool noise = true;
  std::string lost_report = "none";
};

NodeSettings nodeSettings(ros::NodeHandle& pnh) {
  NodeSettings s;
  s.rate = param<double>(pnh, "rate", s.rate);
  s.seed = param<int>(pnh, "seed", s.seed);
  s.scene_path = param<std::string>(pnh, "scene", "");
  s.duration = param<double>(pnh, "duration", s.duration);
  s.start_delay = param<double>(pnh, "start_delay", s.start_delay);
  s.noise = param<bool>(pnh, "noise", s.noise);
  s.lost_report = param<std::string>(pnh, "lost_report", s.lost_report);
  if (!(s.rate > 0.0 && s.rate <= 1000.0)) throw InvalidInputError("~rate must be in (0, 1000] Hz");
  if (!(s.duration >= 0.0) || !std::isfinite(s.duration)) throw InvalidInputError("~duration must be >= 0 s");
  if (!(s.start_delay >= 0.0) || !std::isfinite(s.start_delay)) {
    throw InvalidInputError("~start_delay must be >= 0 s");
  }
  if (s.scene_path.empty()) {
    throw InvalidInputError("~scene is not set (launch/sim.launch passes $(find surgnav)/config/default_scene.yaml)");
  }
  if (s.lost_report != "none" && s.lost_report != "nan" && s.lost_report != "stamp_zero") {
    throw InvalidInputError("~lost_report must be none, nan or stamp_zero, got '" + s.lost_report + "'");
  }
  return s;
}

/// The simulated arm when the scene has the kinematic chain 'arm' and ~robot is true; null otherwise.
std::unique_ptr<RobotOutput> makeRobotOutput(ros::NodeHandle& nh, ros::NodeHandle& pnh, const SceneConfig& scene,
                                             const NodeSettings& s) {
  std::unique_ptr<RobotOutput> robot;
  const bool simulate_robot = param<bool>(pnh, "robot", true);
  for (const KinematicChainConfig& chain : scene.kinematic_chains) {
    if (chain.name == kSimArmChainName && simulate_robot) {
      robot = std::make_unique<RobotOutput>(nh, pnh, scene, chain, static_cast<unsigned>(s.seed), s.noise);
    } else if (chain.name == kSimArmChainName) {
      ROS_INFO("surgnav_sim_tracker: ~robot is false: kinematic chain '%s' not simulated", chain.name.c_str());
    } else {
      ROS_WARN("surgnav_sim_tracker: the scenario does not script kinematic chain '%s' (topic %s): not simulated",
               chain.name.c_str(), chain.joint_states_topic.c_str());
    }
  }
  return robot;
}

/// The scenario's timeline, fiducials, registration and occlusion schedule as parameters for scripts.
void setScenarioParams(ros::NodeHandle& pnh, const SimScenario& scenario) {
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
  pnh.setParam("T_patient_ref_ct", poseVector(scenario.T_patient_ref_ct()));
  std::vector<std::string> occ;
  for (const SimOcclusion& o : scenario.occlusions()) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "%s %.3f %.3f", frameName(o.body), o.start, o.end);
    occ.emplace_back(buf);
    ROS_INFO("surgnav_sim_tracker: occlusion of %s in [%.3f, %.3f) s", frameName(o.body), o.start, o.end);
  }
  pnh.setParam("occlusion_schedule", occ);
}

/// The ground truth that does not change, latched: the registration (ct, republished after a bump by
/// ConsistencyTruthOutput), the tip offset, the fiducials.
struct LatchedTruthOutput {
  explicit LatchedTruthOutput(ros::NodeHandle& pnh)
      : ct(pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/ct", 1, true)),
        tip(pnh.advertise<geometry_msgs::PoseStamped>("ground_truth/pointer_tip", 1, true)),
        fiducials_ct(pnh.advertise<geometry_msgs::PoseArray>("ground_truth/fiducials_ct", 1, true)),
        fiducials_ref(pnh.advertise<geometry_msgs::PoseArray>("ground_truth/fiducials_ref", 1, true)) {}

  void publish(const SimScenario& scenario, const ros::Time& now) {
    geometry_msgs::PoseStamped ct_msg;
    ct_msg.header.stamp = now;
    ct_msg.header.frame_id = "patient_ref";
    ct_msg.pose = ros_conv::toPoseMsg(scenario.T_patient_ref_ct().R, scenario.T_patient_ref_ct().t);
    ct.publish(ct_msg);
    geometry_msgs::PoseStamped tip_msg;
    tip_msg.header.stamp = now;
    tip_msg.header.frame_id = "pointer";
    tip_msg.pose = ros_conv::toPoseMsg(Mat3::Identity(), kPointerTipOffset);
    tip.publish(tip_msg);
    geometry_msgs::PoseArray fct, fref;
    fct.header.stamp = fref.header.stamp = now;
    fct.header.frame_id = "ct";
    fref.header.frame_id = "patient_ref";
    for (std::size_t k = 0; k < scenario.fiducialsCt().size(); ++k) {
      fct.poses.push_back(ros_conv::toPoseMsg(Mat3::Identity(), scenario.fiducialsCt()[k]));
      fref.poses.push_back(ros_conv::toPoseMsg(Mat3::Identity(), scenario.fiducialsRef()[k]));
    }
    fiducials_ct.publish(fct);
    fiducials_ref.publish(fref);
  }

  ros::Publisher ct, tip, fiducials_ct, fiducials_ref;
};

/// Waits start_delay s of wall time and, under use_sim_time, for the first /clock message (so that no sample is
/// stamped 0). False when ROS shut down meanwhile.
bool waitForStart(double start_delay) {
  if (start_delay > 0.0) ros::WallDuration(start_delay).sleep();
  while (ros::ok() && !ros::Time::isValid()) ros::WallDuration(0.01).sleep();
  if (!ros::ok()) return false;
  while (ros::ok() && ros::Time::now().isZero()) ros::WallDuration(0.01).sleep();
  return ros::ok();
}

/// Pacing by absolute wall-time deadlines (no drift); after a stall of more than 0.2 s the pacing restarts.
class Pacer {
 public:
  explicit Pacer(double period) : period_(period), t0_(ros::WallTime::now()) {}

  /// Sleeps until sample k is due.
  void wait(long k) {
    const ros::WallTime deadline = t0_ + ros::WallDuration(static_cast<double>(k - k0_) * period_);
    const ros::WallTime now = ros::WallTime::now();
    if (deadline > now) {
      (deadline - now).sleep();
    } else if ((now - deadline).toSec() > 0.2) {
      ROS_WARN_THROTTLE(5.0, "surgnav_sim_tracker: %.3f s behind schedule, restarting the pacing",
                        (now - deadline).toSec());
      t0_ = now;
      k0_ = k;
    }
  }

 private:
  double period_;
  ros::WallTime t0_;
  long k0_ = 0;  // sample index at t0_
};

/// The noise of the tracker's measurements (one stream for every body, from the seed).
struct MeasurementNoise {
  explicit MeasurementNoise(int seed) {
    std::seed_seq seq{static_cast<unsigned>(seed), 0x5eedu};
    rng.seed(seq);
  }
  std::mt19937 rng;
  std::normal_distribution<double> normal{0.0, 1.0};
};

/// What the tracker sends for a body it cannot see (lost_report): nothing, a NaN pose or the last pose stamped 0;
/// PoseArray bodies get NaN at their index.
void publishLost(BodyOutput& out, const ros::Time& stamp, const std::string& lost_report) {
  if (out.array) {
    out.array->msg.poses[out.config.index] = nanPose();
  } else if (lost_report == "nan" && out.config.message_type == TrackerMessageType::PoseStamped) {
    out.pose_msg.header.stamp = stamp;
    out.pose_msg.pose = nanPose();
    out.pub.publish(out.pose_msg);
  } else if (lost_report == "stamp_zero" && out.config.message_type == TrackerMessageType::PoseStamped) {
    out.pose_msg.header.stamp = ros::Time(0);
    out.pub.publish(out.pose_msg);
  }
}

/// One sample of a body: its ground truth, then the measurement (noisy when `noise`) in the body's message type,
/// or what the driver sends while it is occluded. PoseArray bodies only fill their entry (published per topic).
void publishBody(BodyOutput& out, const SimTruth& truth, const ros::Time& stamp, const NodeSettings& s,
                 MeasurementNoise& noise) {
  const RigidPose& T_true = truth.pose(out.body);
  out.truth_msg.header.stamp = stamp;
  out.truth_msg.pose = ros_conv::toPoseMsg(T_true.R, T_true.t);
  out.truth_pub.publish(out.truth_msg);
  if (!truth.isVisible(out.body)) {
    publishLost(out, stamp, s.lost_report);
    return;
  }

  RigidPose T = T_true;
  Mat6 cov_message = out.message_cov;
  if (out.markers) {
    if (s.noise) T = out.markers->measure(T_true, noise.rng);
    const BodyErrorModel model =
        out.isotropic_markers ? out.marker_model
                              : markerBodyErrorModel(out.config.error_model.markers,
                                                     out.config.error_model.marker_covariances, T.R,
                                                     out.config.error_model.fit);
    if (out.config.message_type == TrackerMessageType::PoseWithCovarianceStamped) {
      cov_message = toMessageCovariance(T.R, model.covariance);
    }
  } else if (s.noise) {
    Vec6 z;
    for (int i = 0; i < 6; ++i) z(i) = noise.normal(noise.rng);
    const Vec6 m = out.message_cov_sqrt * z;  // [dt; dtheta], tracker frame: T_true = (t + dt, Exp(dth) R)
    T.t = T_true.t - m.head<3>();
    T.R = expSO3(-m.tail<3>()) * T_true.R;
  }
  const double scale = out.config.unit_scale;
  const Vec3 t_msg = T.t / scale;
  switch (out.config.message_type) {
    case TrackerMessageType::PoseStamped:
      out.pose_msg.header.stamp = stamp;
      out.pose_msg.pose = ros_conv::toPoseMsg(T.R, t_msg);
      out.pub.publish(out.pose_msg);
      break;
    case TrackerMessageType::TransformStamped:
      out.transform_msg.header.stamp = stamp;
      out.transform_msg.transform = ros_conv::toTransformMsg(T.R, t_msg);
      out.pub.publish(out.transform_msg);
      break;
    case TrackerMessageType::PoseWithCovarianceStamped: {
      out.pwc_msg.header.stamp = stamp;
      out.pwc_msg.pose.pose = ros_conv::toPoseMsg(T.R, t_msg);
      // In message units: the translation blocks scale by 1/s (the node multiplies back by s).
      for (int i = 0; i < 6; ++i) {
        for (int j = 0; j < 6; ++j) {
          const double f = (i < 3 ? 1.0 / scale : 1.0) * (j < 3 ? 1.0 / scale : 1.0);
          out.pwc_msg.pose.covariance[6 * i + j] = f * cov_message(i, j);
        }
      }
      out.pub.publish(out.pwc_msg);
      break;
    }
    case TrackerMessageType::PoseArray:
      out.array->msg.poses[out.config.index] = ros_conv::toPoseMsg(T.R, t_msg);
      break;
  }
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "surgnav_sim_tracker");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    const NodeSettings settings = nodeSettings(pnh);
    const SimScenario scenario(scenarioConfig(pnh, static_cast<unsigned>(settings.seed)));
    const SceneConfig scene = loadSceneConfigFile(settings.scene_path);
    std::map<std::string, std::unique_ptr<ArrayOutput>> arrays;
    std::vector<std::unique_ptr<BodyOutput>> bodies = makeBodyOutputs(nh, pnh, scene, settings.noise, arrays);
    std::unique_ptr<RobotOutput> robot = makeRobotOutput(nh, pnh, scene, settings);
    if (bodies.empty() && !robot) {
      throw InvalidInputError("scene '" + settings.scene_path + "' has no body or robot the scenario scripts");
    }
    const bool with_ref2 = std::any_of(bodies.begin(), bodies.end(), [](const std::unique_ptr<BodyOutput>& b) {
      return b->body == SimBody::PatientRef2;
    });
    ConsistencyTruthOutput consistency_truth(pnh, scenario, with_ref2);
    LatchedTruthOutput latched(pnh);
    ros::Publisher phase_pub = pnh.advertise<std_msgs::String>("phase", 1, true);
    ros::Publisher tip_ct_pub = pnh.advertise<geometry_msgs::PointStamped>("ground_truth/pointer_tip_in_ct", 100);
    std_msgs::String phase_msg;
    phase_msg.data = "waiting";
    phase_pub.publish(phase_msg);
    setScenarioParams(pnh, scenario);

    if (!waitForStart(settings.start_delay)) return 0;
    const ros::Time start = ros::Time::now();
    latched.publish(scenario, start);
    consistency_truth.publishStatic(start);

    MeasurementNoise noise(settings.seed);
    geometry_msgs::PointStamped tip_ct_msg;
    tip_ct_msg.header.frame_id = "ct";
    SimTruth truth;
    const double period = 1.0 / settings.rate;
    const double total = scenario.totalDuration();
    ROS_INFO("surgnav_sim_tracker: %zu bodies at %.1f Hz, seed %d, scenario %.1f s, %s", bodies.size(),
             settings.rate, settings.seed, total,
             settings.duration > 0.0 ? ("duration " + std::to_string(settings.duration) + " s").c_str() : "looping");

    int last_phase = -1;
    long last_loop = -1;
    Pacer pacer(period);
    for (long k = 0; ros::ok(); ++k) {
      const double elapsed = static_cast<double>(k) * period;  // scenario time since the start, s
      if (settings.duration > 0.0 && elapsed >= settings.duration) break;
      pacer.wait(k);
      const long loop = static_cast<long>(std::floor(elapsed / total));
      const double ts = elapsed - static_cast<double>(loop) * total;
      scenario.truth(ts, elapsed, truth);
      if (truth.phase != last_phase || loop != last_loop) {
        phase_msg.data = scenario.phases()[truth.phase].name;
        phase_pub.publish(phase_msg);
        ROS_INFO("surgnav_sim_tracker: t = %.2f s: phase '%s'", ts, phase_msg.data.c_str());
        last_phase = truth.phase;
        last_loop = loop;
      }
      const ros::Time stamp = ros::Time::now();
      for (auto& out : bodies) publishBody(*out, truth, stamp, settings, noise);
      for (auto& [topic, a] : arrays) {
        a->msg.header.stamp = stamp;
        a->pub.publish(a->msg);
      }
      tip_ct_msg.header.stamp = stamp;
      tip_ct_msg.point.x = truth.tip_ct.x();
      tip_ct_msg.point.y = truth.tip_ct.y();
      tip_ct_msg.point.z = truth.tip_ct.z();
      tip_ct_pub.publish(tip_ct_msg);
      consistency_truth.publish(stamp, elapsed, truth, latched.ct);
      if (robot) robot->publish(stamp, elapsed, truth.pose(SimBody::PatientRef));
    }

    if (ros::ok()) {
      phase_msg.data = "done";
      phase_pub.publish(phase_msg);
      ROS_INFO("surgnav_sim_tracker: duration %.1f s reached: done", settings.duration);
      ros::WallDuration(0.5).sleep();  // let the latched "done" reach the subscribers
    }
    return 0;
  } catch (const std::exception& e) {
    ROS_FATAL("surgnav_sim_tracker: %s", e.what());
    return 1;
  }
}
