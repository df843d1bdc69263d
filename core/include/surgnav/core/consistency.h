// Catching a wrong error model: redundant estimates of one transform tested against each other (chi-square),
// fused when they agree, and a tracked tip checked against a known landmark (doc/conventions.md section 8,
// "Consistency and verification").
//
// Everything here is in the MESSAGE convention of doc/conventions.md section 3: an estimate (R, t) of T_a_b with
// covariance C over m = [dt; dtheta] (ROS PoseWithCovariance order) means t* = t + dt, R* = Exp(dtheta) R, both
// expressed in the parent frame a. Units: m, rad, m^2, rad^2.
//
// The course notes' relation for the difference of two estimates x and y of one quantity:
//   z = x - y,   C_zz = C_xx - C_xy - C_yx + C_yy   (written C_xx - 2 C_xy + C_yy for scalars),
// with C_xy = E[dx dy^T] the cross-covariance (zero for independent estimates). On SE(3) the difference
// "T_x - T_y" is z = [t_x - t_y; Log(R_x R_y^T)], which to first order is m_x - m_y, so the same relation holds.
//
// Singular covariances (an exact edge, a rotation-only error model) are legitimate, so the quadratic forms use
// the pseudo-inverse of C, with one rule for the null space of C (the directions in which the model says the
// difference is exactly zero):
//   - an eigenvalue lambda_i of C with lambda_i <= kCovarianceRankTolerance * lambda_max (or <= 0) is null;
//   - z^T C^+ z = sum over the other eigenvectors v_i of (v_i^T z)^2 / lambda_i,
//   - plus +inf when z has a component |v_i^T z| > kNullSpaceTolerance along a null eigenvector.
// So two exact estimates that agree have d2 = 0 and two that differ have d2 = +inf (never NaN). No
// regularisation is added: a covariance that is small but not null is used as it is.
#pragma once

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Eigenvalues of a covariance at or below this fraction of its largest are treated as exactly zero.
constexpr double kCovarianceRankTolerance = 1e-12;
/// A component of a discrepancy (m or rad) along a null direction of its covariance larger than this makes
/// d2 = +inf; smaller ones are roundoff (1 pm, 1 prad: far below any measurement, far above the roundoff of
/// transforms within a kilometre).
constexpr double kNullSpaceTolerance = 1e-12;
/// Degrees of freedom of the transform discrepancy test (doc/conventions.md section 8: chi2inv(confidence, 6)).
constexpr int kDiscrepancyDof = 6;

/// z^T C^+ z with the pseudo-inverse and null-space rule of this header: +inf when z leaves the range of C.
/// C must be symmetric positive semi-definite (checked: InvalidInputError naming "discrepancy covariance"), z finite.
double mahalanobisSquared(const Vec6& z, const Mat6& C);

/// The discrepancy of two estimates of one transform T_a_b, and its chi-square test.
struct TransformDiscrepancy {
  /// z = [t_live - t_expected (m); Log(R_live R_expected^T) (rad)], expressed in frame a.
  Vec6 z = Vec6::Zero();
  /// C = C_live - C_xy - C_xy^T + C_expected (message convention, frame a); C_live + C_expected when independent.
  Mat6 covariance = Mat6::Zero();
  /// d2 = z^T C^+ z (pseudo-inverse; +inf when z has a component where C is exactly zero).
  double d2 = 0.0;
  /// chi2inv(confidence, 6).
  double threshold = 0.0;
  double confidence = kDefaultConfidence;
  /// d2 <= threshold.
  bool consistent = true;
  /// |t_live - t_expected| (m).
  double translation_error = 0.0;
  /// |Log(R_live R_expected^T)|, the angle between the two rotations (rad, in [0, pi]).
  double rotation_error = 0.0;
  /// Number of directions in which C is not null (6 unless the error models are singular). With rank < 6,
  /// d2 follows chi2(rank) under agreement, so the 6-dof threshold is conservative (fewer false alarms).
  int rank = 0;
};

/// Tests two INDEPENDENT estimates of T_a_b, live and expected: C = C_live + C_expected.
/// Throws InvalidInputError unless confidence is in (0, 1).
TransformDiscrepancy transformDiscrepancy(const UncertainTransform& T_a_b_live,
                                          const UncertainTransform& T_a_b_expected,
                                          double confidence = kDefaultConfidence);

/// As above for correlated estimates: cross_covariance = C_xy = E[m_live m_expected^T] (message convention,
/// frame a, rows live, columns expected), C = C_live - C_xy - C_xy^T + C_expected. Throws InvalidInputError naming
/// the cross-covariance when it is not finite or the joint 12x12 covariance [C_live C_xy; C_xy^T C_expected] is
/// not positive semi-definite (C_xy larger than the two estimates allow).
TransformDiscrepancy transformDiscrepancy(const UncertainTransform& T_a_b_live,
                                          const UncertainTransform& T_a_b_expected, const Mat6& cross_covariance,
                                          double confidence = kDefaultConfidence);

