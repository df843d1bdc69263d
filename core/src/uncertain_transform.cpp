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
// R X R^T for a 3x3 X.
template <class Block>
inline Mat3 rotateBlock(const Mat3& R, const Block& X) {
  double RX[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) RX[i][j] = R(i, 0) * X(0, j) + R(i, 1) * X(1, j) + R(i, 2) * X(2, j);
  }
  Mat3 Y;
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) Y(i, j) = RX[i][0] * R(j, 0) + RX[i][1] * R(j, 1) + RX[i][2] * R(j, 2);
  }
  return Y;
}
// skew(t) X: the cross product of t with every column of X.
inline Mat3 crossColumns(const Vec3& t, const Mat3& X) {
  Mat3 Y;
  for (int c = 0; c < 3; ++c) Y.col(c) = t.cross(X.col(c));
  return Y;
}

// Ad Sigma Ad^T for a symmetric Sigma = [A B; B^T C] (eta = [alpha; eps]) and Ad = [R 0; skew(t) R  R], by
// blocks: Ad = L D with D = diag(R, R), L = [I 0; skew(t) I]. With A' = R A R^T, B' = R B R^T, C' = R C R^T
// and E = skew(t) A' + B'^T:
//   Ad Sigma Ad^T = [A'  E^T; E  C' + skew(t) B' + E skew(t)^T]   (symmetric by construction: A' and the
// bottom-right block are computed on one triangle and mirrored). Plain loops over fixed bounds, no temporaries.
Mat6 adjointSandwich(const Mat3& R, const Vec3& t, const Mat6& Sigma) {
  double RA[3][3], RB[3][3], RC[3][3];  // R A, R B, R C (row i, column j)
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double a = 0.0, b = 0.0, c = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double r = R(i, k);
        a += r * Sigma(k, j);
        b += r * Sigma(k, 3 + j);
        c += r * Sigma(3 + k, 3 + j);
      }
      RA[i][j] = a;
      RB[i][j] = b;
      RC[i][j] = c;
    }
  }
  double Ap[3][3], Bp[3][3], Cp[3][3];  // A' = (R A) R^T etc.
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double b = 0.0;
      for (int k = 0; k < 3; ++k) b += RB[i][k] * R(j, k);
      Bp[i][j] = b;
      if (j < i) continue;
      double a = 0.0, c = 0.0;
      for (int k = 0; k < 3; ++k) {
        a += RA[i][k] * R(j, k);
        c += RC[i][k] * R(j, k);
      }
      Ap[i][j] = Ap[j][i] = a;
      Cp[i][j] = Cp[j][i] = c;
    }
  }
  const double tx = t.x(), ty = t.y(), tz = t.z();
  // E = skew(t) A' + B'^T; column j of skew(t) X is t x X(:, j).
  double E[3][3];
  for (int j = 0; j < 3; ++j) {
    E[0][j] = ty * Ap[2][j] - tz * Ap[1][j] + Bp[j][0];
    E[1][j] = tz * Ap[0][j] - tx * Ap[2][j] + Bp[j][1];
    E[2][j] = tx * Ap[1][j] - ty * Ap[0][j] + Bp[j][2];
  }
  // F = skew(t) B' + E skew(t)^T; row i of E skew(t)^T is t x E(i, :).
  double F[3][3];
  for (int j = 0; j < 3; ++j) {
    F[0][j] = ty * Bp[2][j] - tz * Bp[1][j];
    F[1][j] = tz * Bp[0][j] - tx * Bp[2][j];
    F[2][j] = tx * Bp[1][j] - ty * Bp[0][j];
  }
  for (int i = 0; i < 3; ++i) {
    F[i][0] += ty * E[i][2] - tz * E[i][1];
    F[i][1] += tz * E[i][0] - tx * E[i][2];
    F[i][2] += tx * E[i][1] - ty * E[i][0];
  }
  Mat6 out;
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) {
      out(i, j) = Ap[i][j];
      out(3 + i, j) = E[i][j];
      out(j, 3 + i) = E[i][j];
      out(3 + i, 3 + j) = (i == j) ? Cp[i][j] + F[i][j] : Cp[i][j] + 0.5 * (F[i][j] + F[j][i]);
    }
  }
  return out;
}

