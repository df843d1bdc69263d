// Ultrasound probe calibration: image pixels -> probe marker (ROS-free; CONVENTIONS.md section 9,
// ~calibrate_us_probe).
//
// Image frame: origin at pixel (0, 0), x along columns (u), y along rows (v), z = x cross y, out of plane.
// Pixel (u, v) is the point S (u, v, 0) of the image frame, S = diag(sx, sy, 1), sx, sy in m/pixel. Observation i:
//     target_i = T_ref_probe_i * T_probe_image * S * (u_i, v_i, 0)
// with T_ref_probe_i the tracked probe pose (given) and target_i either given (in the reference frame) or one
// fixed unknown point P (a cross-wire or point-target phantom imaged from many probe poses), estimated too.
// Unknowns: T_probe_image = [R, t] and (sx, sy): 8 parameters, 11 with P.
//
// Residual (what is minimised). Each target is mapped into the image frame,
//     y_i = R^T (T_ref_probe_i^-1 target_i - t),     e_i = y_i - S (u_i, v_i, 0)   (m, image frame),
// and whitened per axis, r_i = (e_x / sigma_x, e_y / sigma_y, e_z / sigma_z); Levenberg-Marquardt minimises
// sum |r_i|^2 over the inliers:
//   elevation_sigma > 0: sigma_x = sx pixel_sigma, sigma_y = sy pixel_sigma with the spacing being estimated, so
//                        the in-plane terms are the reprojection errors in pixels, (y_x / sx - u_i) / pixel_sigma,
//                        and sigma_z = elevation_sigma (the target's offset from the image plane, beam thickness).
//                        For Gaussian pixel noise and elevation offsets r_i ~ N(0, I): the maximum-likelihood fit.
//                        (The spacing's effect on the whitening is differentiated, d r_x / d sx gains -r_x / sx: with
//                        the whitening frozen and refreshed between passes instead, a few gross outliers could drive
//                        a spacing towards 0, which inflates the weight of that axis's residuals.)
//   elevation_sigma = 0: sigma_x = sigma_y = sigma_z = pixel_sigma (sx + sy) / 2 with (sx + sy) taken from the
//                        linear start and held: one common scale, so the fit is plain 3-D least squares in metres
//                        (|e_i| is the 3-D distance |model - target|, PLUS's error); sigma_hat is reported against the
//                        final spacing.
// Perturbation (the public message convention, parent frame = probe): t* = t + dt, R* = Exp(dtheta) R,
// s* = s + ds, P* = P + dP; the Jacobian blocks of e_i are
//     de/ddt = -R^T,  de/ddtheta = R^T skew(p_i - t),  de/ddsx = -(u_i, 0, 0),  de/ddsy = -(0, v_i, 0),
//     de/ddP = R^T R_ref_probe_i^T,      p_i = T_ref_probe_i^-1 target_i (probe frame).
// LM: (J^T J + lambda diag(J^T J)) d = -J^T r, a step accepted when it lowers the cost (lambda / 10, else x 10);
// converged when the step changes the residuals by less than 1e-9 of the stated noise, the relative decrease is
// below 1e-14, or no descent is left (lambda above 1e8).
//
// Closed-form start (linear least squares):
//   targets:     p_i = u_i a + v_i b + t, linear in a = sx r1, b = sy r2 and t (three n x 3 solves);
//   fixed point: R_i (u_i a + v_i b + t) + t_i = P, linear in a, b, t, P (one 3n x 12 solve, Householder QR with
//                column pivoting on the column-scaled system);
// then sx = |a|, sy = |b| and R the nearest rotation (SVD) to [a/|a|, b/|b|, a x b / |a x b|].
//
// Covariance (first order): Sigma = sigma_hat^2 (J^T J)^-1 over the inliers, J the whitened Jacobian,
// sigma_hat^2 = sum |r_i|^2 / (3 n - p) (p = 8 or 11). The stated sigmas fix only the ratios between the axes;
// the overall scale comes from the residuals (sigma_hat = 1 when the stated noise is right). The unknown point is
// marginalised out (the 8 x 8 block of the inverse); its own 3 x 3 block is point_covariance.
//
// Outliers (reject_outliers): per observation the leverage-standardised residual
//     s_i = sqrt(r_i^T (I - H_ii)^-1 r_i),  H_ii = J_i (J^T J)^-1 J_i^T   (I + H_ii for an observation left out),
// robust scale sigma_rob = median_inliers(s_i) / chi3Median() (pivot_calibration.h), and observation i is an
// outlier when s_i > outlier_sigmas sqrt(3) sigma_rob (and its 3-D residual is above 1e-9 m): outlier_sigmas is a
// distance over the robust RMS distance, as in pivotCalibration (3 -> 5.2 sigma per axis, 6e-6 of clean
// observations for Gaussian noise). The gate is applied to every observation (a rejected one may come back),
// the fit redone from the previous estimate, until the set no longer changes (at most 10 rounds). More than half
// rejected is refused.
// Measured by simulation (the simulator of test_us_calibration, 40 observations, 1 px + 0.5 mm noise, outliers of
// 20-100 px in random directions, 50 sets each): clean data lose about 2e-5 of the observations; with targets, 4 to
// 16 outliers of 40 are found exactly in every set (19 of 40: 88 %), with the unknown point in 98 % of the sets (4 to
// 12 of 40) and 94 % (16 of 40), and the truth is then inside the result's own 99.9 % ellipsoid (8 dof) every time.
// Limits: a majority of outliers breaks the median (no estimator can tell them from the inliers without a trusted
// noise level): such sets are refused when the gate rejects more than half, and otherwise come back with sigma_hat
// well above 1 and the warning "the residuals are ... times the stated noise", which a store must not ignore.
//
// Degeneracy (DegenerateInputError, the message names what is missing), checked on all observations and again on
// the inliers:
//   - too few observations: fewer than kUsMinObservationsTargets (6) with targets, kUsMinObservationsPoint (8)
//     with the unknown point (at least twice as many equations as unknowns);
//   - pixels coincident (spread below kUsMinPixelSpread px) or collinear (second principal spread below
//     min_pixel_spread_ratio of the first): the spacing across the line is unobservable;
//   - unknown point only: probe rotation spread (RMS rotation angle about the principal axes of
//     log(Rmean^T R_i), probe frame) about the SECOND axis below min_rotation_spread: a probe that only translates,
//     or rotates about one axis n, leaves the point and the image offset along n inseparable;
//   - otherwise, the condition number of the scaled normal matrix D^-1/2 J^T J D^-1/2 (D = diag(J^T J), so
//     the figure does not depend on units), at the start and at the solution, above max_condition: the message
//     gives the least determined parameter combination (the eigenvector of the smallest eigenvalue). Measured:
//     1.2e3-1.9e3 for the simulated +-30 deg sweeps, 352 for PLUS's fCal data, 1e4-3e4 at the collinearity gate,
//     2.4e4 for a fixed point seen from +-2 deg, 1e5 for pixels 2 % off a line; exact degeneracies give > 1e14;
//   - a pixel scale the linear start cannot find (below 1e-9 m/px, or sx / sy beyond 1e4: targets that do not
//     move with the pixels).
// InvalidInputError for NaN/Inf, mismatched sizes, a non-rotation (max |R^T R - I| above 1e-2; smaller deviations,
// as real trackers give, are projected away by SVD), non-positive pixel_sigma, negative elevation_sigma, or an
// option out of range; the message names the field and index.
#pragma once

