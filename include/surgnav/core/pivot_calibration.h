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
// A low residual does not mean a good calibration (it stays near the tracker noise whatever the spread):
// the gates are the angular spread and the condition number; tip_covariance is the accuracy figure.
#pragma once

#include <string>
#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// One tracked pose T_tracker_tool: R (orthonormal up to rotation_tolerance) and p (m).
struct ToolPose {
  Mat3 R = Mat3::Identity();
  Vec3 p = Vec3::Zero();
};

/// Gates of pivotCalibration(), with their defaults.
struct PivotCalibrationOptions {
  int min_poses = 10;                         ///< refused below this many (used) poses
  double min_angular_spread = 15.0 * M_PI / 180.0;  ///< rad; refused below (default 15 deg)
  double max_condition_number = 100.0;        ///< refused above (cond of the stacked A); default 100
  bool reject_outliers = true;                ///< iterative refit dropping poses beyond outlier_sigmas
  /// A pose is an outlier when |r_k| > outlier_sigmas * residual_rms (the RMS distance). With Gaussian
  /// isotropic noise |r_k|^2 / residual_rms^2 ~ chi2_3 / 3, so 3 drops about 6e-6 of good poses. Default 3.
  double outlier_sigmas = 3.0;
  int max_outlier_iterations = 10;            ///< refits at most this many times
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
  std::vector<std::string> warnings;
};

/// Pivot calibration with outlier rejection, gates and covariance. Throws InvalidInputError for NaN/Inf or a
/// non-rotation; DegenerateInputError for too few poses, a static or near-static set (angular spread below
/// the gate), or an ill-conditioned set (condition number above the gate), before and after outlier
/// rejection; each message gives the number and the limit.
PivotCalibrationResult pivotCalibration(const std::vector<ToolPose>& T_tracker_tool,
                                        const PivotCalibrationOptions& options = PivotCalibrationOptions());

/// The static edge tool -> tip from a calibration: T_tool_tip = [I, tip_offset] carrying the tip covariance
/// (internal eta = [alpha; eps] with alpha exactly 0, eps covariance = tip_covariance).
UncertainTransform tipTransform(const PivotCalibrationResult& calibration);

}  // namespace surgnav
