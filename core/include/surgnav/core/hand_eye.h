// Robot-world / hand-eye calibration A_i X = Y B_i with covariances (ROS-free; CONVENTIONS.md section 9,
// `~calibrate_hand_eye`).
//
// A robot holds a tracked target. Per pose i: A_i = T_base_hand_i (forward kinematics), B_i = T_sensor_target_i
// (the tracker's measurement of the target). Unknown: X = T_hand_target and Y = T_base_sensor, with
// A_i X = Y B_i = T_base_target_i. Units: metres, radians.
//
// Residual. Per pose E_i = (A_i X)^-1 (Y B_i) = T_target_target'_i (identity for exact data), expressed in the
// TARGET frame: e_i = [phi_i; tau_i] with phi_i = log(R_Ei) (rad) and tau_i = t_Ei (m). Minimised cost
//     F(X, Y) = sum_i w^2 |phi_i|^2 + |tau_i|^2,   w = rotation_weight (m per rad).
// Why the target frame: |tau_i| is the distance between the target origins predicted by the two sides, with no
// lever arm (a base-frame difference A_i X (Y B_i)^-1 adds (I - R) t_base_target, 1.5 mm per mrad at 1.5 m), and
// the measurement noise enters e_i with a pose-independent covariance C: a tracker error B_i Exp(n_B) (right
// perturbation, target frame) gives e_i = n_B exactly; a robot error A_i Exp(n_A) (right perturbation, hand frame)
// gives e_i = -Ad(X^-1) n_A. So C = Sigma_B + Ad(X^-1) Sigma_A Ad(X^-1)^T for every pose, correlations included.
// (Errors that are left perturbations of A_i with a rotation part, i.e. about the robot base, make C pose
// dependent; the shared C is then a first approximation. Measured with the tracker at 1 mrad / 0.3 mm and hand
// poses 0.4-0.8 m from the base: robot rotation noise of 0.2 mrad about the base leaves the predicted variances
// within 4 % of Monte Carlo, 0.5 mrad within 13 %.)
//
// Method.
//  1. Closed-form start (Shah 2013, "Solving the robot-world/hand-eye calibration problem using the Kronecker
//     product", J. Mech. Robot. 5(3)): R_Ai R_X = R_Y R_Bi stacked as [I (x) R_Ai, -(R_Bi^T (x) I)] [vec R_X;
//     vec R_Y] = 0; the null vector (smallest eigenvector of the 18x18 normal matrix) reshaped, its sign fixed
//     by det > 0, each block projected onto SO(3) (SVD); then [R_Ai, -I] [t_X; t_Y] = R_Y t_Bi - t_Ai by linear
//     least squares.
//  2. Levenberg-Marquardt on SE(3) x SE(3) of F, with the perturbations of the core (uncertain_transform.h)
//     X <- X [Exp(alpha), eps], Y <- Y [Exp(beta), gamma], theta = [alpha; eps; beta; gamma], and the exact
//     Jacobian J_i = de_i / dtheta (6 x 12), with M_i = R_X^T R_Ai^T R_Y:
//        dphi/dalpha = -Jl^-1(phi), dtau/dalpha = skew(tau), dtau/deps = -I,
//        dphi/dbeta = Jr^-1(phi) R_Bi^T, dtau/dbeta = -M_i skew(t_Bi), dtau/dgamma = M_i
//     (Jl, Jr the left / right Jacobians of SO(3)); at e_i = 0, J_i = [-I, Ad(B_i^-1)].
//
// Covariance (a sandwich estimator with the residual covariance estimated with exact first-order degrees of
// freedom). With W = diag(w^2 I, I) per pose, P = (sum J_i^T W J_i)^-1 and Q(C) = sum_i J_i^T W C W J_i, the
// estimate's error is dtheta = -P sum J_i^T W n_i, so
//     Cov(theta) = P Q(C) P                                   (valid for any w, the cost's weight being "right"
//                                                              or not),
// and the residuals at the estimate are e = (I - H) n, H = J P J^T W, whose scatter S = sum_i e_i e_i^T has
//     E[S] = L(C) = N C - K C - C K^T + sum_i J_i P Q(C) P J_i^T,   K = sum_i J_i P J_i^T W.
// L is linear in C: C_hat solves L(C_hat) = S, an unbiased estimate of C (to first order) whatever the relative
// size of rotation and translation noise. Two models of C:
//   isotropic  C = blockdiag(s_r^2 I, s_t^2 I) (two variance components, fitted to the traces of S over the
//              rotation and translation blocks: about 3N - 6 degrees of freedom each);
//   full       a shared symmetric 6x6 (21 unknowns: anisotropy and correlations, e.g. a camera's coupled pose
//              errors or a robot's rotation error seen through the lever arm of X); a 6x6 covariance from N
//              residual vectors has only about N - 2 degrees of freedom, so it is noisier.
// residual_model kAuto (default) uses the full model when at least full_covariance_min_poses poses are used AND a
// likelihood-ratio test rejects the isotropic one: isotropy_statistic = nu [tr(M0^-1 S) - log det(M0^-1 S) - 6]
// with M0 = L(C_iso), nu = N - 2 and Bartlett's small-sample factor, ~ chi2(19) under the isotropic model, against
// isotropy_limit = chi2inv(isotropy_confidence, 19). Default confidence 0.99 (36.2): both models are unbiased
// when the noise is isotropic, so a false switch to the full model costs only a noisier covariance, while a
// missed anisotropy misstates it. (The SciKit-Surgery recording: statistic 42.7 at N = 10; its full-model C_hat
// has translation sd 0.28 / 1.13 / 0.33 mm per axis and a rotation-translation correlation of 0.6.)
// Negative eigenvalues of C_hat (sampling noise) are clipped to 0. (Check: with W = C^-1, tr(C^-1 L(C)) = 6N - 12,
// the usual degrees of freedom.) Cov(theta) is reported per transform in the message convention
// (m = [dt; dtheta] in the parent frame: the hand frame for X, the base frame for Y) and jointly (12x12), since
// X and Y are estimated from the same data and are correlated.
// Coverage: the covariance is estimated from the residuals, so a chi-square region built on it covers a little
// less than its nominal level at small N, as a t interval would be wider than a normal one (measured over 1000
// random sets each: 95 % chi2(6) regions cover the true X / Y 0.919 / 0.912 at N = 10 and 0.933 / 0.942 at
// N = 30; with the true C in place of C_hat, 0.95). Use more poses, or widen the region, where it matters.
//
// Gates (DegenerateInputError naming the figure and the limit):
//  - fewer than min_poses poses (default 6: the residual then has 6N - 12 >= 24 degrees of freedom, twice the
//    12 unknowns, which the covariance estimate and the outlier gate need; 3 poses are the bare minimum of the
//    geometry, 2 poses leave X free about the relative rotation axis);
//  - rotation_spread below min_rotation_spread. rotation_spread is the RMS spread of the hand rotations about
//    their SECOND principal axis: sqrt(lambda_2) of the scatter of w_i = log(Rbar^T R_Ai) about their mean, Rbar
//    the chordal mean. AX = YB needs relative rotations about two non-parallel axes; rotations about one axis
//    give lambda_2 = 0, tiny rotations give a small lambda_2. Default 5 deg (RMS about that axis, about a 17 deg
//    range; the errors of X and Y grow as 1 / spread below it); the SciKit-Surgery recording has 12.9 deg, 15 poses
//    turned by up to +-30 deg about each axis about 13 deg;
//  - condition above max_condition. condition = sqrt(lambda_max / lambda_min) of the Jacobi-scaled normal matrix
//    D (J^T W J) D, D = diag(J^T W J)^-1/2 (the 2-norm condition of the column-normalised weighted Jacobian, free
//    of the choice of units). Default 1e3: well-posed sets give 10-60 (the SciKit-Surgery recording 11, simulated
//    fans 14 at a 27 deg spread and 58 at 2 deg), rotations about one axis leave a null direction (the translation
//    of X along the axis against that of Y) and give infinity or > 1e6.
//
// Outliers (reject_outliers). Per pose the rotation and translation residuals are compared with robust scales,
// s_r = median_i |phi_i| / chi3Median() and s_t = median_i |tau_i| / chi3Median() (per-component sigmas: |phi| of
// isotropic Gaussian noise is sigma chi_3); pose i is an outlier when |phi_i| > outlier_sigmas sqrt(3) s_r or
// |tau_i| > outlier_sigmas sqrt(3) s_t (the pivot calibration's rule: distance over the robust RMS distance; the
// default 3 is P(chi2_3 > 27) = 5.9e-6 per block for known sigma). The worst such pose is removed and the fit
// redone (warm start) until none is left; more than a third of the poses rejected is refused
// (DegenerateInputError), and the gates above are re-checked on what is left. Leverage is not corrected for:
// it shrinks each residual by sqrt(1 - h_i) (mean h = 2/N), which matters little for the median-relative gate
// from 10 poses on. Residuals below 1e-9 (rad or m) are never outliers (exact data). Measured on clean simulated
// sets (2000 each): 0.3-0.45 % of the sets lose a pose with isotropic noise (N = 8 and 15), 2.1 % with a
// camera-like anisotropic tracker (depth error 5x the lateral one, N = 20), since |tau| is then heavier tailed
// than sigma chi_3. Five gross outliers among 18 poses are all found; seven (more than a third) are refused.
//
// Bad input (InvalidInputError naming the field and index): sizes that differ, NaN/Inf, a rotation farther than
// rotation_tolerance from orthonormal (smaller deviations, e.g. real trackers' ~1e-4, are projected onto SO(3)),
// options out of range.
#pragma once

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