#include <cmath>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/types.h"

namespace surgnav {

constexpr int kUsMinObservationsTargets = 6;
constexpr int kUsMinObservationsPoint = 8;
/// px: pixels whose first principal spread is below this are coincident.
constexpr double kUsMinPixelSpread = 1.0;

/// The calibration problem: observation i is pixels[i] seen with the probe at probe_poses[i].
struct UsCalibrationProblem {
  std::vector<Eigen::Vector2d> pixels;  ///< (u, v), pixels (column, row; origin pixel (0, 0))
  std::vector<RigidPose> probe_poses;   ///< T_ref_probe_i (m)
  std::vector<Vec3> targets;            ///< in the reference frame (m), one per pixel; empty = one fixed unknown point
  double pixel_sigma = 1.0;             ///< px, in-plane localisation noise (standard deviation per axis), > 0
  /// m, out-of-plane (beam thickness) standard deviation; 0 = isotropic with the in-plane error in metres
  /// (pixel_sigma (sx + sy) / 2 on all three axes: plain 3-D least squares).
  double elevation_sigma = 0.0;
  bool reject_outliers = true;  ///< iteratively drop observations beyond the robust gate and refit
  double outlier_sigmas = 3.0;  ///< gate: s_i > outlier_sigmas sqrt(3) sigma_rob (see the header comment), > 0
  int max_iterations = 100;     ///< Levenberg-Marquardt iterations per fit, >= 1
  /// rad, RMS; with the unknown point the probe rotation spread about its second principal axis must reach this.
  double min_rotation_spread = 5.0 * M_PI / 180.0;
  /// Pixels are collinear when their second principal spread is below this fraction of the first.
  double min_pixel_spread_ratio = 0.05;
  /// Refused above this condition number of the scaled normal matrix (lambda_max / lambda_min), > 1. The default
  /// refuses only numerically degenerate sets: weak but determined data show in the covariance instead.
  double max_condition = 1e8;
};

struct UsCalibrationResult {
  RigidPose T_probe_image;                                  ///< rigid (m); the pixel scale is pixel_spacing
  Eigen::Vector2d pixel_spacing = Eigen::Vector2d::Zero();  ///< (sx, sy), m/pixel
  /// Row-major over [dx dy dz drx dry drz dsx dsy] (m, rad, m/pixel): the rigid part in the message convention in
  /// the PROBE frame (t* = t + dt, R* = Exp(dtheta) R); the unknown point (if any) marginalised out.
  Eigen::Matrix<double, 8, 8> covariance = Eigen::Matrix<double, 8, 8>::Zero();
  std::optional<Vec3> point;             ///< the estimated fixed point (no targets), reference frame (m)
  Mat3 point_covariance = Mat3::Zero();  ///< its covariance (m^2); zero with targets
  double residual_rms = 0.0;             ///< m, RMS 3-D distance |model - target| over the inliers
  std::vector<double> residuals;         ///< m, |model - target| per observation (all, outliers included)
  std::vector<std::size_t> outliers;     ///< indices rejected, ascending
  double condition = 0.0;                ///< of the scaled normal matrix at the solution (the degeneracy figure)
  /// sqrt(sum |r_i|^2 / (3 n - p)) over the inliers: the residuals' scale over the stated noise (1 = as stated; a
  /// warning when above 3 or below 1/3).
  double sigma_hat = 0.0;
  /// rad, RMS probe rotation about the principal axes (descending) over the inliers (probe frame).
  Vec3 rotation_spread = Vec3::Zero();
  Eigen::Vector2d pixel_spread = Eigen::Vector2d::Zero();  ///< px, principal spreads of the inlier pixels
  int iterations = 0;  ///< Levenberg-Marquardt iterations over the fit and every refit
  std::vector<std::string> warnings;
};

/// Solves the calibration (see the header comment). Throws InvalidInputError / DegenerateInputError as described
/// there; never returns NaN.
UsCalibrationResult calibrateUsProbe(const UsCalibrationProblem& problem);

/// The point of pixel (u, v) in the probe frame: T_probe_image * S (u, v, 0) (m).
Vec3 usPixelToProbe(const RigidPose& T_probe_image, const Eigen::Vector2d& pixel_spacing, const Eigen::Vector2d& pixel);

/// The point of pixel (u, v) in the reference frame: T_ref_probe * T_probe_image * S (u, v, 0) (m).
Vec3 usPixelToReference(const RigidPose& T_ref_probe, const RigidPose& T_probe_image,
                        const Eigen::Vector2d& pixel_spacing, const Eigen::Vector2d& pixel);

/// The covariance (m^2, probe frame) of usPixelToProbe(result, pixel) from the calibration's 8 x 8 covariance:
/// J Sigma J^T with J = [I, -skew(R S q), R e_x u, R e_y v] over [dt dtheta dsx dsy]. The image's elevation
/// uncertainty (beam thickness) is not included.
Mat3 usPixelCovarianceInProbe(const UsCalibrationResult& result, const Eigen::Vector2d& pixel);

/// PLUS's ImageToProbe style: the 4 x 4 matrix taking homogeneous pixels (u, v, w, 1) to the probe frame (m), the
/// pixel scale folded into the 3 x 3 block: columns R e_x sx, R e_y sy, R e_z (sx + sy) / 2 (PLUS gives the
/// out-of-plane axis the mean scale), t.
Eigen::Matrix4d usImageToProbeMatrix(const RigidPose& T_probe_image, const Eigen::Vector2d& pixel_spacing);

}  // namespace surgnav
