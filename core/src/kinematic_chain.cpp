#include "surgnav/core/kinematic_chain.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <mutex>
#include <sstream>
#include <utility>

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

// Collects what urdfdom logs (through console_bridge) while one URDF is parsed, so that a parse failure can be
// reported with urdfdom's own reason. console_bridge's handler is process-wide: parses are serialised and the
// previous handler is put back afterwards.
class UrdfLogCapture : public console_bridge::OutputHandler {
 public:
  UrdfLogCapture() : previous_(console_bridge::getOutputHandler()) { console_bridge::useOutputHandler(this); }
  ~UrdfLogCapture() override { console_bridge::useOutputHandler(previous_); }
  UrdfLogCapture(const UrdfLogCapture&) = delete;
  UrdfLogCapture& operator=(const UrdfLogCapture&) = delete;

  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_WARN) return;
    if (!text_.empty()) text_ += "; ";
    text_ += text;
  }
  const std::string& text() const { return text_; }

 private:
  console_bridge::OutputHandler* previous_;
  std::string text_;
};

std::mutex& urdfParseMutex() {
  static std::mutex m;
  return m;
}

urdf::ModelInterfaceSharedPtr parseUrdf(const std::string& urdf_xml, const std::string& source) {
  std::lock_guard<std::mutex> lock(urdfParseMutex());
  UrdfLogCapture capture;
  urdf::ModelInterfaceSharedPtr model;
  std::string reason;
  try {
    model = urdf::parseURDF(urdf_xml);
  } catch (const std::exception& e) {
    reason = e.what();
  }
  if (!model) {
    if (reason.empty()) reason = capture.text().empty() ? "urdfdom gave no reason" : capture.text();
    throw ConfigError("URDF " + source + " does not parse: " + reason);
  }
  return model;
}

Vec3 toVec3(const urdf::Vector3& v) { return Vec3(v.x, v.y, v.z); }

// A rotation whose first column is the unit vector a: then the source (M, u = 0) with the bound on component
// x of dtheta (or dt) is exactly the scalar error a * dq (see ErrorSource).
Mat3 frameWithXAxis(const Vec3& a) {
  const Vec3 helper = (std::abs(a.x()) < 0.6) ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 y = (helper - helper.dot(a) * a).normalized();
  Mat3 M;
  M.col(0) = a;
  M.col(1) = y;
  M.col(2) = a.cross(y);
  return M;
}

std::string chainName(const std::string& root, const std::string& tip) { return "'" + root + "' -> '" + tip + "'"; }

ChainJoint jointFromUrdf(const urdf::Joint& j, const std::string& robot) {
  ChainJoint c;
  c.name = j.name;
  c.parent_link = j.parent_link_name;
  c.child_link = j.child_link_name;
  const std::string where = "joint '" + j.name + "' of URDF robot '" + robot + "'";
  switch (j.type) {
    case urdf::Joint::REVOLUTE: c.type = JointType::kRevolute; break;
    case urdf::Joint::CONTINUOUS: c.type = JointType::kContinuous; break;
    case urdf::Joint::PRISMATIC: c.type = JointType::kPrismatic; break;
    case urdf::Joint::FIXED: c.type = JointType::kFixed; break;
    case urdf::Joint::FLOATING: throw ConfigError(where + " is floating: only revolute, continuous, prismatic and fixed joints are supported");
    case urdf::Joint::PLANAR: throw ConfigError(where + " is planar: only revolute, continuous, prismatic and fixed joints are supported");
    default: throw ConfigError(where + " has an unknown type: only revolute, continuous, prismatic and fixed joints are supported");
  }
  if (j.mimic) throw ConfigError(where + " mimics joint '" + j.mimic->joint_name + "': mimic joints are not supported");

  const urdf::Pose& origin = j.parent_to_joint_origin_transform;
  c.t_parent_joint = toVec3(origin.position);
  Quat q(origin.rotation.w, origin.rotation.x, origin.rotation.y, origin.rotation.z);
  if (!c.t_parent_joint.allFinite() || !q.coeffs().allFinite() || q.norm() < 0.5) {
    throw ConfigError(where + " has a non-finite origin");
  }
  c.R_parent_joint = q.normalized().toRotationMatrix();

  if (c.movable()) {
    const Vec3 axis = toVec3(j.axis);
    const double norm = axis.norm();
    if (!std::isfinite(norm) || norm < 1e-12) {
      std::ostringstream s;
      s << where << " has a zero or non-finite axis [" << axis.transpose() << "]";
      throw ConfigError(s.str());
    }
    c.axis = axis / norm;
    if (j.limits) {
      c.limits.velocity = j.limits->velocity;
      c.limits.effort = j.limits->effort;
      if (c.type != JointType::kContinuous) {
        c.limits.lower = j.limits->lower;
        c.limits.upper = j.limits->upper;
      }
    }
  }
  return c;
}

