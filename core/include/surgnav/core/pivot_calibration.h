// Pivot calibration of a tracked pointer (ROS-free).
//
// Poses T_tracker_tool,k = [R_k, p_k] are recorded while the tip rests in a fixed divot. The tip offset
// b_tip (tool frame) and the pivot point b_post (tracker frame) satisfy R_k b_tip + p_k = b_post, i.e. the
// stacked least squares of the course notes
//     [R_k  -I] [b_tip; b_post] = -p_k,   k = 1..N   (A x = c, A is 3N x 6).
// Solved by eliminating b_post = mean_k (R_k b_tip + p_k) and a Householder QR of the centred 3N x 3 system
// (R_k - Rbar) b_tip = -(p_k - pbar); the same minimiser as the full system, O(N).
//
// Statistics (all in metres):
//   per-pose residual r_k = R_k b_tip + p_k - b_post (tracker frame);
//   residual_rms        = sqrt(1/N sum |r_k|^2): RMS DISTANCE of the per-pose tip from the pivot point;
//   residual_rms_axes   = per tracker axis, sqrt(1/N sum r_k,j^2);
//   residual_rms_component = sqrt(1/(3N) sum |r_k|^2) = residual_rms / sqrt(3): RMS of one component;
//   sigma_hat^2         = sum |r_k|^2 / (3N - 6), covariance = sigma_hat^2 (A^T A)^-1 (6x6: tip, post).
// condition_number = sqrt(lambda_max / lambda_min) of A^T A = N [I, -Rbar^T; -Rbar, I], the 2-norm condition
// number of the stacked A (dimensionless). It is infinite for a static set and for rotation about one axis.
// angular_spread = rotation angle between the two most different orientations, found by a two-sweep
// farthest-point search (the pose farthest from the chordal mean, then the pose farthest from that one);
// a lower bound of the exact diameter of the set, equal to it for the usual fan of pivot poses.
//
// Outlier rejection (reject_outliers, default on). The gate compares each pose's leverage-standardised residual
// with a robust noise scale, and iterates:
//   H_kk = A_k (A^T A)^-1 A_k^T, A_k = [R_k  -I]   (3x3 leverage block of pose k; Cov(r_k) = sigma^2 (I - H_kk)),
//   s_k  = sqrt(r_k^T (I - H_kk)^-1 r_k)           (m; for clean isotropic Gaussian noise s_k / sigma ~ chi_3),
//   sigma_rob = median_k(s_k) / chi3Median()       (m, per component; chi3Median() = 1.5381722...),
//   pose k is an outlier when s_k > outlier_sigmas * sqrt(3) * sigma_rob (and s_k > outlier_min_distance);
// the outliers are dropped, the fit is redone (and min_poses, the spread and the condition number re-checked,
// so a set left too small is refused with a message saying how many were rejected), until none is found or
// max_outlier_iterations refits were made. sqrt(3) sigma_rob is the robust RMS distance, so outlier_sigmas keeps
// its meaning (distance / RMS distance); the default 3 is s_k > 5.196 sigma, P(chi2_3 > 27) = 5.9e-6 per pose
// when sigma is known.
// Why: the former scale (residual_rms, the RMS over all poses) contains the outlier itself, and
// |r_k| <= sqrt(N) residual_rms always, so at N = 10 the ratio can never exceed sqrt(10) = 3.16 and a 200 mm
// outlier with 0.2 mm noise was never rejected (tip off by up to 35 mm). The median is not moved by fewer
// than half the poses being outliers; s_k rather than |r_k| because at small N the fit absorbs a fraction
// h_k of each pose's own error (mean trace H_kk = 6/N: 0.6 at N = 10), which would both hide outliers and
// bias the median low (false rejections).
// Measured by simulation (fixed seeds; 0.2 mm per-component noise, fans of +-0.2 to +-0.6 rad per axis,
// 20000 sets for N <= 30, 5000 for N = 50, 100, 1000 for N = 300, 1000; the test repeats it with other seeds):
// clean data loses a good pose with probability <= 2.5e-4 per pose (1.5-2.5e-4 at N = 10..15, 5e-5 at 30,
// 1-2e-5 at 50-100, 6e-6 at 300-1000, the known-sigma rate) and a set loses any pose with probability
// <= 0.6 % (0.15-0.25 % at N = 10..300, 0.6 % at N = 1000); the mean sigma_rob is within 1 % of sigma.
// One outlier in a random direction is rejected with probability 0.68 / 0.97 / >= 0.998 at 8 / 12 / >= 20
// sigma for N = 10, 0.82 / >= 0.996 at 8 / >= 12 sigma for N = 12, 0.91 / 1 for N = 15 and 0.986 / 1 for
// N = 30 (two or three outliers at N = 30: >= 0.957 at 8 sigma, 1 from 12 sigma); an outlier below about
// 8 sigma that stays in moves the tip by less than its reported bound in about 99 % of the sets. Limits: an
// outlier along a direction in which its pose has leverage near 1 is scaled by sqrt(1 - h) and can stay
// hidden (a warning names max_leverage above leverage_warning; at N = 10 the largest seen was 0.86); half or
// more of the poses corrupted breaks the median; anisotropic tracker noise makes s_k / sigma heavier tailed
// than chi_3 and the gate rejects more clean poses (Gaussian, per-axis sd 1 : 1 : 3: about 5e-3 per pose;
// 0.6 : 1.4 : 1.8 as in the scikit-surgery recording: 3.5e-4). Real recordings have heavier tails still: the
// IGSTK 600-pose set loses 42 poses (25 with the former gate), the scikit-surgery 1151-pose set 64 (41).
//
// A low residual does not mean a good calibration (it stays near the tracker noise whatever the spread):
// the gates are the angular spread and the condition number; tip_covariance is the accuracy figure.
#pragma once

