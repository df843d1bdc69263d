#include "surgnav/core/body_error_model.h"

#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/point_set.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

void checkLayout(const std::vector<Vec3>& b, double collinearity_limit, BodyErrorModel& m) {
  if (b.size() < 3) {
    throw DegenerateInputError("marker body needs at least 3 markers, got " + std::to_string(b.size()));
  }
  if (!(collinearity_limit >= 0.0)) throw InvalidInputError("collinearity_limit must be >= 0");
  for (std::size_t k = 0; k < b.size(); ++k) {
    if (!b[k].allFinite()) throw InvalidInputError("marker " + std::to_string(k) + " is not finite");
  }
  const PrincipalLayout L = principalLayout(b);
  m.principal_spreads = L.spreads;
  m.centroid = L.centroid;
  checkNotDegenerate(L, "markers", collinearity_limit);
}

// Inverse of a symmetric positive definite 6x6 by eigen-decomposition; refuses a (near-)singular one.
Mat6 symmetricInverse(const Mat6& A, const char* what, double* condition_number) {
  Eigen::SelfAdjointEigenSolver<Mat6> eig(A);
  const double lmin = eig.eigenvalues().minCoeff(), lmax = eig.eigenvalues().maxCoeff();
  if (!(lmin > 1e-14 * lmax)) {
    std::ostringstream s;
    s << "marker body " << what << " singular: eigenvalue ratio " << lmin / lmax << ", limit 1e-14";
    throw DegenerateInputError(s.str());
  }
  if (condition_number) *condition_number = std::sqrt(lmax / lmin);
  Mat6 inv = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  return 0.5 * (inv + inv.transpose());
}

// ML covariance information^-1 (and the condition number of the information).
void finish(BodyErrorModel& m) {
  m.covariance = symmetricInverse(m.information, "information matrix", &m.condition_number);
}

Mat6 aTWa(const Vec3& b, const Mat3& W) {
  Mat36 A;
  A.leftCols<3>() = -skew(b);
  A.rightCols<3>().setIdentity();
  return A.transpose() * W * A;
}

}  // namespace

BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers, double fle_rms, double collinearity_limit) {
  if (!std::isfinite(fle_rms) || !(fle_rms > 0.0)) {
    std::ostringstream s;
    s << "marker fle_rms must be finite and > 0 (m), got " << fle_rms;
    throw InvalidInputError(s.str());
  }
  BodyErrorModel m;
  checkLayout(markers, collinearity_limit, m);
  const Mat3 W = (3.0 / (fle_rms * fle_rms)) * Mat3::Identity();
  for (const Vec3& b : markers) m.information += aTWa(b, W);
  finish(m);
  return m;
}

const char* toString(BodyFitType fit) {
  switch (fit) {
    case BodyFitType::UnweightedSvd:
      return "unweighted_svd";
    case BodyFitType::MaximumLikelihood:
      return "maximum_likelihood";
  }
  return "unknown";
}

bool isIsotropicFle(const std::vector<Mat3>& C, double rel_tol) {
  if (C.empty()) throw InvalidInputError("isIsotropicFle: no FLE covariances (0 markers)");
  if (!std::isfinite(rel_tol) || rel_tol < 0.0) {
    std::ostringstream s;
    s << "isIsotropicFle: rel_tol must be finite and >= 0, got " << rel_tol;
    throw InvalidInputError(s.str());
  }
  double c = 0.0;
  for (const Mat3& Ck : C) c += Ck.trace() / 3.0;
  c /= static_cast<double>(C.size());
  if (!std::isfinite(c) || !(c > 0.0)) return false;
  for (const Mat3& Ck : C) {
    if (!Ck.allFinite() || !((Ck - c * Mat3::Identity()).cwiseAbs().maxCoeff() <= rel_tol * c)) return false;
  }
  return true;
}

BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers, const std::vector<Mat3>& C_tracker,
                                    const Mat3& R_tracker_body, BodyFitType fit, double collinearity_limit) {
  if (fit != BodyFitType::UnweightedSvd && fit != BodyFitType::MaximumLikelihood) {
    throw InvalidInputError("unknown BodyFitType " + std::to_string(static_cast<int>(fit)));
  }
  if (C_tracker.size() != markers.size()) {
    std::ostringstream s;
    s << "mismatched counts: " << markers.size() << " markers, " << C_tracker.size() << " FLE covariances";
    throw InvalidInputError(s.str());
  }
  checkRotation(R_tracker_body, "R_tracker_body");
  BodyErrorModel m;
  m.fit = fit;
  checkLayout(markers, collinearity_limit, m);
  Mat6 M = Mat6::Zero(), S = Mat6::Zero();  // sum A^T A and sum A^T C' A (m^2 scaled), for the sandwich
  for (std::size_t k = 0; k < markers.size(); ++k) {
    checkCovariance(C_tracker[k], "marker FLE covariance " + std::to_string(k));
    const Mat3 Cb = R_tracker_body.transpose() * C_tracker[k] * R_tracker_body;
    Eigen::LLT<Mat3> llt(Cb);
    if (llt.info() != Eigen::Success) {
      throw InvalidInputError("marker FLE covariance " + std::to_string(k) + " is not positive definite");
    }
    m.information += aTWa(markers[k], llt.solve(Mat3::Identity()));
    M += aTWa(markers[k], Mat3::Identity());
    S += aTWa(markers[k], 0.5 * (Cb + Cb.transpose()));
  }
  finish(m);  // ML covariance, condition number of the information
  if (fit == BodyFitType::UnweightedSvd) {
    const Mat6 Minv = symmetricInverse(M, "normal matrix sum A^T A", nullptr);
    m.covariance = Minv * S * Minv;
    m.covariance = (0.5 * (m.covariance + m.covariance.transpose())).eval();  // eval: no aliasing
  }
  return m;
}

UncertainTransform bodyPoseWithCovariance(const Mat3& R, const Vec3& t, const BodyErrorModel& model) {
  return UncertainTransform::fromInternal(R, t, model.covariance);
}

}  // namespace surgnav