// The source of an edge measured in the message convention: J = P^-1 = [0 R^T; R^T 0].
inline void edgeSource(ErrorSource& s, const Mat3& R, const Vec6& bound) {
  s.M = R.transpose();
  s.u.setZero();
  s.bound = bound;
}

// J' = sign * Ad(R, t) J for J = [0 M; M skew(u) M]: M' = sign * R M, u' = R u + t.
inline void adjointSource(ErrorSource& out, const ErrorSource& in, const Mat3& R, const Vec3& t, double sign) {
  out.M.noalias() = R * in.M;
  if (sign < 0.0) out.M = -out.M;
  out.u.noalias() = R * in.u;
  out.u += t;
  out.bound = in.bound;
}
}  // namespace

Mat6 ErrorSource::jacobian() const {
  Mat6 J;
  J.topLeftCorner<3, 3>().setZero();
  J.topRightCorner<3, 3>() = M;
  J.bottomLeftCorner<3, 3>() = M;
  J.bottomRightCorner<3, 3>() = skew(u) * M;
  return J;
}

// m = [dt; dtheta], eta = [alpha; eps]: the message covariance [Ctt Ctr; Crt Crr] is, internally,
// [R^T Crr R, R^T Crt R; R^T Ctr R, R^T Ctt R] (P^-1 C P^-T with P^-1 = [0 R^T; R^T 0], by blocks).
Mat6 toMessageCovariance(const Mat3& R, const Mat6& cov_internal) {
  Mat6 m;
  m.topLeftCorner<3, 3>() = rotateBlock(R, cov_internal.bottomRightCorner<3, 3>());
  m.topRightCorner<3, 3>() = rotateBlock(R, cov_internal.bottomLeftCorner<3, 3>());
  m.bottomLeftCorner<3, 3>() = rotateBlock(R, cov_internal.topRightCorner<3, 3>());
  m.bottomRightCorner<3, 3>() = rotateBlock(R, cov_internal.topLeftCorner<3, 3>());
  return m;
}

Mat6 fromMessageCovariance(const Mat3& R, const Mat6& cov_message) {
  return toMessageCovariance(R.transpose(), cov_message);
}

namespace {
// The extreme eigenvalues of the symmetric part of C; fixed-size solvers for the 3x3 and 6x6 covariances of the hot
// paths (tracker samples, point covariances), so that checking them allocates nothing.
template <int N>
void extremeEigenvaluesFixed(const Eigen::Ref<const Eigen::MatrixXd>& C, double& lmin, double& lmax) {
  using M = Eigen::Matrix<double, N, N>;
  const M Cs = 0.5 * (C + C.transpose());
  const Eigen::SelfAdjointEigenSolver<M> eig(Cs, Eigen::EigenvaluesOnly);
  lmin = eig.eigenvalues().minCoeff();
  lmax = eig.eigenvalues().maxCoeff();
}
}  // namespace

void checkCovariance(const Eigen::Ref<const Eigen::MatrixXd>& C, const std::string& what) {
  checkFinite(C, what);
  const double scale = std::max(C.cwiseAbs().maxCoeff(), 1e-300);
  const double asymmetry = (C - C.transpose()).cwiseAbs().maxCoeff();
  if (asymmetry > 1e-9 * scale) {
    std::ostringstream s;
    s << what << " is not symmetric: max |C - C^T| = " << asymmetry;
    throw InvalidInputError(s.str());
  }
  double lmin = 0.0, lmax = 0.0;
  if (C.rows() == 6 && C.cols() == 6) {
    extremeEigenvaluesFixed<6>(C, lmin, lmax);
  } else if (C.rows() == 3 && C.cols() == 3) {
    extremeEigenvaluesFixed<3>(C, lmin, lmax);
  } else {
    const Eigen::MatrixXd Cs = 0.5 * (C + C.transpose());
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Cs, Eigen::EigenvaluesOnly);
    lmin = eig.eigenvalues().minCoeff();
    lmax = eig.eigenvalues().maxCoeff();
  }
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

