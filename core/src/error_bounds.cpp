#include "surgnav/core/error_bounds.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"

namespace surgnav {

double chi2cdf3(double x) {
  if (x <= 0.0) return 0.0;
  return std::erf(std::sqrt(0.5 * x)) - std::sqrt(2.0 * x / M_PI) * std::exp(-0.5 * x);
}

namespace {
double chi2inv3Uncached(double confidence);
}  // namespace

double chi2inv3(double confidence) {
  // Queries ask for the same confidence again and again (watches at tracker rate): remember the last one
  // per thread, so the Newton iteration runs once per confidence, not once per query.
  static const double kQuantileAtDefault = chi2inv3Uncached(kDefaultConfidence);
  if (confidence == kDefaultConfidence) return kQuantileAtDefault;
  thread_local double last_confidence __attribute__((tls_model("initial-exec"))) = -1.0;
  thread_local double last_quantile __attribute__((tls_model("initial-exec"))) = 0.0;
  if (confidence != last_confidence) {
    last_quantile = chi2inv3Uncached(confidence);
    last_confidence = confidence;
  }
  return last_quantile;
}

namespace {
double chi2inv3Uncached(double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0)) {
    std::ostringstream s;
    s << "confidence must be in (0, 1), got " << confidence;
    throw InvalidInputError(s.str());
  }
  // Newton on F(x) - c with the density f(x) = sqrt(x / (2 pi)) exp(-x/2), kept inside a bisection bracket.
  double lo = 0.0, hi = 1.0;
  while (chi2cdf3(hi) < confidence) hi *= 2.0;
  double x = 0.5 * (lo + hi);
  for (int i = 0; i < 200; ++i) {
    const double F = chi2cdf3(x) - confidence;
    if (F < 0.0) lo = x; else hi = x;
    const double f = std::sqrt(x / (2.0 * M_PI)) * std::exp(-0.5 * x);
    double next = (f > 0.0) ? x - F / f : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - x) <= 1e-14 * std::max(1.0, x)) return next;
    x = next;
  }
  return x;
}
}  // namespace

namespace {

void checkDof(int dof) {
  if (dof < 1 || dof > kChi2MaxDof) {
    std::ostringstream s;
    s << "chi-square degrees of freedom must be in [1, " << kChi2MaxDof << "], got " << dof;
    throw InvalidInputError(s.str());
  }
}

// Both tails of the chi-square distribution at x > 0 (h = x/2, a = dof/2): the one computed directly is
// accurate to a few ulps; the other is its complement.
struct Chi2Tails {
  double lower;  // P(chi2_dof <= x)
  double upper;  // Q = 1 - P
};

Chi2Tails chi2Tails(double x, int dof) {
  const double h = 0.5 * x;
  const double a = 0.5 * dof;
  if (h < a + 1.0) {
    // P(a, h) = e^-h h^a / Gamma(a+1) * (1 + h/(a+1) + h^2/((a+1)(a+2)) + ...): every term positive, the
    // ratio of successive terms h/(a+n+1) < 1 and falling. Gamma(a+1) <= Gamma(51): tgamma is exact enough
    // and (unlike lgamma) touches no global state.
    double term = std::exp(-h + a * std::log(h) - std::log(std::tgamma(a + 1.0)));
    double sum = term;
    for (int n = 1; n < 2000 && term > 1e-17 * sum; ++n) {
      term *= h / (a + n);
      sum += term;
    }
    const double lower = std::min(sum, 1.0);
    return {lower, 1.0 - lower};
  }
  // Upper tail in closed form. e^-h underflows only for h > 745, where Q < 1e-200 for dof <= 100.
  double upper = 0.0;
  if (dof % 2 == 0) {
    double term = std::exp(-h);  // h^k / k! e^-h, k = 0
    for (int k = 0; k < dof / 2; ++k) {
      if (k > 0) term *= h / k;
      upper += term;
    }
  } else {
    const double r = std::sqrt(h);
    upper = std::erfc(r);
    double term = std::exp(-h) * r * (2.0 / std::sqrt(M_PI));  // e^-h h^(1/2) / Gamma(3/2)
    for (int k = 0; k < (dof - 1) / 2; ++k) {
      if (k > 0) term *= h / (k + 0.5);
      upper += term;
    }
  }
  upper = std::min(upper, 1.0);
  return {1.0 - upper, upper};
}

// The chi-square density at x > 0.
double chi2pdf(double x, int dof) {
  const double a = 0.5 * dof;
  return std::exp((a - 1.0) * std::log(x) - 0.5 * x - a * M_LN2 - std::log(std::tgamma(a)));
}

double chi2invUncached(double confidence, int dof) {
  // g(x) increases with x and has derivative pdf(x): g = P(x) - c for c <= 0.5, g = (1 - c) - Q(x) above, where
  // 1 - c is exact (Sterbenz) and Q is the accurately computed tail.
  const bool use_upper = confidence > 0.5;
  const double target = use_upper ? 1.0 - confidence : confidence;
  auto g = [&](double x) {
    const Chi2Tails p = chi2Tails(x, dof);
    return use_upper ? target - p.upper : p.lower - target;
  };
  double lo = 0.0, hi = std::max(1.0, static_cast<double>(dof));
  while (g(hi) < 0.0) {
    lo = hi;
    hi *= 2.0;
  }
  double x = 0.5 * (lo + hi);
  for (int i = 0; i < 400; ++i) {
    const double G = g(x);
    if (G == 0.0) return x;
    if (G < 0.0) lo = x; else hi = x;
    const double f = chi2pdf(x, dof);
    double next = (f > 0.0 && std::isfinite(f)) ? x - G / f : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - x) <= 2e-16 * x || hi - lo <= 4e-16 * hi) return next;
    x = next;
  }
  return x;
}

}  // namespace

