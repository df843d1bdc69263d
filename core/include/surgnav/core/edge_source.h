// One edge of the frame tree, whatever produces it: the single interface the frame graph evaluates (the chained
// lookup, the latest common time, the listing, the clock rules), implemented by
//   StaticEdgeSource   a calibration, registration or scene edge (and a placeholder: structure only, UNCALIBRATED);
//   TrackedEdgeSource  a tracked body's buffer of tracker samples (tracked_buffer.h);
//   JointEdgeSource    one joint of a robot's kinematic chain, driven by the chain's JointState buffer
//                      (kinematic_edges.h).
// An image frame is not an edge kind: it is the child of a static edge that carries an ImageSpec (pixels are a
// query unit on a rigid frame, CONVENTIONS.md section 9), so the lookup scales a pixel query point by it.
//
// Thread safety: evaluate(), newestStamp() and state() are called concurrently by readers (each source guards its
// own data); clear() and the tracked/joint inserts by the tracker thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "surgnav/core/static_edge.h"
#include "surgnav/core/time.h"
#include "surgnav/core/tracked_buffer.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

enum class EdgeKind { None, Static, Placeholder, Tracked, Joint };
/// "none", "static", "placeholder", "tracked", "joint".
const char* toString(EdgeKind kind);

class EdgeSource {
 public:
  virtual ~EdgeSource() = default;
  virtual EdgeKind kind() const = 0;

  /// T_parent_child at `time` (tracked_buffer.h rules; `latest`: a latest-common-time query judged against `now`).
  /// Ok: `T` points at the transform (a constant edge's own, else `scratch`) and rotation_across is the rotation
  /// interpolated across (rad, 0 when none). Otherwise the failure with its numbers in `fail`.
  virtual BufferStatus evaluate(Stamp time, bool latest, Stamp now, UncertainTransform& scratch,
                                const UncertainTransform*& T, BufferFailure& fail, double& rotation_across) const = 0;
  /// Whether the edge changes with time (it then takes part in the latest common time and the clock rules).
  virtual bool timeDependent() const = 0;
  /// The newest stamp of a time-dependent edge (false when it has none yet).
  virtual bool newestStamp(Stamp& out) const = 0;
  /// The edge's own state now (its newest sample judged as a latest query): OK, NO_DATA, MISSING, STALE.
  virtual BufferStatus state(Stamp now, BufferFailure& fail) const = 0;
  /// Drops every sample (a backwards time jump). Constant edges keep their value.
  virtual void clear() {}
  /// Samples held (0 for a constant edge).
  virtual std::size_t sampleCount() const { return 0; }
  /// Interpolating across more rotation than this (rad) warns; infinity for sources that never interpolate it.
  virtual double maxRotationWarning() const;
  /// The time from t to the nearest sample (s): how far an answer at t leans on interpolation (0 for a constant edge).
  virtual double nearestSampleDistance(Stamp) const { return 0.0; }
  /// What MISSING means for this source, for the message ("the tracker reported the body lost", ...).
  virtual std::string missingReason() const { return "no valid data"; }
  /// OUT_OF_LIMITS: why (a joint edge: the violating joint and its value).
  virtual std::string outOfLimitsReason() const { return "a reading outside its limits"; }
};

/// A static edge (or a placeholder) of the tree: the transform never changes until the write path replaces it.
class StaticEdgeSource : public EdgeSource {
 public:
  explicit StaticEdgeSource(StaticEdge edge) : edge_(std::move(edge)) {}
  const StaticEdge& edge() const { return edge_; }

  EdgeKind kind() const override { return edge_.placeholder ? EdgeKind::Placeholder : EdgeKind::Static; }
  BufferStatus evaluate(Stamp, bool, Stamp, UncertainTransform&, const UncertainTransform*& T, BufferFailure& fail,
                        double& rotation_across) const override {
    fail = BufferFailure();
    rotation_across = 0.0;
    T = &edge_.transform();
    return BufferStatus::Ok;
  }
  bool timeDependent() const override { return false; }
  bool newestStamp(Stamp&) const override { return false; }
  BufferStatus state(Stamp, BufferFailure& fail) const override {
    fail = BufferFailure();
    return BufferStatus::Ok;
  }

 private:
  StaticEdge edge_;
};

