#include "surgnav/core/uncertain_transform.h"

#include <cmath>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

Mat6 adjoint(const Mat3& R, const Vec3& t) {
  Mat6 Ad;
  Ad.topLeftCorner<3, 3>() = R;
  Ad.topRightCorner<3, 3>().setZero();
  Ad.bottomLeftCorner<3, 3>() = skew(t) * R;
  Ad.bottomRightCorner<3, 3>() = R;
  return Ad;
}

Mat6 messageFromInternalJacobian(const Mat3& R) {
  // m = [dt; dtheta] = [R eps; R alpha] with eta = [alpha; eps].
  Mat6 P = Mat6::Zero();
  P.topRightCorner<3, 3>() = R;
  P.bottomLeftCorner<3, 3>() = R;
  return P;
}

namespace {
// Ad(R, t) * X without forming Ad: [R X_top; skew(t) R X_top + R X_bottom] (about half the flops of 6x6).
template <int Cols>
Eigen::Matrix<double, 6, Cols> adjointTimes(const Mat3& R, const Vec3& t, const Eigen::Matrix<double, 6, Cols>& X) {
  Eigen::Matrix<double, 6, Cols> Y;
  Y.template topRows<3>().noalias() = R * X.template topRows<3>();
  Y.template bottomRows<3>().noalias() = R * X.template bottomRows<3>();
  for (int c = 0; c < Cols; ++c) Y.template block<3, 1>(3, c) += t.cross(Y.template block<3, 1>(0, c));
  return Y;
}

// Ad Sigma Ad^T for a symmetric Sigma, as two structured products.
Mat6 adjointSandwich(const Mat3& R, const Vec3& t, const Mat6& Sigma) {
  const Mat6 AS = adjointTimes<6>(R, t, Sigma);
  const Mat6 ASAt = adjointTimes<6>(R, t, Mat6(AS.transpose()));
  return 0.5 * (ASAt + ASAt.transpose());
}

// eta = P^-1 m, P^-1 = [0 R^T; R^T 0].
Mat6 internalFromMessageJacobian(const Mat3& R) { return messageFromInternalJacobian(R.transpose()); }
}  // namespace

Mat6 toMessageCovariance(const Mat3& R, const Mat6& cov_internal) {
  const Mat6 P = messageFromInternalJacobian(R);
  return P * cov_internal * P.transpose();
}

Mat6 fromMessageCovariance(const Mat3& R, const Mat6& cov_message) {
  const Mat6 Pinv = internalFromMessageJacobian(R);
  return Pinv * cov_message * Pinv.transpose();
}

void checkCovariance(const Eigen::Ref<const Eigen::MatrixXd>& C, const std::string& what) {
  checkFinite(C, what);
  const double scale = std::max(C.cwiseAbs().maxCoeff(), 1e-300);
  const double asymmetry = (C - C.transpose()).cwiseAbs().maxCoeff();
  if (asymmetry > 1e-9 * scale) {
    std::ostringstream s;
    s << what << " is not symmetric: max |C - C^T| = " << asymmetry;
    throw InvalidInputError(s.str());
  }
  const Eigen::MatrixXd Cs = 0.5 * (C + C.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Cs, Eigen::EigenvaluesOnly);
  const double lmin = eig.eigenvalues().minCoeff();
  const double lmax = eig.eigenvalues().maxCoeff();
  if (lmin < -1e-12 * std::max(lmax, 0.0) - 1e-300) {
    std::ostringstream s;
    s << what << " is not positive semi-definite: smallest eigenvalue " << lmin << " (largest " << lmax << ")";
    throw InvalidInputError(s.str());
  }
}

UncertainTransform::UncertainTransform()
    : R_(Mat3::Identity()), t_(Vec3::Zero()), cov_(Mat6::Zero()) {}

UncertainTransform::UncertainTransform(const Mat3& R, const Vec3& t)
    : R_(R), t_(t), cov_(Mat6::Zero()) {
  checkRotation(R, "transform rotation");
  checkFinite(t, "transform translation");
}

UncertainTransform::UncertainTransform(const Mat3& R, const Vec3& t, const Mat6& cov,
                                       std::vector<ErrorSource> sources)
    : R_(R), t_(t), cov_(cov), sources_(std::move(sources)) {}

