#include "surgnav/core/consistency.h"

#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
/// Null-space tolerance for a unit direction (dimensionless).
constexpr double kDirectionNullTolerance = 1e-9;

// Eigen-decomposition of a symmetric PSD 6x6 matrix with its null directions marked (the rule of the header).
struct Spectrum {
  Vec6 values;
  Mat6 vectors;  // columns
  bool null[6];
  int rank = 0;
};

Spectrum spectrumOf(const Mat6& C) {
  Spectrum s;
  const Eigen::SelfAdjointEigenSolver<Mat6> eig(0.5 * (C + C.transpose()));
  s.values = eig.eigenvalues();
  s.vectors = eig.eigenvectors();
  const double cut = kCovarianceRankTolerance * std::max(s.values.maxCoeff(), 0.0);
  for (int i = 0; i < 6; ++i) {
    s.null[i] = !(s.values[i] > cut);
    if (!s.null[i]) ++s.rank;
  }
  return s;
}

// z^T C^+ z, +inf when a component of z along a null direction exceeds null_tolerance.
double quadraticForm(const Spectrum& s, const Vec6& z, double null_tolerance) {
  const Vec6 w = s.vectors.transpose() * z;
  double d2 = 0.0;
  for (int i = 0; i < 6; ++i) {
    if (s.null[i]) {
      if (std::abs(w[i]) > null_tolerance) return kInf;
    } else {
      d2 += w[i] * w[i] / s.values[i];
    }
  }
  return d2;
}

Mat6 pseudoInverse(const Spectrum& s) {
  Vec6 inv;
  for (int i = 0; i < 6; ++i) inv[i] = s.null[i] ? 0.0 : 1.0 / s.values[i];
  return s.vectors * inv.asDiagonal() * s.vectors.transpose();
}

// x (-) y = [t_x - t_y; Log(R_x R_y^T)]: the first-order difference m_x - m_y in the message convention.
Vec6 difference(const UncertainTransform& x, const UncertainTransform& y) {
  Vec6 z;
  z.head<3>() = x.translation() - y.translation();
  z.tail<3>() = logSO3(orthonormalizeSvd(x.rotation() * y.rotation().transpose()));
  return z;
}

void checkCrossCovariance(const UncertainTransform& x, const UncertainTransform& y, const Mat6& C_xy,
                          const char* x_name, const char* y_name) {
  checkFinite(C_xy, std::string("cross-covariance of the ") + x_name + " and " + y_name + " estimates");
  Eigen::Matrix<double, 12, 12> joint;
  joint << x.messageCovariance(), C_xy, C_xy.transpose(), y.messageCovariance();
  checkCovariance(joint, std::string("joint covariance [C_") + x_name + " C_xy; C_xy^T C_" + y_name +
                             "] (the cross-covariance is larger than the two estimates allow)");
}

TransformDiscrepancy discrepancyImpl(const UncertainTransform& live, const UncertainTransform& expected,
                                     const Mat6& C, double confidence) {
  TransformDiscrepancy d;
  d.confidence = confidence;
  d.threshold = chi2inv(confidence, kDiscrepancyDof);  // validates the confidence
  d.z = difference(live, expected);
  d.covariance = 0.5 * (C + C.transpose());
  const Spectrum s = spectrumOf(d.covariance);
  d.rank = s.rank;
  d.d2 = quadraticForm(s, d.z, kNullSpaceTolerance);
  d.consistent = d.d2 <= d.threshold;
  d.translation_error = d.z.head<3>().norm();
  d.rotation_error = d.z.tail<3>().norm();
  return d;
}

UncertainTransform fuseImpl(const UncertainTransform& T1, const UncertainTransform& T2, const Mat6& C12) {
  const Mat6 C1 = T1.messageCovariance();
  const Mat6 C2 = T2.messageCovariance();
  const Vec6 innovation = difference(T2, T1);  // y - x
  const Mat6 S = C1 - C12 - C12.transpose() + C2;
  const Spectrum s = spectrumOf(S);
  // Both exact along a null direction of S (to first order y - x has no spread there): they must agree.
  const Vec6 w = s.vectors.transpose() * innovation;
  for (int i = 0; i < 6; ++i) {
    if (s.null[i] && std::abs(w[i]) > kNullSpaceTolerance) {
      std::ostringstream msg;
      msg << "cannot fuse two estimates that are both exact along [" << s.vectors.col(i).transpose()
          << "] (message convention [dt; dtheta]) but differ by " << w[i]
          << " (m or rad) along it; difference [t2 - t1; Log(R2 R1^T)] = [" << innovation.transpose() << "]";
      throw DegenerateInputError(msg.str());
    }
  }
  const Mat6 A = C1 - C12;  // Cov(x, x - y)
  const Mat6 K = A * pseudoInverse(s);
  const Vec6 correction = K * innovation;
  Mat6 C = C1 - K * A.transpose();
  C = (0.5 * (C + C.transpose())).eval();  // eval: no aliasing
  // Roundoff can leave eigenvalues slightly below zero (exact directions): clip them.
  const Eigen::SelfAdjointEigenSolver<Mat6> eig(C);
  if (eig.eigenvalues().minCoeff() < 0.0) {
    const Vec6 clipped = eig.eigenvalues().cwiseMax(0.0);
    C = eig.eigenvectors() * clipped.asDiagonal() * eig.eigenvectors().transpose();
    C = (0.5 * (C + C.transpose())).eval();  // eval: no aliasing
  }
  const Mat3 R = orthonormalizeSvd(expSO3(correction.tail<3>()) * T1.rotation());
  const Vec3 t = T1.translation() + correction.head<3>();
  return UncertainTransform::fromMessage(R, t, C);
}

}  // namespace