double chi2cdf(double x, int dof) {
  checkDof(dof);
  if (std::isnan(x)) throw InvalidInputError("chi-square CDF argument x is NaN");
  if (x <= 0.0) return 0.0;
  if (x == std::numeric_limits<double>::infinity()) return 1.0;
  return chi2Tails(x, dof).lower;
}

double chi2inv(double confidence, int dof) {
  checkDof(dof);
  if (!(confidence > 0.0 && confidence < 1.0)) {
    std::ostringstream s;
    s << "confidence must be in (0, 1), got " << confidence;
    throw InvalidInputError(s.str());
  }
  // The consistency checks ask for the same (confidence, dof) at every update: remember the last one per thread.
  thread_local double last_confidence __attribute__((tls_model("initial-exec"))) = -1.0;
  thread_local double last_quantile __attribute__((tls_model("initial-exec"))) = 0.0;
  thread_local int last_dof __attribute__((tls_model("initial-exec"))) = 0;
  if (confidence != last_confidence || dof != last_dof) {
    last_quantile = chi2invUncached(confidence, dof);
    last_confidence = confidence;
    last_dof = dof;
  }
  return last_quantile;
}

double chi2invAnyDof(double confidence, int dof) {
  if (dof <= kChi2MaxDof) return chi2inv(confidence, dof);
  if (!(confidence > 0.0 && confidence < 1.0)) {
    std::ostringstream s;
    s << "confidence must be in (0, 1), got " << confidence;
    throw InvalidInputError(s.str());
  }
  // The normal quantile z: 0.5 erfc(-z / sqrt 2) = confidence, by bisection (erfc is monotone).
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(-mid / std::sqrt(2.0)) < confidence ? lo : hi) = mid;
  }
  const double z = 0.5 * (lo + hi);
  const double k = 2.0 / (9.0 * dof);
  const double c = 1.0 - k + z * std::sqrt(k);
  return dof * c * c * c;
}

double rmsError(const Mat3& Sigma) { return std::sqrt(std::max(Sigma.trace(), 0.0)); }