using Mat12 = Eigen::Matrix<double, 12, 12>;

/// Model of the per-pose residual covariance C (see the header comment).
enum class HandEyeResidualModel {
  kAuto,       ///< full when N >= full_covariance_min_poses and the isotropy test rejects, else isotropic
  kIsotropic,  ///< blockdiag(s_r^2 I, s_t^2 I)
  kFull,       ///< a free symmetric 6x6
};

struct HandEyeProblem {
  std::vector<RigidPose> hand_poses;    ///< A_i = T_base_hand_i (m)
  std::vector<RigidPose> sensor_poses;  ///< B_i = T_sensor_target_i (m)
  /// m per rad: a rotation residual of 1 rad counts as this many metres in the cost (default 100 mm per rad).
  /// It chooses the estimator, not its reported covariance (the sandwich is valid for any weight); the most
  /// efficient weight is sigma_t / sigma_r of the residuals (a warning names it when 10x off).
  double rotation_weight = 0.1;
  bool reject_outliers = true;
  double outlier_sigmas = 3.0;  ///< see the header comment
  std::size_t min_poses = 6;    ///< refused below (before and after outlier rejection); >= 3
  double min_rotation_spread = 5.0 * M_PI / 180.0;  ///< rad, refused below (default 5 deg)
  double max_condition = 1e3;   ///< refused above
  /// Largest max|R^T R - I| of an input rotation; smaller deviations are projected onto SO(3). Default 1e-2.
  double rotation_tolerance = 1e-2;
  HandEyeResidualModel residual_model = HandEyeResidualModel::kAuto;
  /// kAuto considers the full 6x6 model from this many used poses on (nu = N - 2 >= 8 degrees of freedom).
  std::size_t full_covariance_min_poses = 10;
  /// kAuto: the isotropic model is rejected when isotropy_statistic > chi2inv(isotropy_confidence, 19).
  double isotropy_confidence = 0.99;
  int max_iterations = 100;     ///< Levenberg-Marquardt iterations per fit
};