#include <atomic>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

#include "surgnav/core/time.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {


/// Gates of pivotCalibration(), with their defaults.
struct PivotCalibrationOptions {
  int min_poses = 10;                         ///< refused below this many input poses
  /// Refused below this many poses left after outlier rejection. Default 8: a set at the minimum of 10 poses
  /// may lose up to two outliers (the fit of 8 poses keeps 18 degrees of freedom for 6 unknowns).
  int min_poses_after_rejection = 8;
  double min_angular_spread = 15.0 * M_PI / 180.0;  ///< rad; refused below (default 15 deg)
  double max_condition_number = 100.0;        ///< refused above (cond of the stacked A); default 100
  bool reject_outliers = true;                ///< iterative refit dropping poses beyond outlier_sigmas
  /// A pose is an outlier when its leverage-standardised residual s_k exceeds outlier_sigmas times the robust
  /// RMS distance sqrt(3) * median(s_k) / chi3Median() (see the header comment for the rule and measured
  /// false-rejection rates). Default 3 (5.2 sigma per component: 5.9e-6 of good poses when sigma is known).
  double outlier_sigmas = 3.0;
  int max_outlier_iterations = 10;            ///< refits at most this many times
  /// Standardised distances below this (m) are never outliers (exact or rounding-level data). Default 1e-9.
  double outlier_min_distance = 1e-9;
  /// A warning is added when a used pose has leverage lambda_max(H_kk) above this. Default 0.8.
  double leverage_warning = 0.8;
  /// Input rotations deviating from orthonormal by more than this (max |R^T R - I|) are refused; smaller
  /// deviations (real trackers: ~5e-4) are removed by SVD projection. Default 1e-2.
  double rotation_tolerance = 1e-2;
};

