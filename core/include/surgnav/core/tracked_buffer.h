// One time-stamped edge: a bounded ring of samples and the evaluation rules of doc/conventions.md section 5,
// shared by tracked edges (tracker poses) and joint edges (JointState readings), as tf2's TimeCache is shared by
// its BufferCore.
//
// Evaluation at a query (first failing check wins; the failure carries the numbers for the message):
//   NO_DATA        no sample yet;
//   MISSING        the sample used (the newest, for a query at or after it) is a "lost" report, or one of the two
//                  samples bracketing the time is;
//   STALE          age > max_age, where age = now - newest stamp for a latest query and time - newest stamp for an
//                  explicit time after the newest sample (a time inside the buffer is history and is answered);
//   EXTRAPOLATION  time outside [oldest - tol, newest + tol] (tol = extrapolation_tolerance); inside the
//                  tolerance the end sample is used as is;
//   GAP            the two samples bracketing the time are more than max_interpolation_gap apart.
//   Otherwise: an exact sample (|time - stamp| <= 1 ns) or the two bracketing samples with the weight
//   s = (time - t0) / (t1 - t0) of the later one, handed to the caller's interpolation.
//
// Insertion: a sample within 1 ns of the newest replaces it (counted as repeated); a valid sample older than the
// newest is dropped and counted (drivers deliver each body in order); a lost report older than the newest is
// placed just after it (1 us), because "lost" describes the body from the moment it is reported. Samples older
// than newest - buffer_duration are pruned; the count is capped at max_samples.
//
// Thread safety: the buffer has its own shared mutex; insert/clear/reconfigure lock it exclusively, evaluation
// and the accessors shared. The interpolation callback runs under the shared lock (no sample copies).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <mutex>
#include <shared_mutex>
#include <optional>
#include <vector>

#include "surgnav/core/time.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Two stamps this close are the same sample (s).
constexpr double kSameStampTolerance = 1e-9;

/// The largest max_samples an edge accepts: 2^20 samples, 17 min of a 1 kHz body (~450 MB of tracked samples).
constexpr std::size_t kMaxBufferSamples = std::size_t(1) << 20;

/// The time rules of one buffered edge (all in seconds except max_samples).
struct BufferRules {
  double max_age = 0.5;                  ///< STALE beyond this age of the newest sample (> 0)
  double buffer_duration = 10.0;         ///< samples older than newest - buffer_duration are dropped (> 0)
  std::size_t max_samples = 16384;       ///< hard cap on the buffer (>= 2)
  double max_interpolation_gap = 0.5;    ///< GAP when the bracketing samples are further apart (> 0)
  double extrapolation_tolerance = 1e-3; ///< a query this close outside the buffer uses the end sample (>= 0)
};

enum class InsertResult { Inserted, RepeatedStampReplaced, DroppedOutOfOrder, TimeJumpCleared, RejectedFuture };

/// OutOfLimits: a Missing whose lost reading was refused for its values (a robot joint beyond its URDF limits).
enum class BufferStatus { Ok, NoData, Missing, Stale, Extrapolation, Gap, OutOfLimits };

/// Why an evaluation failed, with the numbers the message needs.
struct BufferFailure {
  BufferStatus status = BufferStatus::Ok;
  double age = 0.0;       ///< STALE: age of the newest sample (s)
  double max_age = 0.0;   ///< STALE
  Stamp begin = 0.0;      ///< EXTRAPOLATION / STALE: buffered range; GAP / MISSING between: the bracketing pair
  Stamp end = 0.0;
  Stamp lost_at = 0.0;    ///< MISSING: stamp of the lost report (or of the first of the pair)
  bool between = false;   ///< MISSING: the time falls between two samples, one of them lost
};

/// Sample: any struct with `Stamp stamp` and `bool valid` (false = the source reported the body lost).
template <class Sample>
class TimeBuffer {
 public:
  explicit TimeBuffer(const BufferRules& rules = {}) : rules_(rules) {}

  /// New rules; the samples are kept (pruned to the new limits).
  void reconfigure(const BufferRules& rules) {
    std::unique_lock<std::shared_mutex> lock(mutex_);
    std::vector<Sample> kept;
    kept.reserve(count_);
    for (std::size_t i = 0; i < count_; ++i) kept.push_back(at(i));
    rules_ = rules;
    ring_ = std::vector<Sample>();  // the storage is sized for the new max_samples at the next sample
    head_ = 0;
    count_ = 0;
    for (const Sample& s : kept) pushBack(s);
    if (count_ > 0) prune();
  }