/// A tracked body's edge T_tracker_body: its time buffer, and the count of samples refused as future stamps.
class TrackedEdgeSource : public EdgeSource {
 public:
  explicit TrackedEdgeSource(const TrackedEdgeConfig& config) : buffer_(config) {}
  TrackedPoseBuffer& buffer() { return buffer_; }
  const TrackedPoseBuffer& buffer() const { return buffer_; }
  std::atomic<std::uint64_t> rejected_future{0};

  EdgeKind kind() const override { return EdgeKind::Tracked; }
  BufferStatus evaluate(Stamp time, bool latest, Stamp now, UncertainTransform& scratch, const UncertainTransform*& T,
                        BufferFailure& fail, double& rotation_across) const override {
    T = &scratch;
    return buffer_.evaluateAt(time, latest, now, scratch, fail, rotation_across);
  }
  bool timeDependent() const override { return true; }
  bool newestStamp(Stamp& out) const override { return buffer_.buffer().newestStamp(out); }
  BufferStatus state(Stamp now, BufferFailure& fail) const override { return buffer_.state(now, fail); }
  void clear() override { buffer_.clear(); }
  std::size_t sampleCount() const override { return buffer_.buffer().counters().count; }
  double maxRotationWarning() const override { return buffer_.config().max_rotation_warning; }
  double nearestSampleDistance(Stamp t) const override { return buffer_.buffer().nearestDistance(t); }
  std::string missingReason() const override { return "the tracker reported the body lost"; }

 private:
  TrackedPoseBuffer buffer_;
};

/// The joint readings of one kinematic chain, as its joint edges evaluate them (KinematicChainEdges implements it).
/// Implementations keep the TimeBuffer rules of tracked_buffer.h.
class JointReadings {
 public:
  virtual ~JointReadings() = default;
  /// T_parent_child of joint `index` at `time`, with its covariance and error sources.
  virtual BufferStatus evaluateJoint(std::size_t index, Stamp time, bool latest, Stamp now, UncertainTransform& T,
                                     BufferFailure& fail) const = 0;
  virtual bool newestStamp(Stamp& out) const = 0;
  /// The readings' own state now (the newest judged as a latest query).
  virtual BufferStatus readingState(Stamp now, BufferFailure& fail) const = 0;
  /// False for a fixed joint (constant: it takes no part in the latest common time).
  virtual bool movable(std::size_t index) const = 0;
  virtual void clear() = 0;
  virtual std::size_t readingCount() const = 0;
  /// The time from t to the nearest reading (s).
  virtual double nearestReadingDistance(Stamp t) const = 0;
  /// The chain's name, for messages.
  virtual const std::string& chainName() const = 0;
  /// The newest reading refused for a joint beyond its limits, as a message (joint, value, limits).
  virtual std::string outOfLimitsReason() const { return ""; }
};

/// One joint of a robot: an edge of the tree driven by its chain's readings (shared by the chain's joints).
class JointEdgeSource : public EdgeSource {
 public:
  JointEdgeSource(std::shared_ptr<JointReadings> readings, std::size_t index)
      : readings_(std::move(readings)), index_(index) {}
  const JointReadings& readings() const { return *readings_; }

  EdgeKind kind() const override { return EdgeKind::Joint; }
  BufferStatus evaluate(Stamp time, bool latest, Stamp now, UncertainTransform& scratch, const UncertainTransform*& T,
                        BufferFailure& fail, double& rotation_across) const override {
    T = &scratch;
    rotation_across = 0.0;
    return readings_->evaluateJoint(index_, time, latest, now, scratch, fail);
  }
  bool timeDependent() const override { return readings_->movable(index_); }
  bool newestStamp(Stamp& out) const override { return readings_->newestStamp(out); }
  BufferStatus state(Stamp now, BufferFailure& fail) const override {
    if (!timeDependent()) {
      fail = BufferFailure();
      return BufferStatus::Ok;
    }
    return readings_->readingState(now, fail);
  }
  void clear() override { readings_->clear(); }  // the chain's joints share it: clearing it twice is harmless
  std::size_t sampleCount() const override { return timeDependent() ? readings_->readingCount() : 0; }
  double nearestSampleDistance(Stamp t) const override { return timeDependent() ? readings_->nearestReadingDistance(t) : 0.0; }
  std::string missingReason() const override {
    return "the joint state of chain '" + readings_->chainName() + "' lacks the joint or holds NaN";
  }
  std::string outOfLimitsReason() const override { return readings_->outOfLimitsReason(); }

 private:
  std::shared_ptr<JointReadings> readings_;
  std::size_t index_;
};

}  // namespace surgnav