void checkSigma(double value, const std::string& joint, const std::string& field) {
  if (!std::isfinite(value) || value < 0.0) {
    throw ConfigError("joint '" + joint + "': " + field + " must be finite and >= 0, got " + std::to_string(value));
  }
}

}  // namespace

const char* jointTypeName(JointType type) {
  switch (type) {
    case JointType::kRevolute: return "revolute";
    case JointType::kContinuous: return "continuous";
    case JointType::kPrismatic: return "prismatic";
    case JointType::kFixed: return "fixed";
  }
  return "unknown";
}

void checkJointSample(const std::vector<std::string>& names, const std::vector<double>& positions) {
  if (names.size() != positions.size()) {
    throw InvalidInputError("joint sample has " + std::to_string(names.size()) + " names but " +
                            std::to_string(positions.size()) + " positions");
  }
  // Checked before the names are copied and sorted on the tracker thread: 1e5 names stalled every body.
  if (names.size() > kMaxJointSampleSize) {
    throw InvalidInputError("joint sample has " + std::to_string(names.size()) + " joints, more than the " +
                            std::to_string(kMaxJointSampleSize) + " a JointState may carry");
  }
  std::vector<std::string> sorted = names;
  std::sort(sorted.begin(), sorted.end());
  const auto twice = std::adjacent_find(sorted.begin(), sorted.end());
  if (twice != sorted.end()) throw InvalidInputError("joint sample names joint '" + *twice + "' twice");
}

KinematicChain KinematicChain::fromUrdfFile(const std::string& path, const std::string& root_link,
                                            const std::string& tip_link) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read URDF file '" + path + "'");
  std::stringstream text;
  text << in.rdbuf();
  return fromUrdf(text.str(), "file '" + path + "'", root_link, tip_link);
}

KinematicChain KinematicChain::fromUrdfString(const std::string& urdf_xml, const std::string& root_link,
                                              const std::string& tip_link) {
  return fromUrdf(urdf_xml, "string", root_link, tip_link);
}

KinematicChain KinematicChain::fromUrdf(const std::string& urdf_xml, const std::string& source,
                                        const std::string& root_link, const std::string& tip_link) {
  const urdf::ModelInterfaceSharedPtr model = parseUrdf(urdf_xml, source);
  const std::string robot = model->getName();
  for (const std::string* link : {&root_link, &tip_link}) {
    if (!model->getLink(*link)) {
      throw ConfigError("unknown link '" + *link + "' in URDF robot '" + robot + "' (" + source + ")");
    }
  }
  // Walk up from the tip until the root; reaching the tree's root first means tip_link is not below root_link.
  std::vector<urdf::JointConstSharedPtr> path;
  urdf::LinkConstSharedPtr link = model->getLink(tip_link);
  while (link->name != root_link) {
    if (!link->parent_joint) {
      throw ConfigError("tip_link '" + tip_link + "' is not below root_link '" + root_link + "' in URDF robot '" +
                        robot + "' (" + source + ")");
    }
    path.push_back(link->parent_joint);
    link = model->getLink(link->parent_joint->parent_link_name);
  }
  std::reverse(path.begin(), path.end());

  KinematicChain chain;
  chain.robot_name_ = robot;
  chain.root_link_ = root_link;
  chain.tip_link_ = tip_link;
  for (const urdf::JointConstSharedPtr& j : path) {
    chain.joints_.push_back(jointFromUrdf(*j, robot));
    const ChainJoint& c = chain.joints_.back();
    chain.position_index_.push_back(c.movable() ? static_cast<int>(chain.movable_names_.size()) : -1);
    if (c.movable()) chain.movable_names_.push_back(c.name);
  }
  chain.T_parent_joint_.resize(chain.joints_.size());
  chain.E_reading_.resize(chain.joints_.size());
  for (std::size_t i = 0; i < chain.joints_.size(); ++i) chain.rebuildErrors(i);
  return chain;
}

std::vector<std::string> KinematicChain::linkNames() const {
  std::vector<std::string> links{root_link_};
  for (const ChainJoint& j : joints_) links.push_back(j.child_link);
  return links;
}