/// The smallest change s > 0 along `direction` (a 6-vector over [dt; dtheta], normalised here) that a test with
/// covariance C detects at `confidence`: the s at which z = s u has d2 = chi2inv(confidence, 6), that is
///   s = sqrt(chi2inv(confidence, 6) / (u^T C^+ u)),
/// in the units of the direction (m for a pure translation direction, rad for a pure rotation one). 0 when u has
/// a component (> 1e-9) along a null direction of C (the model says that change cannot happen at all).
/// Throws InvalidInputError for a zero or non-finite direction, a bad C (named "detectable change covariance") or
/// confidence.
double smallestDetectableChange(const Mat6& C, const Vec6& direction, double confidence = kDefaultConfidence);
/// The same for the covariance and confidence of a discrepancy test.
double smallestDetectableChange(const TransformDiscrepancy& test, const Vec6& direction);

/// First-order fusion on SE(3) of two INDEPENDENT estimates x = (T1, C1) and y = (T2, C2) of one transform T_a_b
/// (the conditional-Gaussian combination; with C12 = 0 it is the information form C = (C1^-1 + C2^-1)^-1, mean
/// T1 (+) C C2^-1 (T2 (-) T1)). See the correlated overload for the formulas and the singular cases.
UncertainTransform fuseEstimates(const UncertainTransform& T1, const UncertainTransform& T2);

/// First-order fusion of two CORRELATED estimates, cross_covariance = C12 = E[m1 m2^T] (message convention,
/// frame a). Linearised at x = T1, with y - x = T2 (-) T1 = [t2 - t1; Log(R2 R1^T)]:
///   S = C1 - C12 - C12^T + C2          (the covariance of y - x: z = x - y, C_zz = C_xx - 2 C_xy + C_yy)
///   K = (C1 - C12) S^+                 (the gain of the conditional Gaussian of the truth given x and y)
///   d = K (y - x),   t = t1 + d_t,   R = Exp(d_theta) R1
///   C = C1 - K (C1 - C12)^T            (symmetrised; roundoff below zero clipped)
/// S^+ is the pseudo-inverse of this header, so singular covariances work: an exact estimate wins (C1 = 0 gives
/// T1, C2 = 0 gives T2, per direction when only some directions are exact), and the fused covariance is exact in
/// those directions. Two estimates that are both exact in a direction but differ along it (a component of y - x
/// > kNullSpaceTolerance in the null space of S) throw DegenerateInputError with that difference.
/// The fused transform's worst-case bounds are re-derived as kDefaultBoundSigmas sigma of the fused covariance,
/// and it is a new single error source (its correlation with the edges of T1 and T2 is not kept). The result is
/// first order: test agreement with transformDiscrepancy first (fusion of disagreeing estimates is meaningless).
/// Throws InvalidInputError naming the cross-covariance as transformDiscrepancy does.
UncertainTransform fuseEstimates(const UncertainTransform& T1, const UncertainTransform& T2,
                                 const Mat6& cross_covariance);

/// The figures of a landmark verification (the ~verify_point service): a tracked tip measured at a known
/// landmark.
struct LandmarkVerification {
  double distance = 0.0;       ///< |measured - landmark| (m)
  double predicted_rms = 0.0;  ///< sqrt(trace Sigma_measured + landmark_rms^2) (m), the expected distance RMS
  double bound = 0.0;          ///< sqrt(chi2inv(confidence, 3) lambda_max(Sigma_measured + landmark_rms^2/3 I)) (m)
  double confidence = kDefaultConfidence;
  bool consistent = true;      ///< distance <= bound
};

/// The largest landmark_rms a verification takes (m): a landmark known to worse than 1 cm verifies nothing.
constexpr double kMaxLandmarkRms = 0.01;
/// Refuses a landmark_rms outside [0, kMaxLandmarkRms] or a confidence outside (0, 1), naming the field
/// (InvalidInputError): verify_point checks it before it collects.
void checkLandmarkRequest(double landmark_rms, double confidence);

/// Verifies a measured point (position in m and 3x3 covariance in m^2, both in the landmark's frame) against
/// a known landmark position (m) whose own error is isotropic with 3-D RMS landmark_rms (m), covariance
/// (landmark_rms^2 / 3) I, independent of the measurement. The difference then has covariance
/// Sigma_d = Sigma_measured + (landmark_rms^2 / 3) I, and bound is the largest semi-axis of its confidence
/// ellipsoid (a sphere that holds the difference with probability >= confidence; doc/conventions.md section 4).
/// Throws InvalidInputError naming the field: measured, measured covariance, landmark, landmark_rms (NaN, Inf or
/// negative), confidence (outside (0, 1)).
LandmarkVerification verifyLandmark(const Vec3& measured, const Mat3& measured_covariance, const Vec3& landmark,
                                    double landmark_rms, double confidence = kDefaultConfidence);

}  // namespace surgnav