double mahalanobisSquared(const Vec6& z, const Mat6& C) {
  checkFinite(z, "discrepancy");
  checkCovariance(C, "discrepancy covariance");
  return quadraticForm(spectrumOf(C), z, kNullSpaceTolerance);
}

TransformDiscrepancy transformDiscrepancy(const UncertainTransform& T_a_b_live,
                                          const UncertainTransform& T_a_b_expected, double confidence) {
  return discrepancyImpl(T_a_b_live, T_a_b_expected,
                         T_a_b_live.messageCovariance() + T_a_b_expected.messageCovariance(), confidence);
}

TransformDiscrepancy transformDiscrepancy(const UncertainTransform& T_a_b_live,
                                          const UncertainTransform& T_a_b_expected, const Mat6& cross_covariance,
                                          double confidence) {
  checkCrossCovariance(T_a_b_live, T_a_b_expected, cross_covariance, "live", "expected");
  const Mat6 C = T_a_b_live.messageCovariance() - cross_covariance - cross_covariance.transpose() +
                 T_a_b_expected.messageCovariance();
  return discrepancyImpl(T_a_b_live, T_a_b_expected, C, confidence);
}

double smallestDetectableChange(const Mat6& C, const Vec6& direction, double confidence) {
  const double threshold = chi2inv(confidence, kDiscrepancyDof);
  checkCovariance(C, "detectable change covariance");
  checkFinite(direction, "detectable change direction");
  const double norm = direction.norm();
  if (!(norm > 0.0)) throw InvalidInputError("detectable change direction must be non-zero");
  const double q = quadraticForm(spectrumOf(C), direction / norm, kDirectionNullTolerance);
  if (q == kInf) return 0.0;
  return std::sqrt(threshold / q);
}

double smallestDetectableChange(const TransformDiscrepancy& test, const Vec6& direction) {
  return smallestDetectableChange(test.covariance, direction, test.confidence);
}

UncertainTransform fuseEstimates(const UncertainTransform& T1, const UncertainTransform& T2) {
  return fuseImpl(T1, T2, Mat6::Zero());
}

UncertainTransform fuseEstimates(const UncertainTransform& T1, const UncertainTransform& T2,
                                 const Mat6& cross_covariance) {
  checkCrossCovariance(T1, T2, cross_covariance, "first", "second");
  return fuseImpl(T1, T2, cross_covariance);
}

void checkLandmarkRequest(double landmark_rms, double confidence) {
  if (!std::isfinite(landmark_rms) || landmark_rms < 0.0 || landmark_rms > kMaxLandmarkRms) {
    std::ostringstream s;
    s << "landmark_rms must be in [0, " << kMaxLandmarkRms << "] m, got " << landmark_rms
      << (landmark_rms > kMaxLandmarkRms ? " (a landmark known that poorly verifies nothing: any tip is consistent)" : "");
    throw InvalidInputError(s.str());
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    std::ostringstream s;
    s << "confidence must be in (0, 1), got " << confidence;
    throw InvalidInputError(s.str());
  }
}

LandmarkVerification verifyLandmark(const Vec3& measured, const Mat3& measured_covariance, const Vec3& landmark,
                                    double landmark_rms, double confidence) {
  checkFinite(measured, "measured point");
  checkCovariance(measured_covariance, "measured point covariance");
  checkFinite(landmark, "landmark");
  checkLandmarkRequest(landmark_rms, confidence);
  const double landmark_variance = landmark_rms * landmark_rms;
  LandmarkVerification v;
  v.confidence = confidence;
  v.distance = (measured - landmark).norm();
  v.predicted_rms = std::sqrt(std::max(measured_covariance.trace(), 0.0) + landmark_variance);
  const Mat3 Sigma_difference = measured_covariance + (landmark_variance / 3.0) * Mat3::Identity();
  v.bound = confidenceBound(Sigma_difference, confidence);
  v.consistent = v.distance <= v.bound;
  return v;
}

}  // namespace surgnav
