#include "surgnav/core/error_bounds.h"

#include <cmath>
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
  thread_local double last_confidence = -1.0, last_quantile = 0.0;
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

double rmsError(const Mat3& Sigma) { return std::sqrt(std::max(Sigma.trace(), 0.0)); }

double confidenceBound(const Mat3& Sigma, double confidence) {
  const double q = chi2inv3(confidence);
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(0.5 * (Sigma + Sigma.transpose()), Eigen::EigenvaluesOnly);
  return std::sqrt(q * std::max(eig.eigenvalues().maxCoeff(), 0.0));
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
  PointErrorReport r;
  r.point = T_target_source.transformPoint(q_source, Mat3::Zero());
  r.position = errorFigures(r.point.covariance, r.point.worst_case_axes, confidence);
  r.orientation = errorFigures(T_target_source.orientationCovariance(),
                               T_target_source.orientationWorstCaseAxes(), confidence);
  return r;
}

}  // namespace surgnav