std::size_t KinematicChain::jointIndex(const std::string& name) const {
  for (std::size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].name == name) return i;
  }
  throw ConfigError("joint '" + name + "' is not on the chain " + chainName(root_link_, tip_link_) +
                    " of URDF robot '" + robot_name_ + "'");
}

void KinematicChain::setJointError(const std::string& name, const JointErrorModel& error) {
  const std::size_t i = jointIndex(name);
  checkSigma(error.sigma_position, name, "sigma_position");
  static const char* kComponents[6] = {"dx", "dy", "dz", "drx", "dry", "drz"};
  for (int k = 0; k < 6; ++k) checkSigma(error.sigma_origin[k], name, std::string("sigma_origin ") + kComponents[k]);
  if (error.bound_position) checkSigma(*error.bound_position, name, "bound_position");
  if (error.bound_origin) {
    for (int k = 0; k < 6; ++k) checkSigma((*error.bound_origin)[k], name, std::string("bound_origin ") + kComponents[k]);
  }
  if (!joints_[i].movable() && (error.sigma_position > 0.0 || error.bound_position.value_or(0.0) > 0.0)) {
    throw ConfigError("joint '" + name + "' is fixed: it has no position, sigma_position and bound_position must be 0");
  }
  joints_[i].error = error;
  rebuildErrors(i);
}

void KinematicChain::setBoundSigmas(double k) {
  if (!std::isfinite(k) || k < 0.0) {
    throw ConfigError("bound sigma multiplier must be finite and >= 0, got " + std::to_string(k));
  }
  bound_sigmas_ = k;
  for (std::size_t i = 0; i < joints_.size(); ++i) rebuildErrors(i);
}

void KinematicChain::rebuildErrors(std::size_t i) {
  const ChainJoint& j = joints_[i];
  const JointErrorModel& e = j.error;
  T_parent_joint_[i] = UncertainTransform::fromMessage(
      j.R_parent_joint, j.t_parent_joint, Mat6(e.sigma_origin.cwiseAbs2().asDiagonal()), e.bound_origin,
      bound_sigmas_);
  const double bound = e.bound_position.value_or(bound_sigmas_ * e.sigma_position);
  E_reading_[i] = j.movable() ? readingError(i, e.sigma_position * e.sigma_position, bound) : UncertainTransform();
}

UncertainTransform KinematicChain::readingError(std::size_t i, double variance, double bound) const {
  const ChainJoint& j = joints_[i];
  if (variance == 0.0 && bound == 0.0) return UncertainTransform();
  // M(q + dq) = M(q) * E(dq): E = [Rot(a, dq), 0] (eta = [a dq; 0]) or [I, a dq] (eta = [0; a dq]).
  const bool rotary = j.type != JointType::kPrismatic;
  const Mat3 aaT = variance * j.axis * j.axis.transpose();
  Mat6 cov_internal = Mat6::Zero();
  if (rotary) {
    cov_internal.topLeftCorner<3, 3>() = aaT;
  } else {
    cov_internal.bottomRightCorner<3, 3>() = aaT;
  }
  ErrorSource source;
  source.M = frameWithXAxis(j.axis);
  source.u.setZero();
  source.bound.setZero();
  source.bound[rotary ? 3 : 0] = bound;  // drx (about a) or dx (along a) of the source's m
  ErrorSourceList sources;
  sources.push_back(source);
  return UncertainTransform::fromInternalWithSources(Mat3::Identity(), Vec3::Zero(), cov_internal, std::move(sources));
}

Eigen::VectorXd KinematicChain::positionsFromSample(const std::vector<std::string>& names,
                                                    const std::vector<double>& positions) const {
  checkJointSample(names, positions);
  Eigen::VectorXd q(dof());
  for (std::size_t k = 0; k < movable_names_.size(); ++k) {
    const std::string& joint = movable_names_[k];
    const auto it = std::find(names.begin(), names.end(), joint);
    if (it == names.end()) {
      throw InvalidInputError("joint '" + joint + "' of chain " + chainName(root_link_, tip_link_) +
                              " is missing from the joint sample");
    }
    const double value = positions[static_cast<std::size_t>(it - names.begin())];
    if (!std::isfinite(value)) {
      throw InvalidInputError("joint '" + joint + "' position is not finite (" + std::to_string(value) + ")");
    }
    q[static_cast<Eigen::Index>(k)] = value;
  }
  return q;
}

