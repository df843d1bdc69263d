#include "surgnav/core/body_error_model.h"

#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

void checkLayout(const std::vector<Vec3>& b, double collinearity_limit, BodyErrorModel& m) {
  if (b.size() < 3) {
    throw DegenerateInputError("marker body needs at least 3 markers, got " + std::to_string(b.size()));
  }
  if (!(collinearity_limit >= 0.0)) throw InvalidInputError("collinearity_limit must be >= 0");
  Vec3 c = Vec3::Zero();
  for (std::size_t k = 0; k < b.size(); ++k) {
    if (!b[k].allFinite()) throw InvalidInputError("marker " + std::to_string(k) + " is not finite");
    c += b[k];
  }
  c /= static_cast<double>(b.size());
  Mat3 S = Mat3::Zero();
  for (const Vec3& p : b) S += (p - c) * (p - c).transpose();
  S /= static_cast<double>(b.size());
  Eigen::SelfAdjointEigenSolver<Mat3> eig(S);
  for (int k = 0; k < 3; ++k) m.principal_spreads(k) = std::sqrt(std::max(eig.eigenvalues()(2 - k), 0.0));
  m.centroid = c;
  if (!(m.principal_spreads(0) > 0.0)) {
    throw DegenerateInputError("markers coincident: first principal spread 0 m");
  }
  const double ratio = m.principal_spreads(1) / m.principal_spreads(0);
  if (ratio < collinearity_limit) {
    std::ostringstream s;
    s << "markers collinear: second principal spread " << ratio << " of the first, limit " << collinearity_limit;
    throw DegenerateInputError(s.str());
  }
}

void finish(BodyErrorModel& m) {
  Eigen::SelfAdjointEigenSolver<Mat6> eig(m.information);
  const double lmin = eig.eigenvalues().minCoeff(), lmax = eig.eigenvalues().maxCoeff();
  if (!(lmin > 1e-14 * lmax)) {
    std::ostringstream s;
    s << "marker body information matrix singular: eigenvalue ratio " << lmin / lmax << ", limit 1e-14";
    throw DegenerateInputError(s.str());
  }
  m.condition_number = std::sqrt(lmax / lmin);
  m.covariance = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  m.covariance = 0.5 * (m.covariance + m.covariance.transpose());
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

BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers, const std::vector<Mat3>& C_tracker,
                                    const Mat3& R_tracker_body, double collinearity_limit) {
  if (C_tracker.size() != markers.size()) {
    std::ostringstream s;
    s << "mismatched counts: " << markers.size() << " markers, " << C_tracker.size() << " FLE covariances";
    throw InvalidInputError(s.str());
  }
  checkRotation(R_tracker_body, "R_tracker_body");
  BodyErrorModel m;
  checkLayout(markers, collinearity_limit, m);
  for (std::size_t k = 0; k < markers.size(); ++k) {
    checkCovariance(C_tracker[k], "marker FLE covariance " + std::to_string(k));
    const Mat3 Cb = R_tracker_body.transpose() * C_tracker[k] * R_tracker_body;
    Eigen::LLT<Mat3> llt(Cb);
    if (llt.info() != Eigen::Success) {
      throw InvalidInputError("marker FLE covariance " + std::to_string(k) + " is not positive definite");
    }
    m.information += aTWa(markers[k], llt.solve(Mat3::Identity()));
  }
  finish(m);
  return m;
}

UncertainTransform bodyPoseWithCovariance(const Mat3& R, const Vec3& t, const BodyErrorModel& model) {
  return UncertainTransform::fromInternal(R, t, model.covariance);
}

}  // namespace surgnav
