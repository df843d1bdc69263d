// Paired-point rigid registration with its predicted error (ROS-free).
//
// Given fiducials x_i in the MOVING frame and their measured counterparts y_i in the FIXED frame, find
// T_fixed_moving = [R, t] minimising sum_i w_i |y_i - (R x_i + t)|^2 (metres).
//
// Method: Arun, Huang & Blostein 1987 (SVD of the weighted cross-covariance) with Umeyama's 1991 reflection
// guard S = diag(1, 1, sign(det U det V)), so R is always a proper rotation. With per-fiducial 3x3 FLE
// covariances and `anisotropic_fit`, the SVD result is refined by Gauss-Newton on the Mahalanobis cost
// sum_i r_i^T C_i^-1 r_i (the maximum-likelihood estimate for Gaussian FLE).
//
// Error model (first order, Fitzpatrick, West & Maurer 1998; Danilchenko & Fitzpatrick 2011), in the core's
// internal convention of uncertain_transform.h: T_true = T_est * dT(eta), eta = [alpha; eps] in the MOVING
// (child) frame. Linearising y_i = T_true x_i + e_i, the residual in the moving frame is
//   R^T (y_i - T x_i) = A_i eta + R^T e_i,   A_i = [-skew(x_i)  I]   (x_i in the moving frame).
// - maximum-likelihood fit (anisotropic_fit, or isotropic FLE with weights w_i = 1/sigma_i^2 up to scale):
//     Cov(eta) = H^-1,  H = sum_i A_i^T C_i'^-1 A_i,  C_i' = R^T C_i R;
// - any scalar-weighted SVD fit (the sandwich form, exact to first order for every weighting, including an
//   unweighted fit with anisotropic FLE):
//     Cov(eta) = M^-1 (sum_i w_i^2 A_i^T C_i' A_i) M^-1,  M = sum_i w_i A_i^T A_i.
// The TRE at a target r (moving frame) is x = T r with 3x3 covariance J Cov(eta) J^T, J = R [-skew(r) I]
// (fixed frame, m^2), and tre_rms = sqrt(trace) (doc/conventions.md section 4).
//
// FLE: the caller's `fle_rms` (or `fle_covariances`) when given; otherwise estimated from the residuals
// assuming isotropic, identically distributed FLE: for the unweighted fit <FRE^2> = (1 - 2/N) FLE^2
// (FWM 1998), i.e. FLE^2 = sum_i |r_i|^2 / (N - 2); for a weighted fit the exact first-order expectation
// E sum |r_i|^2 = (FLE^2/3) (3N - 12 + trace(M^-1 S2 M^-1 G)), S2 = sum w_i^2 A_i^T A_i, G = sum A_i^T A_i,
// which reduces to the former for equal weights. The result says which FLE was used.
//
// FLE is the error of y_i - T x_i at the true transform, in the FIXED frame: an error on the moving points
// contributes R C_moving R^T. An isotropic FLE is given as its 3-D RMS (fle_rms^2 = E|e|^2 = 3 sigma^2).
//
// FRE says little about the TRE of one particular registration (Danilchenko & Fitzpatrick 2011): report the
// predicted TRE at the targets as the accuracy figure, FRE only as a fit residual.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Gates and switches of registerPoints(), with their defaults.
struct RegistrationOptions {
  /// Collinear fiducials: refused when the second principal spread (RMS distance along the second principal
  /// axis of the centred fiducials) is below this fraction of the first. Default 1e-4.
  double collinearity_limit = 1e-4;
  /// Coincident fiducials: refused when the first principal spread is below this (m). Default 1e-9 m.
  double coincidence_limit = 1e-9;
  /// Near-symmetric layout warning when two principal spreads differ by less than this fraction of the
  /// larger (the layout's second moments are then nearly rotation-invariant, and mis-paired or swapped
  /// fiducials are hard to detect). Default 0.05.
  double symmetry_warning = 0.05;
  /// With fle_covariances: refine the SVD estimate by Gauss-Newton on sum r_i^T C_i^-1 r_i (ML fit) and
  /// report Cov = H^-1. Without it the fit is the (weighted) SVD and the covariance the sandwich form.
  bool anisotropic_fit = false;
  /// Gauss-Newton iteration limit and step tolerance (|eta|, rad or m) of the anisotropic fit.
  int max_iterations = 50;
  double step_tolerance = 1e-13;
};