void KinematicChain::checkPositions(const Eigen::VectorXd& q) const {
  if (static_cast<std::size_t>(q.size()) != dof()) {
    throw InvalidInputError("joint vector has " + std::to_string(q.size()) + " entries, chain " +
                            chainName(root_link_, tip_link_) + " has " + std::to_string(dof()) +
                            " movable joints");
  }
  for (std::size_t k = 0; k < dof(); ++k) {
    if (!std::isfinite(q[static_cast<Eigen::Index>(k)])) {
      throw InvalidInputError("joint '" + movable_names_[k] + "' position is not finite (" +
                              std::to_string(q[static_cast<Eigen::Index>(k)]) + ")");
    }
  }
}

void KinematicChain::jointMotion(std::size_t i, double q, Mat3* R, Vec3* t) const {
  const ChainJoint& j = joints_[i];
  switch (j.type) {
    case JointType::kRevolute:
    case JointType::kContinuous:
      *R = Eigen::AngleAxisd(q, j.axis).toRotationMatrix();
      t->setZero();
      return;
    case JointType::kPrismatic:
      R->setIdentity();
      *t = q * j.axis;
      return;
    case JointType::kFixed:
      break;
  }
  R->setIdentity();
  t->setZero();
}

RigidPose KinematicChain::forwardKinematics(const Eigen::VectorXd& q) const {
  checkPositions(q);
  Mat3 R_root = Mat3::Identity();
  Vec3 t_root = Vec3::Zero();
  for (std::size_t i = 0; i < joints_.size(); ++i) {
    const ChainJoint& j = joints_[i];
    const int k = position_index_[i];
    Mat3 R_joint_child;
    Vec3 t_joint_child;
    jointMotion(i, k < 0 ? 0.0 : q[k], &R_joint_child, &t_joint_child);
    // T_root_child = T_root_parent * T_parent_joint * M(q)
    t_root += R_root * (j.t_parent_joint + j.R_parent_joint * t_joint_child);
    R_root = R_root * j.R_parent_joint * R_joint_child;
  }
  return RigidPose{R_root, t_root};
}

RigidPose KinematicChain::forwardKinematics(const std::vector<std::string>& names,
                                                    const std::vector<double>& positions) const {
  return forwardKinematics(positionsFromSample(names, positions));
}

UncertainTransform KinematicChain::jointEdge(std::size_t index, double q) const {
  if (index >= joints_.size()) {
    throw InvalidInputError("joint index " + std::to_string(index) + " out of range: chain " +
                            chainName(root_link_, tip_link_) + " has " + std::to_string(joints_.size()) + " joints");
  }
  if (joints_[index].movable() && !std::isfinite(q)) {
    throw InvalidInputError("joint '" + joints_[index].name + "' position is not finite (" + std::to_string(q) + ")");
  }
  return edge(index, q);
}

UncertainTransform KinematicChain::jointEdge(std::size_t index, double q, double extra_variance) const {
  if (!(extra_variance > 0.0) || !joints_[index].movable()) return jointEdge(index, q);
  (void)jointEdge(index, q);  // the checks
  const JointErrorModel& e = joints_[index].error;
  const double sigma2 = e.sigma_position * e.sigma_position;
  const double bound = e.bound_position.value_or(bound_sigmas_ * e.sigma_position) + bound_sigmas_ * std::sqrt(extra_variance);
  Mat3 R;
  Vec3 t;
  jointMotion(index, q, &R, &t);
  return T_parent_joint_[index] * (UncertainTransform(R, t) * readingError(index, sigma2 + extra_variance, bound));
}

UncertainTransform KinematicChain::edge(std::size_t index, double q) const {
  if (!joints_[index].movable()) return T_parent_joint_[index];
  Mat3 R;
  Vec3 t;
  jointMotion(index, q, &R, &t);
  // T_origin * (M(q) * E): M(q) is exact, so the product in brackets only takes E's covariance and source.
  return T_parent_joint_[index] * (UncertainTransform(R, t) * E_reading_[index]);
}

UncertainTransform KinematicChain::transform(const Eigen::VectorXd& q) const {
  checkPositions(q);
  // From the tip towards the root, T_parent_tip = T_parent_child * T_child_tip: each step moves only the new
  // edge's two sources through T_child_tip (left to right would move every source gathered so far at each step).
  UncertainTransform T_parent_tip;
  for (std::size_t i = joints_.size(); i-- > 0;) {
    const int k = position_index_[i];
    T_parent_tip = edge(i, k < 0 ? 0.0 : q[k]) * T_parent_tip;
  }
  return T_parent_tip;
}

UncertainTransform KinematicChain::transform(const std::vector<std::string>& names,
                                             const std::vector<double>& positions) const {
  return transform(positionsFromSample(names, positions));
}

}  // namespace surgnav
