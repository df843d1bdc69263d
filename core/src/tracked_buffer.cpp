#include "surgnav/core/tracked_buffer.h"

#include <cmath>

#include "surgnav/core/motion.h"

namespace surgnav {

void TrackedPoseBuffer::reconfigure(const TrackedEdgeConfig& config) {
  config_ = config;
  buffer_.reconfigure(config.rules);
  std::lock_guard<std::mutex> lock(checked_mutex_);
  has_checked_covariance_ = false;
}

InsertResult TrackedPoseBuffer::insert(const TrackedSample& s, double time_sigma) {
  if (!(time_sigma > 0.0) || !s.valid) return buffer_.insert(s);
  // The body's velocity through this sample and the ones before it (only the tracker thread inserts, so the tail
  // read here is still the newest at the insert below).
  TrackedSample recent[kVelocitySamples];
  const std::size_t n = buffer_.tail(kVelocitySamples - 1, recent);
  recent[n] = s;
  const VelocityEstimate v = estimateVelocity(recent, n + 1);
  recent[n].covariance += motionCovariance(v, time_sigma);
  return buffer_.insert(recent[n]);
}

VelocityEstimate TrackedPoseBuffer::velocity() const {
  TrackedSample recent[kVelocitySamples];
  const std::size_t n = buffer_.tail(kVelocitySamples, recent);
  return estimateVelocity(recent, n);
}

bool TrackedPoseBuffer::covarianceAlreadyChecked(const Mat6& C) const {
  std::lock_guard<std::mutex> lock(checked_mutex_);
  return has_checked_covariance_ && checked_covariance_ == C;
}

void TrackedPoseBuffer::rememberCheckedCovariance(const Mat6& C) {
  std::lock_guard<std::mutex> lock(checked_mutex_);
  checked_covariance_ = C;
  has_checked_covariance_ = true;
}

BufferStatus TrackedPoseBuffer::evaluateAt(Stamp time, bool latest, Stamp now, UncertainTransform& T,
                                           BufferFailure& fail, double& rotation_across) const {
  rotation_across = 0.0;
  const TrackedEdgeConfig& cfg = config_;
  return buffer_.evaluateAt(time, latest, now, fail, [&](const TrackedSample& s0, const TrackedSample& s1, double w) {
    if (&s0 == &s1) {
      T = UncertainTransform::fromMessageUnchecked(s0.pose.R, s0.pose.t, s0.covariance, cfg.bounds, cfg.bound_sigmas);
      return;
    }
    const double dot = std::min(1.0, std::abs(s0.q.dot(s1.q)));
    rotation_across = 2.0 * std::acos(dot);
    const Quat q = s0.q.slerp(w, s1.q).normalized();
    const Vec3 t = (1.0 - w) * s0.pose.t + w * s1.pose.t;
    const Mat6 cov = (1.0 - w) * s0.covariance + w * s1.covariance;
    std::optional<Vec6> bounds = cfg.bounds;
    if (!bounds) {
      // Interpolate the per-sample bounds b = k sigma (exact for the interpolated bounded error).
      bounds = cfg.bound_sigmas * ((1.0 - w) * s0.covariance.diagonal().cwiseMax(0.0).cwiseSqrt() +
                                   w * s1.covariance.diagonal().cwiseMax(0.0).cwiseSqrt());
    }
    T = UncertainTransform::fromMessageUnchecked(q.toRotationMatrix(), t, cov, bounds, cfg.bound_sigmas);
  });
}

}  // namespace surgnav
