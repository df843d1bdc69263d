// Error bounds at a point and for orientation (doc/conventions.md section 4).
//
//   rms        = sqrt(trace Sigma)                        expected RMS error (the literature's TRE)
//   bound(c)   = sqrt(chi2inv(c, 3) * lambda_max(Sigma))   largest semi-axis of the c-confidence ellipsoid;
//                                                          the sphere of that radius holds >= c of the mass
//   worst_case = || c ||_2, c_j = sum_i |J_ji| b_i         linearised worst case over every bounded edge error
#pragma once

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Default confidence of a bound (0.95; chi2inv(0.95, 3) = 7.814728).
constexpr double kDefaultConfidence = 0.95;

/// Chi-square quantile with 3 degrees of freedom: x such that P(chi2_3 <= x) = confidence.
/// Computed by Newton iteration on the closed-form CDF erf(sqrt(x/2)) - sqrt(2x/pi) exp(-x/2).
/// Throws InvalidInputError unless confidence is in (0, 1).
double chi2inv3(double confidence);
/// The 3-dof chi-square CDF.
double chi2cdf3(double x);

/// Largest number of degrees of freedom chi2cdf / chi2inv accept.
constexpr int kChi2MaxDof = 100;

/// Chi-square CDF P(chi2_dof <= x) for dof in [1, kChi2MaxDof] (0 for x <= 0, 1 for x = +inf).
/// It is the regularised lower incomplete gamma P(dof/2, x/2), evaluated with h = x/2, a = dof/2 as
///   for h < a + 1: the series           e^-h sum_{n>=0} h^(a+n) / Gamma(a+n+1)   (no cancellation near 0);
///   otherwise:     1 - Q with the finite upper tail
///                  even dof: Q = e^-h sum_{k < dof/2} h^k / k!
///                  odd dof:  Q = erfc(sqrt h) + e^-h sum_{k < (dof-1)/2} h^(k+1/2) / Gamma(k+3/2).
/// Throws InvalidInputError naming the degrees of freedom or x (NaN) when they are out of range.
double chi2cdf(double x, int dof);

/// Chi-square quantile: x such that P(chi2_dof <= x) = confidence, for dof in [1, kChi2MaxDof].
/// Newton on the CDF (density x^(a-1) e^(-x/2) / (2^a Gamma(a))) kept inside a bisection bracket; for
/// confidence > 0.5 it solves the upper tail Q(x) = 1 - confidence instead, so quantiles near 1 keep their
/// precision. chi2inv(0.95, 6) = 12.591587, chi2inv(0.95, 3) = chi2inv3(0.95) = 7.814728.
/// Throws InvalidInputError unless confidence is in (0, 1) and dof in [1, kChi2MaxDof].
double chi2inv(double confidence, int dof);

/// The chi-square quantile for any dof >= 1: chi2inv for dof <= kChi2MaxDof, above it the Wilson-Hilferty
/// approximation dof (1 - 2/(9 dof) + z sqrt(2/(9 dof)))^3 with z the normal quantile (relative error below 1e-3
/// from dof 100 on). For the plausibility rules, whose residual sums have 3N - 6 degrees of freedom for N points.
double chi2invAnyDof(double confidence, int dof);

/// The three figures for one 3-vector error (position in m, or orientation in rad).
struct ErrorFigures {
  double rms = 0.0;         ///< sqrt(trace Sigma)
  double bound = 0.0;       ///< sqrt(chi2inv(confidence, 3) * lambda_max(Sigma))
  double worst_case = 0.0;  ///< || per-axis linearised worst case ||_2
  double confidence = kDefaultConfidence;
};

double rmsError(const Mat3& Sigma);
/// The largest eigenvalue of the symmetric part of a 3x3 matrix: closed form (Eigen's computeDirect arithmetic)
/// with a refinement where the two largest nearly coincide; accurate to ~eps * |S|, no allocation, no iteration.
double largestSymmetricEigenvalue(const Mat3& S);
double confidenceBound(const Mat3& Sigma, double confidence);
ErrorFigures errorFigures(const Mat3& Sigma, const Vec3& worst_case_axes, double confidence);

/// The confidence ellipsoid of a 3-D error: semi-axes sqrt(chi2inv(c, 3) lambda_i) along the eigenvectors of
/// Sigma (the RViz ellipsoid of ~markers; its largest semi-axis is `bound`).
struct ConfidenceEllipsoid {
  Mat3 axes = Mat3::Identity();      ///< columns: the principal axes, a proper rotation (det +1)
  Vec3 semi_axes = Vec3::Zero();     ///< along those columns (m or rad), ascending
};
ConfidenceEllipsoid confidenceEllipsoid(const Mat3& Sigma, double confidence);

/// Everything a query reports at a point q (given in the source frame) of T_target_source.
struct PointErrorReport {
  UncertainPoint point;     ///< the point in the target frame, its covariance and per-axis worst case
  ErrorFigures position;    ///< m
  ErrorFigures orientation; ///< rad, of the transform's rotation (dtheta in the target frame)
};

/// Error report of T_target_source at q_source (m) for a confidence in (0, 1).
PointErrorReport pointErrorReport(const UncertainTransform& T_target_source, const Vec3& q_source,
                                  double confidence = kDefaultConfidence);
/// As above for a point that is itself uncertain, with covariance Sigma_q (m^2, source frame; an ultrasound pixel's
/// spacing and beam-thickness error, independent of the chain): the point covariance gains R Sigma_q R^T and the
/// per-axis worst case |R| (bound_sigmas sqrt(diag Sigma_q)).
PointErrorReport pointErrorReport(const UncertainTransform& T_target_source, const Vec3& q_source, const Mat3& Sigma_q,
                                  double bound_sigmas, double confidence);

}  // namespace surgnav