/// Input of a paired-point registration. Units: metres.
struct RegistrationProblem {
  std::vector<Vec3> fixed_points;   ///< y_i in the fixed frame (m)
  std::vector<Vec3> moving_points;  ///< x_i in the moving frame (m), paired with fixed_points
  std::vector<double> weights;      ///< optional w_i > 0 (empty = all 1)
  /// Optional isotropic FLE as its 3-D RMS (m): E|e_i|^2 = fle_rms^2. Empty = estimate from FRE.
  std::optional<double> fle_rms;
  /// Optional per-fiducial FLE covariance (m^2, fixed frame). When given it overrides fle_rms.
  std::vector<Mat3> fle_covariances;
  std::vector<Vec3> targets;  ///< targets in the moving frame (m) at which the TRE is predicted
};

/// Which FLE the covariance and TRE were computed with.
enum class FleSource {
  kCallerRms,          ///< the caller's isotropic fle_rms
  kCallerCovariances,  ///< the caller's per-fiducial 3x3 covariances
  kEstimatedFromFre    ///< estimated from the residuals (isotropic, identically distributed)
};
const char* toString(FleSource s);

/// Predicted error at one target.
struct TargetError {
  Vec3 target_moving = Vec3::Zero();  ///< the target as given (m, moving frame)
  Vec3 position_fixed = Vec3::Zero(); ///< T_fixed_moving * target (m)
  Mat3 covariance = Mat3::Zero();     ///< first-order TRE covariance (m^2, fixed frame)
  double tre_rms = 0.0;               ///< sqrt(trace covariance) (m): the predicted RMS TRE
  /// FWM 1998 eq. 46, TRE^2 = FLE^2/N (1 + 1/3 sum_k d_k^2/f_k^2) (m), with the FLE used; NaN unless the fit
  /// is unweighted with isotropic FLE (the assumptions of the formula). Equals tre_rms there.
  double tre_rms_fwm = 0.0;
};

/// Result of registerPoints().
struct RegistrationResult {
  /// T_fixed_moving with the 6x6 covariance of the internal right perturbation eta = [alpha; eps] (moving
  /// frame, rad^2 / m^2). Goes straight into the frame graph as the edge fixed -> moving.
  UncertainTransform T_fixed_moving;
  Mat6 covariance = Mat6::Zero();       ///< the same covariance (internal convention)
  std::vector<Vec3> residuals;          ///< r_i = y_i - T x_i (m, fixed frame), per fiducial
  double fre_rms = 0.0;                 ///< sqrt(1/N sum |r_i|^2) (m): a true, unweighted RMS over points
  double fre_weighted_rms = 0.0;        ///< sqrt(sum w_i |r_i|^2 / sum w_i) (m); equals fre_rms unweighted
  double fle_rms_used = 0.0;            ///< 3-D RMS FLE behind the covariance (m); sqrt(mean trace C_i) for C_i
  double fle_rms_estimated = 0.0;       ///< FLE estimated from the residuals (m), always computed
  FleSource fle_source = FleSource::kEstimatedFromFre;
  std::vector<TargetError> targets;     ///< one per requested target
  Vec3 principal_spreads = Vec3::Zero();///< RMS extent of the moving fiducials along their principal axes (m)
  Mat3 principal_axes = Mat3::Identity();  ///< columns: principal axes (moving frame), largest spread first
  bool reflection_corrected = false;    ///< plain SVD would have returned a reflection (Umeyama guard used)
  int iterations = 0;                   ///< Gauss-Newton iterations (anisotropic fit), else 0
  std::vector<std::string> warnings;    ///< e.g. a near-symmetric layout
};

/// Paired-point registration with FRE, FLE, TRE and covariance. Throws InvalidInputError for mismatched
/// counts, NaN/Inf, bad weights, a bad fle_rms or covariance; DegenerateInputError for fewer than 3 pairs and
/// for coincident or collinear fiducials (the message gives the ratio and the limit).
RegistrationResult registerPoints(const RegistrationProblem& problem,
                                  const RegistrationOptions& options = RegistrationOptions());

/// FWM 1998 eq. 46 at target r (moving frame): sqrt(FLE^2/N (1 + 1/3 sum_k d_k^2/f_k^2)) (m), where d_k is the
/// distance of r from principal axis k of the fiducials and f_k the RMS distance of the fiducials from it.
/// fle_rms is the 3-D RMS FLE (m). Throws DegenerateInputError for fewer than 3 or collinear fiducials.
double predictTreRmsFwm(const std::vector<Vec3>& moving_points, double fle_rms, const Vec3& target_moving);

/// Expected FRE^2 for N fiducials with isotropic 3-D RMS FLE (FWM 1998): (1 - 2/N) FLE^2 (m^2).
double expectedFreSquared(double fle_rms, int n);

}  // namespace surgnav