UncertainTransform UncertainTransform::fromMessage(const Mat3& R, const Vec3& t, const Mat6& cov_message,
                                                   const std::optional<Vec6>& bounds, double bound_sigmas) {
  checkRotation(R, "transform rotation");
  checkFinite(t, "transform translation");
  checkCovariance(cov_message, "transform covariance");
  if (!std::isfinite(bound_sigmas) || bound_sigmas < 0.0) {
    throw InvalidInputError("bound sigma multiplier must be finite and >= 0, got " + std::to_string(bound_sigmas));
  }
  Vec6 b;
  if (bounds) {
    checkFinite(*bounds, "transform worst-case bounds");
    if ((bounds->array() < 0.0).any()) {
      std::ostringstream s;
      s << "transform worst-case bounds must be >= 0: [" << bounds->transpose() << "]";
      throw InvalidInputError(s.str());
    }
  }
  return fromMessageUnchecked(R, t, cov_message, bounds, bound_sigmas);
}

UncertainTransform UncertainTransform::fromMessageUnchecked(const Mat3& R, const Vec3& t, const Mat6& cov_message,
                                                            const std::optional<Vec6>& bounds,
                                                            double bound_sigmas) {
  Vec6 b;
  if (bounds) {
    b = *bounds;
  } else {
    b = bound_sigmas * cov_message.diagonal().cwiseMax(0.0).cwiseSqrt();
  }
  std::vector<ErrorSource> sources;
  if (!cov_message.isZero(0.0) || !b.isZero(0.0)) {
    sources.push_back(ErrorSource{internalFromMessageJacobian(R), b});
  }
  return UncertainTransform(R, t, fromMessageCovariance(R, cov_message), std::move(sources));
}

UncertainTransform UncertainTransform::fromInternal(const Mat3& R, const Vec3& t, const Mat6& cov_internal,
                                                    const std::optional<Vec6>& bounds_message,
                                                    double bound_sigmas) {
  checkRotation(R, "transform rotation");
  checkCovariance(cov_internal, "transform covariance");
  return fromMessage(R, t, toMessageCovariance(R, cov_internal), bounds_message, bound_sigmas);
}

Eigen::Isometry3d UncertainTransform::isometry() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R_;
  T.translation() = t_;
  return T;
}

Mat6 UncertainTransform::messageCovariance() const { return toMessageCovariance(R_, cov_); }

UncertainTransform UncertainTransform::operator*(const UncertainTransform& T_b_c) const {
  // eta_ac = Ad(T_bc^-1) eta_ab + eta_bc
  const Mat3 R_cb = T_b_c.R_.transpose();
  const Vec3 t_cb = -R_cb * T_b_c.t_;
  std::vector<ErrorSource> sources;
  sources.reserve(sources_.size() + T_b_c.sources_.size());
  for (const ErrorSource& s : sources_) sources.push_back(ErrorSource{adjointTimes<6>(R_cb, t_cb, s.J), s.bound});
  sources.insert(sources.end(), T_b_c.sources_.begin(), T_b_c.sources_.end());
  return UncertainTransform(R_ * T_b_c.R_, R_ * T_b_c.t_ + t_, adjointSandwich(R_cb, t_cb, cov_) + T_b_c.cov_,
                            std::move(sources));
}

UncertainTransform UncertainTransform::inverse() const {
  // eta_ba = -Ad(T_ab) eta_ab
  std::vector<ErrorSource> sources;
  sources.reserve(sources_.size());
  for (const ErrorSource& s : sources_) sources.push_back(ErrorSource{-adjointTimes<6>(R_, t_, s.J), s.bound});
  return UncertainTransform(R_.transpose(), -R_.transpose() * t_, adjointSandwich(R_, t_, cov_), std::move(sources));
}

UncertainTransform between(const UncertainTransform& T_w_a, const UncertainTransform& T_w_b) {
  return T_w_a.inverse() * T_w_b;
}

Mat36 UncertainTransform::pointJacobian(const Vec3& q_b) const {
  Mat36 J;
  J.leftCols<3>() = -R_ * skew(q_b);
  J.rightCols<3>() = R_;
  return J;
}

UncertainPoint UncertainTransform::transformPoint(const Vec3& q_b, const Mat3& Sigma_q_b) const {
  UncertainPoint p;
  p.position = R_ * q_b + t_;
  const Mat36 J = pointJacobian(q_b);
  p.covariance = J * cov_ * J.transpose() + R_ * Sigma_q_b * R_.transpose();
  for (const ErrorSource& s : sources_) p.worst_case_axes += (J * s.J).cwiseAbs() * s.bound;
  return p;
}

Mat3 UncertainTransform::orientationCovariance() const {
  // dtheta = R alpha
  return R_ * cov_.topLeftCorner<3, 3>() * R_.transpose();
}

Vec3 UncertainTransform::orientationWorstCaseAxes() const {
  Vec3 c = Vec3::Zero();
  for (const ErrorSource& s : sources_) c += (R_ * s.J.topRows<3>()).cwiseAbs() * s.bound;
  return c;
}

}  // namespace surgnav