struct HandEyeResult {
  UncertainTransform hand_to_target;   ///< X = T_hand_target, covariance in the message convention (hand frame)
  UncertainTransform base_to_sensor;   ///< Y = T_base_sensor, covariance in the message convention (base frame)
  /// Joint covariance of [m_X; m_Y] = [dt_X, dtheta_X (hand frame); dt_Y, dtheta_Y (base frame)], m^2, rad^2.
  Mat12 joint_covariance = Mat12::Zero();
  /// C_hat: the per-pose residual covariance, [dtau; dphi] in the target frame (message order), m^2, rad^2.
  Mat6 residual_covariance = Mat6::Zero();
  bool full_residual_covariance = false;  ///< which model C_hat is (see the header comment)
  double isotropy_statistic = -1.0;  ///< the likelihood-ratio statistic (-1: not testable, e.g. exact data)
  double isotropy_limit = 0.0;       ///< chi2inv(isotropy_confidence, 19)
  double rotation_residual_rms = 0.0;     ///< rad, RMS over inlier poses of |log R_Ei|
  double translation_residual_rms = 0.0;  ///< m, RMS over inlier poses of |t_Ei|
  double weighted_residual_rms = 0.0;     ///< m, sqrt(F / N_inliers) at the solution
  std::vector<double> rotation_residuals;     ///< rad, |log R_Ei| per input pose (outliers included)
  std::vector<double> translation_residuals;  ///< m, |t_Ei| per input pose (outliers included)
  std::vector<std::size_t> outliers;          ///< indices of the rejected poses, ascending
  double rotation_spread = 0.0;  ///< rad, over the used poses (see the header comment)
  double condition = 0.0;        ///< over the used poses (see the header comment)
  int iterations = 0;            ///< Levenberg-Marquardt iterations, all fits together
  std::vector<std::string> warnings;
};

/// Solves A_i X = Y B_i (see the header comment). Throws InvalidInputError for bad input, DegenerateInputError for
/// too few poses, too little rotation spread, an ill-conditioned set, or more than a third of the poses outliers.
HandEyeResult calibrateHandEye(const HandEyeProblem& problem);

}  // namespace surgnav