  const BufferRules& rules() const { return rules_; }  ///< changed only by reconfigure (caller serialises)

  InsertResult insert(const Sample& s) {
    std::unique_lock<std::shared_mutex> lock(mutex_);
    if (count_ > 0) {
      const Stamp newest = at(count_ - 1).stamp;
      if (std::abs(s.stamp - newest) <= kSameStampTolerance) {
        at(count_ - 1) = s;
        ++repeated_stamps_;
        return InsertResult::RepeatedStampReplaced;
      }
      if (s.stamp < newest) {
        if (s.valid) {
          ++dropped_out_of_order_;
          return InsertResult::DroppedOutOfOrder;
        }
        Sample lost = s;
        lost.stamp = newest + 1e-6;  // a lost report describes the body from now on
        pushBack(lost);
        prune();
        return InsertResult::Inserted;
      }
    }
    pushBack(s);
    prune();
    return InsertResult::Inserted;
  }

  void clear() {
    std::unique_lock<std::shared_mutex> lock(mutex_);
    head_ = 0;
    count_ = 0;
  }

  /// Evaluates at `time`. `latest`: the query is a latest-common-time query, so the age is measured against `now`
  /// and a lost newest sample makes it MISSING whatever the time. On success calls f(s0, s1, w) under the shared
  /// lock, with s1 == s0 and w = 0 for a single sample, and returns Ok.
  template <class F>
  BufferStatus evaluateAt(Stamp time, bool latest, Stamp now, BufferFailure& fail, F&& f) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    return evaluateLocked(time, latest, now, fail, f);
  }

  /// The edge's own state now (its newest sample judged as a latest query): OK, NO_DATA, MISSING, STALE.
  BufferStatus state(Stamp now, BufferFailure& fail) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    fail = BufferFailure();
    if (count_ == 0) return fail.status = BufferStatus::NoData;
    return evaluateLocked(at(count_ - 1).stamp, true, now, fail, [](const Sample&, const Sample&, double) {});
  }

  /// The newest stamp (false when empty).
  bool newestStamp(Stamp& out) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    if (count_ == 0) return false;
    out = at(count_ - 1).stamp;
    return true;
  }

  /// Copies the newest min(k, size) samples into out, oldest first; returns how many.
  std::size_t tail(std::size_t k, Sample* out) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    const std::size_t n = std::min(k, count_);
    for (std::size_t i = 0; i < n; ++i) out[i] = at(count_ - n + i);
    return n;
  }

  /// The time from t to the nearest sample (s; infinity when empty).
  double nearestDistance(Stamp t) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    if (count_ == 0) return std::numeric_limits<double>::infinity();
    const std::size_t k = lowerBound(t);
    double d = std::numeric_limits<double>::infinity();
    if (k < count_) d = at(k).stamp - t;
    if (k > 0) d = std::min(d, t - at(k - 1).stamp);
    return d;
  }

  /// Moves every sample by `seconds` (a device's clock offset changed: the buffer stays on the graph's clock).
  void shift(double seconds) {
    std::unique_lock<std::shared_mutex> lock(mutex_);
    for (std::size_t i = 0; i < count_; ++i) at(i).stamp += seconds;
  }

  /// A copy of the newest sample (false when empty).
  /// The sample with exactly this stamp; false when there is none.
  bool sampleAt(Stamp t, Sample& out) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    const std::size_t k = lowerBound(t);
    if (k >= count_ || at(k).stamp != t) return false;
    out = at(k);
    return true;
  }

  bool newest(Sample& out) const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    if (count_ == 0) return false;
    out = at(count_ - 1);
    return true;
  }

  std::vector<Sample> samples() const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    std::vector<Sample> out;
    out.reserve(count_);
    for (std::size_t k = 0; k < count_; ++k) out.push_back(at(k));
    return out;
  }

  struct Counters {
    std::size_t count = 0;
    std::uint64_t repeated_stamps = 0;
    std::uint64_t dropped_out_of_order = 0;
  };
  Counters counters() const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    return Counters{count_, repeated_stamps_, dropped_out_of_order_};
  }

  /// Samples the storage holds without reallocating (0 before the first sample).
  std::size_t capacity() const {
    std::shared_lock<std::shared_mutex> lock(mutex_);
    return ring_.capacity();
  }

 private:
  template <class F>
  BufferStatus evaluateLocked(Stamp t, bool latest, Stamp now, BufferFailure& fail, F&& f) const {
    fail = BufferFailure();
    if (count_ == 0) return fail.status = BufferStatus::NoData;
    const Sample& newest = at(count_ - 1);
    const Sample& oldest = at(0);
    if (!newest.valid && (latest || t - newest.stamp >= -kSameStampTolerance)) {
      fail.lost_at = newest.stamp;
      return fail.status = BufferStatus::Missing;
    }
    const double age = (latest ? now : t) - newest.stamp;
    if (age > rules_.max_age) {
      fail.age = age;
      fail.max_age = rules_.max_age;
      fail.begin = oldest.stamp;
      fail.end = newest.stamp;
      return fail.status = BufferStatus::Stale;
    }
    const double tol = rules_.extrapolation_tolerance;
    if (t - newest.stamp > tol || oldest.stamp - t > tol) {
      fail.begin = oldest.stamp;
      fail.end = newest.stamp;
      return fail.status = BufferStatus::Extrapolation;
    }
    const Sample* s0;
    const Sample* s1 = nullptr;
    if (t - newest.stamp >= -kSameStampTolerance) {
      s0 = &newest;
    } else if (t - oldest.stamp <= kSameStampTolerance) {
      s0 = &oldest;
    } else {
      const std::size_t k = lowerBound(t);  // 0 < k < count
      const Sample& hi = at(k);
      if (hi.stamp - t <= kSameStampTolerance) {
        s0 = &hi;
      } else {
        s0 = &at(k - 1);
        s1 = &hi;
      }
    }
    if (s1 == nullptr) {
      if (!s0->valid) {
        fail.lost_at = s0->stamp;
        return fail.status = BufferStatus::Missing;
      }
      f(*s0, *s0, 0.0);
      return BufferStatus::Ok;
    }
    if (!s0->valid || !s1->valid) {
      fail.between = true;
      fail.begin = s0->stamp;
      fail.end = s1->stamp;
      fail.lost_at = s0->valid ? s1->stamp : s0->stamp;
      return fail.status = BufferStatus::Missing;
    }
    const double gap = s1->stamp - s0->stamp;
    if (gap > rules_.max_interpolation_gap) {
      fail.begin = s0->stamp;
      fail.end = s1->stamp;
      return fail.status = BufferStatus::Gap;
    }
    f(*s0, *s1, (t - s0->stamp) / gap);
    return BufferStatus::Ok;
  }

  const Sample& at(std::size_t i) const { return ring_[(head_ + i) & mask_]; }
  Sample& at(std::size_t i) { return ring_[(head_ + i) & mask_]; }

  void popFront() {
    head_ = (head_ + 1) & mask_;
    --count_;
  }

  // The ring's capacity is the power of two at or above max_samples (index by mask), reserved at the first sample
  // and never reallocated. Until the write position first wraps it is ring_.size(), so the ring fills by
  // push_back: the reserved pages are touched one sample at a time. (Growing by doubling instead copied every
  // sample and touched the new block at once: at 1 kHz, with 10 bodies growing at the same tick, the tracker
  // thread stalled for ~0.2 s and the input queues overflowed; doc/scaling.md.)
  void pushBack(const Sample& s) {
    if (ring_.capacity() == 0) {
      std::size_t cap = 2;
      while (cap < rules_.max_samples) cap <<= 1;
      ring_.reserve(cap);
      mask_ = cap - 1;
    }
    if (count_ == rules_.max_samples) popFront();
    const std::size_t k = (head_ + count_) & mask_;
    if (k == ring_.size()) {
      ring_.push_back(s);
    } else {
      ring_[k] = s;
    }
    ++count_;
  }

  void prune() {
    const Stamp keep_from = at(count_ - 1).stamp - rules_.buffer_duration;
    while (count_ > 1 && at(0).stamp < keep_from) popFront();
  }

  /// Index of the first sample with stamp >= t (count when none).
  std::size_t lowerBound(Stamp t) const {
    std::size_t lo = 0, hi = count_;
    while (lo < hi) {
      const std::size_t mid = (lo + hi) / 2;
      if (at(mid).stamp < t) lo = mid + 1; else hi = mid;
    }
    return lo;
  }

  mutable std::shared_mutex mutex_;
  BufferRules rules_;
  std::vector<Sample> ring_;  // capacity mask_ + 1, reserved at the first sample
  std::size_t mask_ = 0;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  std::uint64_t repeated_stamps_ = 0;
  std::uint64_t dropped_out_of_order_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// Tracked poses: the buffer of one tracked edge T_tracker_body.