namespace {
// Largest eigenvalue of the symmetric part of a 3x3 matrix: the same arithmetic as Eigen's
// SelfAdjointEigenSolver<Matrix3d>::computeDirect(S, EigenvaluesOnly) followed by maxCoeff() (shift by the mean,
// scale by the largest |coefficient|, closed-form roots of the characteristic cubic), so the figures are
// bit-for-bit those of the solver when its closed form is accurate, plus a refinement where it is not (below).
double largestEigenvalue(const Mat3& S) {
  // The lower triangle of 0.5 (S + S^T), shifted.
  double m00 = S(0, 0), m11 = S(1, 1), m22 = S(2, 2);
  double m10 = 0.5 * (S(1, 0) + S(0, 1)), m20 = 0.5 * (S(2, 0) + S(0, 2)), m21 = 0.5 * (S(2, 1) + S(1, 2));
  m00 = 0.5 * (m00 + m00);
  m11 = 0.5 * (m11 + m11);
  m22 = 0.5 * (m22 + m22);
  const double shift = (m00 + m11 + m22) / 3.0;
  m00 -= shift;
  m11 -= shift;
  m22 -= shift;
  const double scale = std::max({std::abs(m00), std::abs(m10), std::abs(m20), std::abs(m10), std::abs(m11),
                                 std::abs(m21), std::abs(m20), std::abs(m21), std::abs(m22)});
  if (scale > 0) {
    m00 /= scale;
    m11 /= scale;
    m22 /= scale;
    m10 /= scale;
    m20 /= scale;
    m21 /= scale;
  }
  const double s_inv3 = 1.0 / 3.0;
  const double s_sqrt3 = std::sqrt(3.0);
  const double c0 = m00 * m11 * m22 + 2.0 * m10 * m20 * m21 - m00 * m21 * m21 - m11 * m20 * m20 - m22 * m10 * m10;
  const double c1 = m00 * m11 - m10 * m10 + m00 * m22 - m20 * m20 + m11 * m22 - m21 * m21;
  const double c2 = m00 + m11 + m22;
  const double c2_over_3 = c2 * s_inv3;
  double a_over_3 = (c2 * c2_over_3 - c1) * s_inv3;
  a_over_3 = std::max(a_over_3, 0.0);
  const double half_b = 0.5 * (c0 + c2_over_3 * (2.0 * c2_over_3 * c2_over_3 - c1));
  double q = a_over_3 * a_over_3 * a_over_3 - half_b * half_b;
  q = std::max(q, 0.0);
  const double rho = std::sqrt(a_over_3);
  const double theta = std::atan2(std::sqrt(q), half_b) * s_inv3;
  const double cos_theta = std::cos(theta);
  const double sin_theta = std::sin(theta);
  double r0 = c2_over_3 - rho * (cos_theta + s_sqrt3 * sin_theta);
  double r1 = c2_over_3 - rho * (cos_theta - s_sqrt3 * sin_theta);
  double r2 = c2_over_3 + 2.0 * rho * cos_theta;
  // The closed form is accurate to ~eps * spread for the largest root unless the two largest (nearly)
  // coincide (theta -> pi/3), where the cancellation in q costs up to sqrt(eps) (1e-8 relative, in Eigen too).
  // There (the top pair closer than the bottom pair) the smallest root is well separated: take its eigenvector
  // n from two rows of (K - r0 I), and the largest eigenvalue as that of K restricted to the plane normal to n
  // (2x2, stable formula). The error of n enters only to second order, so the result is accurate to ~eps.
  if (scale > 0 && r2 - r1 < r1 - r0) {
    const Vec3 row0(m00 - r0, m10, m20), row1(m10, m11 - r0, m21), row2(m20, m21, m22 - r0);
    const Vec3 c01 = row0.cross(row1), c02 = row0.cross(row2), c12 = row1.cross(row2);
    const double n01 = c01.squaredNorm(), n02 = c02.squaredNorm(), n12 = c12.squaredNorm();
    const Vec3 n = (n01 >= n02 && n01 >= n12) ? Vec3(c01 / std::sqrt(n01))
                   : (n02 >= n12)             ? Vec3(c02 / std::sqrt(n02))
                                              : Vec3(c12 / std::sqrt(n12));
    // An orthonormal basis (e1, e2) of the plane normal to n.
    const Vec3 a = (std::abs(n.x()) < 0.6) ? Vec3::UnitX() : Vec3::UnitY();
    const Vec3 e1 = (a - a.dot(n) * n).normalized();
    const Vec3 e2 = n.cross(e1);
    Mat3 K;
    K << m00, m10, m20, m10, m11, m21, m20, m21, m22;
    const Vec3 Ke1 = K * e1, Ke2 = K * e2;
    const double b11 = e1.dot(Ke1), b22 = e2.dot(Ke2), b12 = 0.5 * (e1.dot(Ke2) + e2.dot(Ke1));
    const double top = 0.5 * (b11 + b22) + std::hypot(0.5 * (b11 - b22), b12);
    return top * scale + shift;
  }
  r0 = r0 * scale + shift;
  r1 = r1 * scale + shift;
  r2 = r2 * scale + shift;
  return std::max({r0, r1, r2});
}
}  // namespace

double largestSymmetricEigenvalue(const Mat3& S) { return largestEigenvalue(S); }

