// Kinematic chains in the frame graph (doc/conventions.md section 8, `kinematic_chains`): every URDF link from
// root_link to tip_link is a frame, every joint an edge driven by sensor_msgs/JointState readings.
//
// One KinematicChainEdges per chain holds the chain (kinematic_chain.h) and one TimeBuffer of joint readings
// (tracked_buffer.h rules: latest common time, extrapolation refused, STALE after max_age, GAP, MISSING when a
// reading lacks a joint or holds NaN). Movable joints are joint edges of the graph: evaluated at the query time
// with the reading interpolated linearly (continuous joints across the shorter way round), T(q) = T_origin M(q)
// with the joint's origin and reading errors as separate error sources, so chained lookups carry the chain's
// first-order parametric sensitivity. Fixed joints are joint edges too (the robot owns them: the write path
// refuses them) but need no reading. The root link hangs off the scene frame `parent` by a static edge of the
// scene (identity unless the chain entry gives translation / rotation / covariance; it may be a placeholder for a
// base registration).
//
// Thread safety: insert() from the tracker thread, evaluation from any reader (the buffer's lock).
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "surgnav/core/frame_graph.h"
#include "surgnav/core/kinematic_chain.h"
#include "surgnav/core/static_edge.h"

namespace YAML {
class Node;
}

namespace surgnav {

class YamlReader;

/// One `kinematic_chains:` entry of the scene.
struct KinematicChainConfig {
  std::string name;                ///< [A-Za-z][A-Za-z0-9_]*: diagnostics and messages
  std::string parent;              ///< the scene frame root_link is attached to
  std::string urdf_file;           ///< resolved path, or
  std::string urdf_param;          ///< a ROS parameter holding the URDF text (the node reads it)
  std::string root_link, tip_link;
  std::string joint_states_topic;  ///< sensor_msgs/JointState
  std::string device;              ///< its device (`devices:`); default: the chain's name (a robot is its own clock)
  double max_age = 0.2;            ///< s, > 0
  /// rad or m, >= 0: a reading beyond a joint's URDF limits by more than this makes the chain OUT_OF_LIMITS (a
  /// driver publishing degrees as radians, a wrong joint order) instead of a pose in an impossible place.
  double limit_tolerance = 0.01;
  std::map<std::string, JointErrorModel> joint_errors;
  StaticEdge attachment;           ///< parent -> root_link (a static edge of the scene)
  std::shared_ptr<const KinematicChain> chain;  ///< loaded at parse time (urdf_file or the reader)
};

/// Reads the URDF text of a ROS parameter (the node provides it; none = urdf_param refused).
using UrdfParamReader = std::function<std::string(const std::string& param)>;

/// Parses one entry (YAML map) and loads its chain; ConfigError naming the entry, key, joint or link.
KinematicChainConfig parseKinematicChain(const YamlReader& in, const YAML::Node& node, std::size_t index,
                                         const std::string& base_dir, const UrdfParamReader& reader,
                                         double bound_sigmas);

/// A JointState check result.
enum class JointStateOutcome { Accepted, Lost, Rejected };

/// Health of one chain (for /diagnostics).
struct ChainHealth {
  std::string name, topic;
  BufferStatus status = BufferStatus::NoData;  ///< the chain's readings now (OK, NO_DATA, MISSING, STALE)
  double age = -1.0;                           ///< s since the newest reading (-1: none)
  std::uint64_t received = 0, accepted = 0, lost = 0, rejected = 0;
  double rate = 0.0;
  std::string last_problem;
};

class KinematicChainEdges : public JointReadings, public std::enable_shared_from_this<KinematicChainEdges> {
 public:
  KinematicChainEdges(const KinematicChainConfig& config, const BufferRules& rules);

  /// Adds the joint edges to the graph (the attachment is a scene static edge, added by the scene builder).
  void attach(FrameGraph& graph);

  /// One JointState (names and positions in any order, other joints ignored). A reading that lacks one of the
  /// chain's joints or holds NaN is a lost sample (the chain is MISSING until a complete one), one with a joint
  /// beyond its URDF limits by more than limit_tolerance likewise (OUT_OF_LIMITS, naming the joint); mismatched
  /// lengths, duplicate names or stamp 0 are rejected; a stamp older than the newest is dropped, one too far
  /// ahead of the clock refused (rejected). `problem` says why (named joint, field, numbers).
  /// time_sigma (s) > 0: the reading's time uncertainty (its device's clock model): each movable joint's reading
  /// variance gets sigma_t^2 (qdot^2 + var qdot) with qdot from a line fit over the newest readings (motion.h).
  JointStateOutcome insert(FrameGraph& graph, Stamp stamp, const std::vector<std::string>& names,
                           const std::vector<double>& positions, std::string* problem = nullptr,
                           double time_sigma = 0.0);

  const KinematicChainConfig& config() const { return config_; }
  const KinematicChain& chain() const { return *config_.chain; }
  /// Health at the graph time `now`.
  ChainHealth health(Stamp now) const;
  /// The exact link poses T_parent_child of every joint at the newest complete reading (for /tf), with its stamp;
  /// false when there is none.
  bool newestLinkTransforms(std::vector<std::pair<const ChainJoint*, RigidPose>>& out, Stamp& stamp) const;

  // JointReadings
  BufferStatus evaluateJoint(std::size_t index, Stamp time, bool latest, Stamp now, UncertainTransform& T,
                             BufferFailure& fail) const override;
  BufferStatus readingState(Stamp now, BufferFailure& fail) const override { return buffer_.state(now, fail); }
  bool newestStamp(Stamp& out) const override { return buffer_.newestStamp(out); }
  bool movable(std::size_t index) const override;
  void clear() override { buffer_.clear(); }
  /// Moves every reading by `seconds` (the device's clock offset changed); the caller bumps the graph's version.
  void shift(double seconds) { buffer_.shift(seconds); }
  std::size_t readingCount() const override { return buffer_.counters().count; }
  double nearestReadingDistance(Stamp t) const override { return buffer_.nearestDistance(t); }
  const std::string& chainName() const override { return config_.name; }
  std::string outOfLimitsReason() const override;

 private:
  struct Reading {
    Stamp stamp;
    bool valid = false;
    std::vector<double> q;              // movable joints in chain order
    std::vector<double> time_variance;  // per movable joint: the motion term's variance (empty = none)
    bool out_of_limits = false;         // invalid because a joint is beyond its limits (not absent or NaN)
  };
  /// The first movable joint of q beyond its limits by more than limit_tolerance, as a message; empty when none.
  std::string limitViolation(const std::vector<double>& q) const;
  JointStateOutcome reject(const std::string& why, std::string* problem);
  std::vector<double> motionVariance(const Reading& r, double time_sigma) const;

  KinematicChainConfig config_;
  TimeBuffer<Reading> buffer_;
  std::atomic<std::uint64_t> received_{0}, accepted_{0}, lost_{0}, rejected_{0};
  mutable std::mutex mutex_;  // guards the fields below
  std::string last_problem_;
  std::string last_out_of_limits_;  // the newest limit violation, for the lookup's message
  Stamp first_stamp_, last_stamp_;
};

}  // namespace surgnav
