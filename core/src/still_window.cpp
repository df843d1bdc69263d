#include "surgnav/core/still_window.h"

#include <cmath>
#include <string>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

StillWindow::StillWindow(double duration, double max_motion) : duration_(duration), max_motion_(max_motion) {
  if (!(std::isfinite(duration) && duration > 0.0)) {
    throw InvalidInputError("still window: duration must be > 0 s, got " + std::to_string(duration));
  }
  if (!(std::isfinite(max_motion) && max_motion > 0.0)) {
    throw InvalidInputError("still window: max_motion must be > 0 m, got " + std::to_string(max_motion));
  }
}

double StillWindow::spread(Vec3& mean) const {
  mean = Vec3::Zero();
  for (const Sample& s : window_) mean += s.x;
  mean /= static_cast<double>(window_.size());
  double ss = 0.0;
  for (const Sample& s : window_) ss += (s.x - mean).squaredNorm();
  return std::sqrt(ss / static_cast<double>(window_.size()));
}

double StillWindow::motionRms() const {
  if (window_.empty()) return 0.0;
  Vec3 mean;
  return spread(mean);
}

bool StillWindow::add(Stamp stamp, const Vec3& x, const Mat3& C) {
  window_.push_back(Sample{stamp, x, C});
  Vec3 mean;
  // Drop from the front while the window moves too much, or is longer than needed.
  while (window_.size() > 1 && spread(mean) > max_motion_) window_.pop_front();
  while (window_.size() > 2 && window_.back().stamp - window_[1].stamp >= duration_) window_.pop_front();
  return complete();
}

bool StillWindow::complete() const { return window_.size() >= 3 && span() >= duration_; }

StillWindow::Average StillWindow::average() const {
  if (window_.size() < 2) throw InvalidInputError("still window: fewer than 2 samples to average");
  Average a;
  Mat3 C = Mat3::Zero(), scatter = Mat3::Zero();
  for (const Sample& s : window_) {
    a.mean += s.x;
    C += s.C;
  }
  const double n = static_cast<double>(window_.size());
  a.mean /= n;
  C /= n;
  for (const Sample& s : window_) scatter += (s.x - a.mean) * (s.x - a.mean).transpose();
  scatter /= (n - 1.0);
  a.covariance = C + scatter / n;
  a.motion_rms = motionRms();
  a.samples = window_.size();
  a.first_stamp = window_.front().stamp;
  a.last_stamp = window_.back().stamp;
  return a;
}

TransformAverage averageTransforms(const std::vector<UncertainTransform>& samples) {
  if (samples.size() < 2) throw InvalidInputError("transform average: fewer than 2 samples");
  const double n = static_cast<double>(samples.size());
  Vec3 t = Vec3::Zero();
  Mat3 R_sum = Mat3::Zero();
  Mat6 C = Mat6::Zero();
  for (const UncertainTransform& T : samples) {
    t += T.translation();
    R_sum += T.rotation();
    C += T.messageCovariance();
  }
  t /= n;
  C /= n;
  const Mat3 R = orthonormalizeSvd(R_sum / n);
  Mat6 scatter = Mat6::Zero();
  TransformAverage a;
  for (const UncertainTransform& T : samples) {
    Vec6 d;
    d << T.translation() - t, logSO3(T.rotation() * R.transpose());
    scatter += d * d.transpose();
    a.translation_spread += d.head<3>().squaredNorm();
    a.rotation_spread += d.tail<3>().squaredNorm();
  }
  scatter /= (n - 1.0);
  a.translation_spread = std::sqrt(a.translation_spread / n);
  a.rotation_spread = std::sqrt(a.rotation_spread / n);
  a.mean = UncertainTransform::fromMessage(R, t, C + scatter / n);
  a.samples = samples.size();
  return a;
}

}  // namespace surgnav