double confidenceBound(const Mat3& Sigma, double confidence) {
  const double q = chi2inv3(confidence);
  return std::sqrt(q * std::max(largestEigenvalue(Sigma), 0.0));
}

ErrorFigures errorFigures(const Mat3& Sigma, const Vec3& worst_case_axes, double confidence) {
  ErrorFigures f;
  f.confidence = confidence;
  f.bound = confidenceBound(Sigma, confidence);
  f.rms = rmsError(Sigma);
  f.worst_case = worst_case_axes.norm();
  return f;
}

PointErrorReport pointErrorReport(const UncertainTransform& T_target_source, const Vec3& q_source,
                                  double confidence) {
  if (!q_source.allFinite()) throw InvalidInputError("query point contains NaN or Inf");
  // One pass over the transform: the same quantities as transformPoint(q, 0), orientationCovariance() and
  // orientationWorstCaseAxes(), sharing W = R M of every error source between the point and the orientation.
  const Mat3& R = T_target_source.rotation();
  const Mat6& S = T_target_source.covariance();
  PointErrorReport r;
  r.point.position = R * q_source + T_target_source.translation();
  // Point covariance R (skew(q) S_aa skew(q)^T - skew(q) S_ae - S_ea skew(q)^T + S_ee) R^T: with
  // K = [-skew(q) I], K S K^T = S_ee - skew(q) S_ae - (skew(q) S_ae)^T + skew(q) (skew(q) S_aa)^T.
  const Mat3 S_aa = S.topLeftCorner<3, 3>();
  const Mat3 S_ae = S.topRightCorner<3, 3>();
  Mat3 QA, QE;  // skew(q) S_aa, skew(q) S_ae
  for (int c = 0; c < 3; ++c) {
    QA.col(c) = q_source.cross(S_aa.col(c));
    QE.col(c) = q_source.cross(S_ae.col(c));
  }
  Mat3 QAQ;  // skew(q) (skew(q) S_aa)^T
  for (int c = 0; c < 3; ++c) QAQ.col(c) = q_source.cross(QA.row(c).transpose());
  const Mat3 K = S.bottomRightCorner<3, 3>() - QE - QE.transpose() + QAQ;
  const Mat3 RK = R * K;
  r.point.covariance.noalias() = RK * R.transpose();
  const Mat3 RA = R * S_aa;
  const Mat3 orientation_cov = RA * R.transpose();
  Vec3 orientation_axes = Vec3::Zero();
  for (const ErrorSource& s : T_target_source.errorSources()) {
    const Mat3 W = R * s.M;
    const Vec3 v = R * (s.u - q_source);
    Mat3 VW;
    for (int c = 0; c < 3; ++c) VW.col(c) = v.cross(W.col(c));
    const Vec3 rot = W.cwiseAbs() * s.bound.tail<3>();
    r.point.worst_case_axes += W.cwiseAbs() * s.bound.head<3>() + VW.cwiseAbs() * s.bound.tail<3>();
    orientation_axes += rot;
  }
  r.position = errorFigures(r.point.covariance, r.point.worst_case_axes, confidence);
  r.orientation = errorFigures(orientation_cov, orientation_axes, confidence);
  return r;
}

PointErrorReport pointErrorReport(const UncertainTransform& T_target_source, const Vec3& q_source, const Mat3& Sigma_q,
                                  double bound_sigmas, double confidence) {
  checkCovariance(Sigma_q, "point covariance");
  PointErrorReport r = pointErrorReport(T_target_source, q_source, confidence);
  const Mat3& R = T_target_source.rotation();
  r.point.covariance += R * Sigma_q * R.transpose();
  r.point.worst_case_axes += R.cwiseAbs() * (bound_sigmas * Sigma_q.diagonal().cwiseMax(0.0).cwiseSqrt());
  r.position = errorFigures(r.point.covariance, r.point.worst_case_axes, confidence);
  return r;
}

ConfidenceEllipsoid confidenceEllipsoid(const Mat3& Sigma, double confidence) {
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(Sigma);
  ConfidenceEllipsoid e;
  e.axes = eig.eigenvectors();
  if (e.axes.determinant() < 0) e.axes.col(2) = -e.axes.col(2);
  const double q = chi2inv3(confidence);
  for (int k = 0; k < 3; ++k) e.semi_axes(k) = std::sqrt(q * std::max(eig.eigenvalues()(k), 0.0));
  return e;
}

}  // namespace surgnav
