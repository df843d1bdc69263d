#include "surgnav/core/kinematic_edges.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/motion.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/yaml_reader.h"

namespace surgnav {

namespace {

JointErrorModel parseJointError(const YamlReader& in, const YAML::Node& n, const std::string& entry) {
  in.checkKeys(n, entry, {"sigma_position", "sigma_origin", "bound_position", "bound_origin"});
  JointErrorModel e;
  e.sigma_position = in.number(n, "sigma_position", entry, 0.0);
  if (e.sigma_position < 0.0) in.fail(entry, "'sigma_position' must be >= 0", n["sigma_position"]);
  if (YamlReader::has(n, "sigma_origin")) {
    const auto l = in.numbers(n["sigma_origin"], "'sigma_origin' [dx dy dz drx dry drz]", entry, 6);
    for (int i = 0; i < 6; ++i) {
      if (l[i] < 0.0) in.fail(entry, "'sigma_origin'[" + std::to_string(i) + "] must be >= 0", n["sigma_origin"]);
      e.sigma_origin(i) = l[i];
    }
  }
  if (YamlReader::has(n, "bound_position")) e.bound_position = in.number(n, "bound_position", entry, 0.0);
  if (YamlReader::has(n, "bound_origin")) {
    const auto l = in.numbers(n["bound_origin"], "'bound_origin'", entry, 6);
    e.bound_origin = Vec6(Eigen::Map<const Vec6>(l.data()));
  }
  return e;
}

}  // namespace

KinematicChainConfig parseKinematicChain(const YamlReader& in, const YAML::Node& n, std::size_t index,
                                         const std::string& base_dir, const UrdfParamReader& reader,
                                         double bound_sigmas) {
  std::string entry = "kinematic chain #" + std::to_string(index + 1);
  if (!n.IsMap()) in.fail(entry, "must be a map", n);
  KinematicChainConfig c;
  c.name = in.string(n, "name", entry, true);
  entry = "kinematic chain '" + c.name + "'";
  in.checkKeys(n, entry,
               {"name", "parent", "urdf_file", "urdf_param", "root_link", "tip_link", "joint_states_topic", "max_age",
                "limit_tolerance", "device", "joint_errors", "translation", "quaternion", "rpy", "covariance", "sigmas", "bounds", "placeholder"},
               {"name", "parent", "root_link", "tip_link", "joint_states_topic"});
  c.parent = in.string(n, "parent", entry, true);
  c.root_link = in.string(n, "root_link", entry, true);
  c.tip_link = in.string(n, "tip_link", entry, true);
  c.joint_states_topic = in.string(n, "joint_states_topic", entry, true);
  c.device = in.string(n, "device", entry, false, c.name);
  c.max_age = in.number(n, "max_age", entry, c.max_age);
  if (!(c.max_age > 0.0)) in.fail(entry, "max_age must be > 0 s", n["max_age"]);
  c.limit_tolerance = in.number(n, "limit_tolerance", entry, c.limit_tolerance);
  if (!(c.limit_tolerance >= 0.0) || !std::isfinite(c.limit_tolerance)) {
    in.fail(entry, "limit_tolerance must be finite and >= 0 (rad or m)", n["limit_tolerance"]);
  }
  const bool file = YamlReader::has(n, "urdf_file"), param = YamlReader::has(n, "urdf_param");
  if (file == param) in.fail(entry, "give exactly one of 'urdf_file' or 'urdf_param'", n);
  // The chain: loaded now, so its links are frames the scene can name (watches, static edges).
  try {
    if (file) {
      c.urdf_file = resolveConfigPath(in.string(n, "urdf_file", entry, true), base_dir);
      c.chain = std::make_shared<KinematicChain>(KinematicChain::fromUrdfFile(c.urdf_file, c.root_link, c.tip_link));
    } else {
      c.urdf_param = in.string(n, "urdf_param", entry, true);
      if (!reader) in.fail(entry, "urdf_param '" + c.urdf_param + "' cannot be read here (no ROS parameter server)");
      c.chain = std::make_shared<KinematicChain>(
          KinematicChain::fromUrdfString(reader(c.urdf_param), c.root_link, c.tip_link));
    }
  } catch (const ConfigError& e) {
    in.fail(entry, e.what(), n);
  }
  KinematicChain chain = *c.chain;
  chain.setBoundSigmas(bound_sigmas);
  const YAML::Node errors = n["joint_errors"];
  if (errors.IsDefined() && !errors.IsNull()) {
    if (!errors.IsMap()) in.fail(entry, "'joint_errors' must be a map {joint: {sigma_position, sigma_origin}}", errors);
    for (const auto& kv : errors) {
      const std::string joint = kv.first.Scalar();
      const JointErrorModel e = parseJointError(in, kv.second, entry + ": joint_errors '" + joint + "'");
      try {
        chain.setJointError(joint, e);
      } catch (const ConfigError& ex) {
        in.fail(entry, ex.what(), kv.first);
      }
      c.joint_errors[joint] = e;
    }
  }
  c.chain = std::make_shared<const KinematicChain>(std::move(chain));
  // The attachment parent -> root_link: a static edge of the scene.
  c.attachment = in.edge(n, entry, c.parent, c.root_link, bound_sigmas);
  return c;
}

// ---------------------------------------------------------------------------------------------------------------

KinematicChainEdges::KinematicChainEdges(const KinematicChainConfig& config, const BufferRules& rules)
    : config_(config), buffer_(rules) {
  if (!config_.chain) throw InvalidInputError("kinematic chain '" + config_.name + "': no chain loaded");
}

void KinematicChainEdges::attach(FrameGraph& graph) {
  const auto& joints = config_.chain->joints();
  for (std::size_t i = 0; i < joints.size(); ++i) {
    graph.setJoint(joints[i].parent_link, joints[i].child_link, shared_from_this(), i);
  }
}

bool KinematicChainEdges::movable(std::size_t index) const { return config_.chain->joints()[index].movable(); }

JointStateOutcome KinematicChainEdges::reject(const std::string& why, std::string* problem) {
  rejected_.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  last_problem_ = why;
  if (problem) *problem = why;
  return JointStateOutcome::Rejected;
}

JointStateOutcome KinematicChainEdges::insert(FrameGraph& graph, Stamp stamp, const std::vector<std::string>& names,
                                              const std::vector<double>& positions, std::string* problem,
                                              double time_sigma) {
  received_.fetch_add(1, std::memory_order_relaxed);
  const std::string what = "joint state of chain '" + config_.name + "'";
  if (!stamp.valid() || stamp <= Stamp()) return reject(what + ": stamp " + toString(stamp) + " (a reading needs a time)", problem);
  Reading r;
  r.stamp = stamp;
  try {
    checkJointSample(names, positions);
  } catch (const InvalidInputError& e) {
    return reject(what + ": " + e.what(), problem);
  }
  try {
    const Eigen::VectorXd q = config_.chain->positionsFromSample(names, positions);
    r.q.assign(q.data(), q.data() + q.size());
    const std::string violation = limitViolation(r.q);
    if (!violation.empty()) {
      // Invalid like a lost reading, but said as what it is: the chain is OUT_OF_LIMITS at this stamp.
      r.out_of_limits = true;
      lost_.fetch_add(1, std::memory_order_relaxed);
      std::lock_guard<std::mutex> lock(mutex_);
      last_problem_ = last_out_of_limits_ = what + ": " + violation;
      if (problem) *problem = last_problem_;
    } else {
      r.valid = true;
      if (time_sigma > 0.0) r.time_variance = motionVariance(r, time_sigma);
    }
  } catch (const InvalidInputError& e) {
    // A joint absent or NaN: the chain is MISSING from this stamp until a complete reading.
    lost_.fetch_add(1, std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(mutex_);
    last_problem_ = what + ": " + e.what();
    if (problem) *problem = last_problem_;
  }
  if (graph.admitStamp(stamp) == InsertResult::RejectedFuture) {
    return reject(what + ": stamp " + toString(stamp) + " is more than future_tolerance ahead of the clock", problem);
  }
  if (buffer_.insert(r) == InsertResult::DroppedOutOfOrder) {
    return reject(what + ": stamp " + toString(stamp) + " is older than the newest reading", problem);
  }
  graph.bumpVersion();
  if (!r.valid) return JointStateOutcome::Lost;
  accepted_.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  if (first_stamp_.isZero()) first_stamp_ = stamp;
  last_stamp_ = stamp;
  return JointStateOutcome::Accepted;
}

std::vector<double> KinematicChainEdges::motionVariance(const Reading& r, double time_sigma) const {
  // The newest valid readings within the velocity window, then this one (motion.h's rule, per joint).
  Reading recent[kVelocitySamples];
  const std::size_t n = buffer_.tail(kVelocitySamples - 1, recent);
  std::size_t first = n;
  while (first > 0 && recent[first - 1].valid && r.stamp - recent[first - 1].stamp <= kVelocityWindow) --first;
  const KinematicChain& chain = *config_.chain;
  std::vector<double> out(r.q.size(), 0.0);
  const std::size_t m = n - first + 1;
  for (std::size_t k = 0; k < r.q.size(); ++k) {
    double qdot = 0.0, var_qdot = kAngularSpeedPrior * kAngularSpeedPrior;
    if (m >= 2) {
      double t_mean = 0.0, q_mean = 0.0;
      for (std::size_t i = first; i < n; ++i) {
        t_mean += recent[i].stamp - r.stamp;
        q_mean += recent[i].q[k];
      }
      q_mean = (q_mean + r.q[k]) / static_cast<double>(m);
      t_mean /= static_cast<double>(m);
      double s_tt = t_mean * t_mean, s_tq = -t_mean * (r.q[k] - q_mean);
      for (std::size_t i = first; i < n; ++i) {
        const double d = (recent[i].stamp - r.stamp) - t_mean;
        s_tt += d * d;
        s_tq += d * (recent[i].q[k] - q_mean);
      }
      if (s_tt > 0.0) {
        qdot = s_tq / s_tt;
        const double sigma = chain.joints()[chain.movableJointIndex(k)].error.sigma_position;
        var_qdot = sigma * sigma / s_tt;
      }
    }
    out[k] = time_sigma * time_sigma * (qdot * qdot + var_qdot);
  }
  return out;
}

std::string KinematicChainEdges::limitViolation(const std::vector<double>& q) const {
  const KinematicChain& chain = *config_.chain;
  for (std::size_t i = 0; i < chain.joints().size(); ++i) {
    const int k = chain.positionIndex(i);
    if (k < 0) continue;
    const JointLimits& l = chain.joints()[i].limits;
    const double v = q[k];
    if (v < l.lower - config_.limit_tolerance || v > l.upper + config_.limit_tolerance) {
      std::ostringstream s;
      s.precision(6);
      s << "joint '" << chain.joints()[i].name << "' at " << v << " is outside its URDF limits [" << l.lower << ", "
        << l.upper << "] by more than limit_tolerance " << config_.limit_tolerance
        << " (degrees sent as radians? a wrong joint order?)";
      return s.str();
    }
  }
  return "";
}

BufferStatus KinematicChainEdges::evaluateJoint(std::size_t index, Stamp time, bool latest, Stamp now,
                                                UncertainTransform& T, BufferFailure& fail) const {
  const KinematicChain& chain = *config_.chain;
  const int k = chain.positionIndex(index);
  if (k < 0) {  // a fixed joint: no reading needed
    fail = BufferFailure();
    T = chain.jointEdge(index, 0.0);
    return BufferStatus::Ok;
  }
  const bool continuous = chain.joints()[index].type == JointType::kContinuous;
  const BufferStatus st = buffer_.evaluateAt(time, latest, now, fail, [&](const Reading& r0, const Reading& r1, double w) {
    double dq = r1.q[k] - r0.q[k];
    if (continuous) dq = std::remainder(dq, 2.0 * M_PI);  // the shorter way round
    const double extra = r0.time_variance.empty() || r1.time_variance.empty()
                             ? 0.0
                             : (1.0 - w) * r0.time_variance[k] + w * r1.time_variance[k];
    T = chain.jointEdge(index, r0.q[k] + w * dq, extra);
  });
  Reading lost;
  if (st == BufferStatus::Missing && buffer_.sampleAt(fail.lost_at, lost) && lost.out_of_limits) {
    return fail.status = BufferStatus::OutOfLimits;
  }
  return st;
}

std::string KinematicChainEdges::outOfLimitsReason() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_out_of_limits_;
}

ChainHealth KinematicChainEdges::health(Stamp now) const {
  ChainHealth h;
  BufferFailure fail;
  h.status = buffer_.state(now, fail);
  Stamp newest;
  if (buffer_.newestStamp(newest)) h.age = now - newest;
  h.name = config_.name;
  h.topic = config_.joint_states_topic;
  h.received = received_.load();
  h.accepted = accepted_.load();
  h.lost = lost_.load();
  h.rejected = rejected_.load();
  std::lock_guard<std::mutex> lock(mutex_);
  h.last_problem = last_problem_;
  if (h.accepted >= 2 && last_stamp_ > first_stamp_) h.rate = static_cast<double>(h.accepted - 1) / (last_stamp_ - first_stamp_);
  return h;
}

bool KinematicChainEdges::newestLinkTransforms(std::vector<std::pair<const ChainJoint*, RigidPose>>& out,
                                               Stamp& stamp) const {
  Reading r;
  if (!buffer_.newest(r) || !r.valid) return false;
  stamp = r.stamp;
  out.clear();
  const KinematicChain& chain = *config_.chain;
  for (std::size_t i = 0; i < chain.joints().size(); ++i) {
    const int k = chain.positionIndex(i);
    const UncertainTransform T = chain.jointEdge(i, k < 0 ? 0.0 : r.q[k]);
    out.emplace_back(&chain.joints()[i], RigidPose{T.rotation(), T.translation()});
  }
  return true;
}

}  // namespace surgnav