UncertainTransform UncertainTransform::fromMessage(const Mat3& R, const Vec3& t, const Mat6& cov_message,
                                                   const std::optional<Vec6>& bounds, double bound_sigmas) {
  checkRotation(R, "transform rotation");
  checkFinite(t, "transform translation");
  checkCovariance(cov_message, "transform covariance");
  if (!std::isfinite(bound_sigmas) || bound_sigmas < 0.0) {
    throw InvalidInputError("bound sigma multiplier must be finite and >= 0, got " + std::to_string(bound_sigmas));
  }
  if (bounds) {
    checkFinite(*bounds, "transform worst-case bounds");
    if ((bounds->array() < 0.0).any()) {
      std::ostringstream s;
      s << "transform worst-case bounds must be >= 0: [" << bounds->transpose() << "]";
      throw InvalidInputError(s.str());
    }
  } else if (!(bound_sigmas * cov_message.diagonal().cwiseMax(0.0).cwiseSqrt()).allFinite()) {
    // Found by fuzz_conversions: a huge multiplier times a huge sigma gave an infinite worst-case bound.
    std::ostringstream s;
    s << "bound sigma multiplier " << bound_sigmas << " times the covariance's largest sigma "
      << std::sqrt(cov_message.diagonal().maxCoeff()) << " overflows";
    throw InvalidInputError(s.str());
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
  UncertainTransform T{Uninitialized{}};
  T.R_ = R;
  T.t_ = t;
  T.cov_ = fromMessageCovariance(R, cov_message);
  if (!cov_message.isZero(0.0) || !b.isZero(0.0)) {
    edgeSource(*T.sources_.resize(1), R, b);
  }
  return T;
}

UncertainTransform UncertainTransform::fromInternal(const Mat3& R, const Vec3& t, const Mat6& cov_internal,
                                                    const std::optional<Vec6>& bounds_message,
                                                    double bound_sigmas) {
  checkRotation(R, "transform rotation");
  checkCovariance(cov_internal, "transform covariance");
  return fromMessage(R, t, toMessageCovariance(R, cov_internal), bounds_message, bound_sigmas);
}

UncertainTransform UncertainTransform::fromInternalWithSources(const Mat3& R, const Vec3& t, const Mat6& cov_internal,
                                                               ErrorSourceList sources) {
  checkRotation(R, "transform rotation");
  checkFinite(t, "transform translation");
  checkCovariance(cov_internal, "transform covariance");
  for (std::size_t k = 0; k < sources.size(); ++k) {
    const ErrorSource& s = sources[k];
    const std::string what = "error source " + std::to_string(k);
    checkFinite(s.M, what + " M");
    checkFinite(s.u, what + " u");
    checkFinite(s.bound, what + " bound");
    if ((s.bound.array() < 0.0).any()) {
      std::ostringstream msg;
      msg << what << " bound must be >= 0: [" << s.bound.transpose() << "]";
      throw InvalidInputError(msg.str());
    }
  }
  UncertainTransform T{Uninitialized{}};
  T.R_ = R;
  T.t_ = t;
  T.cov_ = cov_internal;
  T.sources_ = std::move(sources);
  return T;
}

Mat6 UncertainTransform::messageCovariance() const { return toMessageCovariance(R_, cov_); }

UncertainTransform UncertainTransform::operator*(const UncertainTransform& T_b_c) const {
  // eta_ac = Ad(T_bc^-1) eta_ab + eta_bc
  UncertainTransform out{Uninitialized{}};
  out.R_.noalias() = R_ * T_b_c.R_;
  out.t_.noalias() = R_ * T_b_c.t_;
  out.t_ += t_;
  const std::size_t n = sources_.size(), m = T_b_c.sources_.size();
  if (n == 0) {
    // No source means an exactly zero covariance (every covariance enters with its edge's source).
    out.cov_ = T_b_c.cov_;
    out.sources_ = T_b_c.sources_;
    return out;
  }
  const Mat3 R_cb = T_b_c.R_.transpose();
  const Vec3 t_cb = -(R_cb * T_b_c.t_);
  out.cov_ = adjointSandwich(R_cb, t_cb, cov_);
  if (m != 0) out.cov_ += T_b_c.cov_;
  ErrorSource* d = out.sources_.resize(n + m);
  const ErrorSource* s = sources_.data();
  for (std::size_t k = 0; k < n; ++k) adjointSource(d[k], s[k], R_cb, t_cb, 1.0);
  std::copy(T_b_c.sources_.begin(), T_b_c.sources_.end(), d + n);
  return out;
}

UncertainTransform UncertainTransform::inverse() const {
  // eta_ba = -Ad(T_ab) eta_ab
  UncertainTransform out{Uninitialized{}};
  out.R_ = R_.transpose();
  out.t_.noalias() = -(out.R_ * t_);
  const std::size_t n = sources_.size();
  if (n == 0) {
    out.cov_.setZero();
    return out;
  }
  out.cov_ = adjointSandwich(R_, t_, cov_);
  ErrorSource* d = out.sources_.resize(n);
  const ErrorSource* s = sources_.data();
  for (std::size_t k = 0; k < n; ++k) adjointSource(d[k], s[k], R_, t_, -1.0);
  return out;
}

UncertainTransform UncertainTransform::inverseTimes(const UncertainTransform& T_a_c) const {
  // T_b_c = T_a_b^-1 T_a_c: eta_bc = -Ad(T_cb) eta_ab + eta_ac, T_cb = T_b_c^-1 = [R_ac^T R_ab, R_ac^T (t_ab - t_ac)].
  UncertainTransform out{Uninitialized{}};
  const Mat3 R_ba = R_.transpose();
  out.R_.noalias() = R_ba * T_a_c.R_;
  out.t_.noalias() = R_ba * (T_a_c.t_ - t_);
  const std::size_t n = sources_.size(), m = T_a_c.sources_.size();
  if (n == 0) {
    out.cov_ = T_a_c.cov_;
    out.sources_ = T_a_c.sources_;
    return out;
  }
  const Mat3 R_ca = T_a_c.R_.transpose();
  const Mat3 R_cb = R_ca * R_;
  const Vec3 t_cb = R_ca * (t_ - T_a_c.t_);
  out.cov_ = adjointSandwich(R_cb, t_cb, cov_);
  if (m != 0) out.cov_ += T_a_c.cov_;
  ErrorSource* d = out.sources_.resize(n + m);
  const ErrorSource* s = sources_.data();
  for (std::size_t k = 0; k < n; ++k) adjointSource(d[k], s[k], R_cb, t_cb, -1.0);
  std::copy(T_a_c.sources_.begin(), T_a_c.sources_.end(), d + n);
  return out;
}

UncertainTransform between(const UncertainTransform& T_w_a, const UncertainTransform& T_w_b) {
  return T_w_a.inverseTimes(T_w_b);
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
  // J_point J_source = R [M, skew(u - q) M] = [W, skew(R (u - q)) W] with W = R M.
  for (const ErrorSource& s : sources_) {
    const Mat3 W = R_ * s.M;
    const Vec3 v = R_ * (s.u - q_b);
    p.worst_case_axes += W.cwiseAbs() * s.bound.head<3>() + crossColumns(v, W).cwiseAbs() * s.bound.tail<3>();
  }
  return p;
}

Mat3 UncertainTransform::orientationCovariance() const {
  // dtheta = R alpha
  return R_ * cov_.topLeftCorner<3, 3>() * R_.transpose();
}

Vec3 UncertainTransform::orientationWorstCaseAxes() const {
  Vec3 c = Vec3::Zero();
  // R [0 M]: only the dtheta columns contribute.
  for (const ErrorSource& s : sources_) c += (R_ * s.M).cwiseAbs() * s.bound.tail<3>();
  return c;
}

}  // namespace surgnav