struct PivotCalibrationResult {
  Vec3 tip_offset = Vec3::Zero();     ///< b_tip (m, tool frame)
  Vec3 pivot_point = Vec3::Zero();    ///< b_post (m, tracker frame)
  Mat6 covariance = Mat6::Zero();     ///< sigma_hat^2 (A^T A)^-1 over [b_tip; b_post] (m^2)
  Mat3 tip_covariance = Mat3::Zero();   ///< top-left block (m^2, tool frame)
  Mat3 pivot_covariance = Mat3::Zero(); ///< bottom-right block (m^2, tracker frame)
  double residual_rms = 0.0;          ///< RMS distance of the per-pose tip from the pivot point (m)
  Vec3 residual_rms_axes = Vec3::Zero();  ///< RMS per tracker axis x, y, z (m)
  double residual_rms_component = 0.0;    ///< RMS of a single component = residual_rms / sqrt(3) (m)
  double sigma_hat = 0.0;             ///< sqrt(sum |r_k|^2 / (3N - 6)) (m, per component)
  double condition_number = 0.0;      ///< of the stacked A over the used poses
  double angular_spread = 0.0;        ///< rad, over the used poses
  int poses_used = 0;
  int poses_rejected = 0;
  int outlier_iterations = 0;         ///< refits performed by the outlier rejection
  std::vector<bool> used;             ///< per input pose: kept (true) or rejected as an outlier
  std::vector<double> residual_distances;  ///< |r_k| (m) per input pose, against the final fit
  /// s_k = sqrt(r_k^T (I - H_kk)^-1 r_k) (m) per input pose against the final fit (0 for rejected poses).
  std::vector<double> standardized_residuals;
  double robust_sigma = 0.0;          ///< median(s_k) / chi3Median() over the used poses (m, per component)
  double max_leverage = 0.0;          ///< max over used poses of lambda_max(H_kk) (dimensionless, < 1)
  std::vector<std::string> warnings;
};

/// Pivot calibration with outlier rejection, gates and covariance. Throws InvalidInputError for NaN/Inf or a
/// non-rotation; DegenerateInputError for too few poses, a static or near-static set (angular spread below
/// the gate), or an ill-conditioned set (condition number above the gate), before and after outlier
/// rejection; each message gives the number and the limit.
PivotCalibrationResult pivotCalibration(const std::vector<RigidPose>& T_tracker_tool,
                                        const PivotCalibrationOptions& options = PivotCalibrationOptions());

/// Median of the chi distribution with 3 degrees of freedom, sqrt of the chi-square(3) median (1.5381722...),
/// computed once by Newton's method on its CDF erf(x / sqrt 2) - sqrt(2 / pi) x exp(-x^2 / 2) = 1/2.
double chi3Median();

/// A live pivot collection: the tool's accepted tracker poses between START and STOP (thread-safe; the tracker
/// thread adds, services start, read and stop). At most max_poses are kept (the oldest are dropped, counted).
class PivotCollector {
 public:
  static constexpr std::size_t kDefaultMaxPoses = 100000;
  static constexpr double kDefaultMaxDuration = 300.0;  ///< s: a collection nobody stops stops itself
  explicit PivotCollector(std::size_t max_poses = kDefaultMaxPoses, double max_duration = kDefaultMaxDuration)
      : max_poses_(max_poses), max_duration_(max_duration) {}

  /// Starts collecting poses of `tool`; InvalidInputError when a collection is already running.
  void start(const std::string& tool);
  /// Adds a pose when a collection of `tool` is running (cheap no-op otherwise). A ring: beyond max_poses the
  /// oldest goes, in O(1) on the tracker thread. A pose stamped more than max_duration after the first stops the
  /// collection (expired(); STOP_AND_SOLVE still returns what it holds). stamp 0: no time rule.
  void add(const std::string& tool, const RigidPose& T_tracker_tool, Stamp stamp = Stamp());
  /// The running collection stopped itself at max_duration.
  bool expired() const;
  /// The poses so far, leaving the collection running; InvalidInputError when none of `tool` is running.
  std::vector<RigidPose> snapshot(const std::string& tool) const;
  /// Stops and returns the poses; InvalidInputError when none of `tool` is running.
  std::vector<RigidPose> stop(const std::string& tool);
  bool running() const;
  std::size_t dropped() const;

 private:
  void requireRunning(const std::string& tool) const;
  mutable std::mutex mutex_;
  std::size_t max_poses_;
  double max_duration_;
  Stamp first_;
  bool expired_ = false;
  std::atomic<bool> running_{false};  // read without the lock by add() (the tracker thread, per sample)
  std::string tool_;
  std::deque<RigidPose> poses_;
  std::size_t dropped_ = 0;
};

/// The static edge tool -> tip from a calibration: T_tool_tip = [I, tip_offset] carrying the tip covariance
/// (internal eta = [alpha; eps] with alpha exactly 0, eps covariance = tip_covariance).
UncertainTransform tipTransform(const PivotCalibrationResult& calibration);

}  // namespace surgnav