/// Per tracked edge settings (seconds; covariances in the message convention).
struct TrackedEdgeConfig {
  BufferRules rules;                    ///< the time rules of the buffer
  /// Interpolating across more rotation than this (rad) is answered with a warning in the result.
  double max_rotation_warning = 0.17453292519943295;
  /// Default covariance of a sample given without one (message convention, m^2 / rad^2).
  Mat6 default_covariance = Mat6::Zero();
  /// Explicit worst-case bounds of a sample's error (message convention, m / rad); none = bound_sigmas * sigma.
  std::optional<Vec6> bounds;
  double bound_sigmas = kDefaultBoundSigmas;
};

/// One tracker sample of T_tracker_body.
struct TrackedSample {
  Stamp stamp;
  bool valid = false;              ///< false: the tracker reported the body lost
  RigidPose pose;                  ///< T_tracker_body (m)
  Quat q = Quat::Identity();       ///< pose.R as a unit quaternion, kept for the slerp
  Mat6 covariance = Mat6::Zero();  ///< message convention, the motion term included (motion.h)
  Vec6 noise = Vec6::Zero();       ///< the diagonal of the covariance without the motion term (the velocity fit's)
};

struct VelocityEstimate;  // motion.h

/// The time buffer of a tracked edge with the pose interpolation: translation linear, rotation slerp, and the
/// message-convention covariance and bounds interpolated linearly, Sigma = (1-s) Sigma0 + s Sigma1,
/// b = (1-s) b0 + s b1. The bound is exact for the interpolated error (1-s) e0 + s e1 of bounded sample errors.
/// The covariance is an upper bound for every correlation of the two sample errors: the covariance of
/// (1-s) e0 + s e1 is (1-s) Sigma0 + s Sigma1 - s(1-s) E[(e0-e1)(e0-e1)^T] (zero-mean errors), so the linear
/// interpolation is exact for identical errors, above it otherwise, continuous at the samples and never below
/// the smaller neighbour.
class TrackedPoseBuffer {
 public:
  explicit TrackedPoseBuffer(const TrackedEdgeConfig& config) : config_(config), buffer_(config.rules) {}

