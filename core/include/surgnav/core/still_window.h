// The still window of collect_point / verify_point: a point tracked over time (e.g. the pointer tip in the
// patient reference), kept while it stays still, averaged once it has been still for long enough.
//
// Samples arrive at new chain stamps. The window keeps the trailing samples that stay within max_motion (RMS
// distance from their mean) of each other, and no more than needed to span `duration`; it is complete when it
// holds at least 3 samples spanning `duration`. A gap in tracking (reset()) breaks the window.
//
// The averaged covariance keeps the per-sample covariance whole (its errors, the tip calibration, the
// registration and slowly varying tracker bias, do not average out over a still window) and adds the scatter of
// the mean: C = mean(C_k) + S / n with S the sample covariance of the positions.
#pragma once

#include <deque>
#include <vector>

#include "surgnav/core/time.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

class StillWindow {
 public:
  /// duration (s) > 0, max_motion (m) > 0 (InvalidInputError otherwise).
  StillWindow(double duration, double max_motion);

  /// A sample at a new stamp (m, m^2). Returns true when the window is complete.
  bool add(Stamp stamp, const Vec3& x, const Mat3& C);
  void reset() { window_.clear(); }

  bool complete() const;
  std::size_t size() const { return window_.size(); }
  /// RMS distance of the samples from their mean (m).
  double motionRms() const;
  double span() const { return window_.empty() ? 0.0 : window_.back().stamp - window_.front().stamp; }
  Stamp lastStamp() const { return window_.empty() ? Stamp() : window_.back().stamp; }

  struct Average {
    Vec3 mean = Vec3::Zero();        ///< m
    Mat3 covariance = Mat3::Zero();  ///< m^2
    double motion_rms = 0.0;         ///< m
    std::size_t samples = 0;
    Stamp first_stamp, last_stamp;
  };
  /// The average of the current window (at least 2 samples; InvalidInputError otherwise).
  Average average() const;

 private:
  struct Sample {
    Stamp stamp;
    Vec3 x;
    Mat3 C;
  };
  double spread(Vec3& mean) const;

  double duration_, max_motion_;
  std::deque<Sample> window_;
};

/// The average of transforms T_a_b sampled over a still window (~capture_relation): translation mean, rotation the
/// chordal mean (SVD projection of the mean matrix), covariance (message convention, frame a) the mean of the
/// per-sample covariances (their errors do not average out over a window) plus the scatter of the mean.
struct TransformAverage {
  UncertainTransform mean;
  double translation_spread = 0.0;  ///< RMS |t_k - t_mean| (m)
  double rotation_spread = 0.0;     ///< RMS angle between R_k and the mean (rad)
  std::size_t samples = 0;
};
/// At least 2 samples (InvalidInputError otherwise).
TransformAverage averageTransforms(const std::vector<UncertainTransform>& samples);

}  // namespace surgnav
