#include "surgnav/core/motion.h"

#include <algorithm>

#include "surgnav/core/rotation.h"

namespace surgnav {

VelocityEstimate estimateVelocity(const TrackedSample* samples, std::size_t n) {
  VelocityEstimate out;
  // The run of valid samples within the window of the newest, at most kVelocitySamples.
  std::size_t first = n;
  while (first > 0 && n - first < kVelocitySamples && samples[first - 1].valid &&
         (n == first || samples[n - 1].stamp - samples[first - 1].stamp <= kVelocityWindow)) {
    --first;
  }
  const std::size_t m = n - first;
  out.samples = m;
  if (m < 2) {
    out.covariance.diagonal() << Vec3::Constant(kSpeedPrior * kSpeedPrior), Vec3::Constant(kAngularSpeedPrior * kAngularSpeedPrior);
    return out;
  }
  const TrackedSample& newest = samples[n - 1];
  double t_mean = 0.0;
  Vec6 y_mean = Vec6::Zero();
  Vec6 noise = Vec6::Zero();  // mean per-sample variance (message convention diagonal)
  Vec6 y[kVelocitySamples];
  double dt[kVelocitySamples];
  for (std::size_t k = 0; k < m; ++k) {
    const TrackedSample& s = samples[first + k];
    dt[k] = s.stamp - newest.stamp;  // <= 0, s: exact in ns before the conversion
    y[k] << s.pose.t, logSO3(s.pose.R * newest.pose.R.transpose());
    t_mean += dt[k];
    y_mean += y[k];
    noise += s.noise;
  }
  const double inv_m = 1.0 / static_cast<double>(m);
  t_mean *= inv_m;
  y_mean *= inv_m;
  noise *= inv_m;
  double s_tt = 0.0;
  Vec6 s_ty = Vec6::Zero();
  for (std::size_t k = 0; k < m; ++k) {
    const double d = dt[k] - t_mean;
    s_tt += d * d;
    s_ty += d * (y[k] - y_mean);
  }
  if (!(s_tt > 0.0)) {  // repeated stamps: no time span to fit over
    out.samples = 1;
    out.covariance.diagonal() << Vec3::Constant(kSpeedPrior * kSpeedPrior), Vec3::Constant(kAngularSpeedPrior * kAngularSpeedPrior);
    return out;
  }
  out.V = s_ty / s_tt;
  Vec6 variance = noise.cwiseMax(0.0);
  if (m > 2) {
    Vec6 ss = Vec6::Zero();
    for (std::size_t k = 0; k < m; ++k) {
      const Vec6 r = y[k] - y_mean - out.V * (dt[k] - t_mean);
      ss += r.cwiseAbs2();
    }
    variance = variance.cwiseMax(ss / static_cast<double>(m - 2));
  }
  out.covariance = (variance / s_tt).asDiagonal();
  return out;
}

Mat6 motionCovariance(const VelocityEstimate& v, double sigma_t) {
  return sigma_t * sigma_t * (v.V * v.V.transpose() + v.covariance);
}

}  // namespace surgnav