  /// The caller serialises reconfiguration against evaluation (the frame graph's exclusive topology lock).
  void reconfigure(const TrackedEdgeConfig& config);
  const TrackedEdgeConfig& config() const { return config_; }

  /// A sample whose covariance the caller has validated (or a lost report). time_sigma (s) > 0: the sample's
  /// time uncertainty; its covariance gets the motion term sigma_t^2 (V V^T + Sigma_V) of the body's velocity from
  /// this sample and the ones before it (motion.h).
  InsertResult insert(const TrackedSample& s, double time_sigma = 0.0);
  /// The body's velocity from its newest samples (motion.h).
  VelocityEstimate velocity() const;
  /// Moves every sample by `seconds` (TimeBuffer::shift).
  void shift(double seconds) { buffer_.shift(seconds); }
  void clear() { buffer_.clear(); }

  /// True when `C` equals the last covariance that passed validation on this edge (trackers resend one).
  bool covarianceAlreadyChecked(const Mat6& C) const;
  void rememberCheckedCovariance(const Mat6& C);

  /// T_tracker_body at `time` (see TimeBuffer::evaluateAt). rotation_across: the rotation angle between the two
  /// interpolated samples (rad; 0 for a single sample).
  BufferStatus evaluateAt(Stamp time, bool latest, Stamp now, UncertainTransform& T, BufferFailure& fail,
                          double& rotation_across) const;

  const TimeBuffer<TrackedSample>& buffer() const { return buffer_; }
  BufferStatus state(Stamp now, BufferFailure& fail) const { return buffer_.state(now, fail); }

 private:
  TrackedEdgeConfig config_;
  TimeBuffer<TrackedSample> buffer_;
  mutable std::mutex checked_mutex_;
  Mat6 checked_covariance_ = Mat6::Zero();
  bool has_checked_covariance_ = false;
};

}  // namespace surgnav
