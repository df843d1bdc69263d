// The velocity of a tracked body from its own samples, and the covariance a time error adds to a moving body's
// sample (CONVENTIONS.md section 9, "Motion"; doc/time.md).
//
// Velocity: a least-squares line through the newest samples (at most kVelocitySamples, all within
// kVelocityWindow of the newest, a run of valid ones): position against time for v, and the rotation vector
// log(R_k R_newest^T) against time for omega (both in the parent frame: the message convention's dt = v dt_time,
// dtheta = omega dt_time). Its covariance is per axis sigma^2 / sum (t_k - t_mean)^2 with sigma^2 the larger of the
// samples' own variance (TrackedSample::noise, their covariance diagonal without the motion term: tracker noise) and
// the fit's residual variance (acceleration over the window shows up there). A body with one sample has no velocity: V = 0 with the prior kSpeedPrior,
// kAngularSpeedPrior (a hand-held tool), so a moving tool's first sample is not trusted as still.
//
// Motion term: a sample stamped with a time error dt of standard deviation sigma_t is the pose at t + dt, off by
// V dt to first order: E[(V dt)(V dt)^T] = sigma_t^2 (V V^T + Sigma_V), added to the sample's covariance (message
// convention). A still tool (V ~ 0, Sigma_V ~ noise / window^2) keeps its bound; a tool at 100 mm/s with
// sigma_t = 5 ms adds 0.5 mm RMS along its motion.
#pragma once

#include <cstddef>

#include "surgnav/core/tracked_buffer.h"
#include "surgnav/core/types.h"

namespace surgnav {

constexpr std::size_t kVelocitySamples = 8;
constexpr double kVelocityWindow = 0.125;    ///< s: kVelocitySamples at 60 Hz
constexpr double kSpeedPrior = 0.5;          ///< m/s, standard deviation of an unknown linear speed per axis
constexpr double kAngularSpeedPrior = 3.0;   ///< rad/s, likewise of an unknown angular speed

struct VelocityEstimate {
  Vec6 V = Vec6::Zero();                       ///< [v (m/s); omega (rad/s)], parent frame
  Mat6 covariance = Mat6::Zero();              ///< of V (m^2/s^2, rad^2/s^2)
  std::size_t samples = 0;                     ///< samples the fit used (0 or 1: the prior)
  double speed() const { return V.head<3>().norm(); }
};

/// From the samples of one body, oldest first (the newest last); invalid (lost) samples end the run.
VelocityEstimate estimateVelocity(const TrackedSample* samples, std::size_t n);

/// sigma_t^2 (V V^T + Sigma_V): the covariance (message convention) a time error of sd sigma_t (s) adds.
Mat6 motionCovariance(const VelocityEstimate& velocity, double sigma_t);

}  // namespace surgnav
