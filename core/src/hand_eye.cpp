#include "surgnav/core/hand_eye.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "surgnav/core/error_bounds.h"  // chi2inv
#include "surgnav/core/errors.h"
#include "surgnav/core/pivot_calibration.h"  // chi3Median()
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kOutlierFloor = 1e-9;  // rad or m: residuals below this are never outliers

using Mat6x12 = Eigen::Matrix<double, 6, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat9x18 = Eigen::Matrix<double, 9, 18>;

// Coefficient of skew(phi)^2 in the inverse SO(3) Jacobians: 1/theta^2 - (1 + cos theta) / (2 theta sin theta).
double inverseJacobianCoefficient(double theta) {
  if (theta < 1e-3) return 1.0 / 12.0 + theta * theta / 720.0;
  return 1.0 / (theta * theta) - (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta));
}

// log(R Exp(d)) = phi + Jr^-1(phi) d and log(Exp(d) R) = phi + Jl^-1(phi) d to first order.
Mat3 inverseRightJacobian(const Vec3& phi) {
  const Mat3 K = skew(phi);
  return Mat3::Identity() + 0.5 * K + inverseJacobianCoefficient(phi.norm()) * K * K;
}
Mat3 inverseLeftJacobian(const Vec3& phi) {
  const Mat3 K = skew(phi);
  return Mat3::Identity() - 0.5 * K + inverseJacobianCoefficient(phi.norm()) * K * K;
}

// X <- X [Exp(alpha), eps]: the core's right perturbation (uncertain_transform.h).
RigidPose retract(const RigidPose& T, const Vec3& alpha, const Vec3& eps) {
  return RigidPose{T.R * expSO3(alpha), T.t + T.R * eps};
}

double median(std::vector<double> v) {
  const std::size_t n = v.size(), h = n / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double hi = v[h];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + h));
}

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Validated, re-orthonormalised copies of the input poses.
std::vector<RigidPose> checkedPoses(const std::vector<RigidPose>& poses, const char* field, double tolerance) {
  std::vector<RigidPose> out(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const RigidPose& T = poses[i];
    const std::string name = std::string("hand-eye: ") + field + "[" + std::to_string(i) + "]";
    if (!T.R.allFinite() || !T.t.allFinite()) throw InvalidInputError(name + " is not finite (NaN or Inf)");
    const double dev = (T.R.transpose() * T.R - Mat3::Identity()).cwiseAbs().maxCoeff();
    const double det = T.R.determinant();
    if (dev > tolerance || det <= 0.0) {
      throw InvalidInputError(name + ".R is not a rotation: max|R^T R - I| = " + fmt(dev) + ", det " + fmt(det) +
                              ", tolerance " + fmt(tolerance));
    }
    out[i] = RigidPose{orthonormalizeSvd(T.R), T.t};
  }
  return out;
}

// The per-pose quantities of one linearisation.
struct Linearisation {
  std::vector<Vec6> e;       // [phi; tau] per used pose
  std::vector<Mat6x12> J;    // de/dtheta per used pose
  Mat12 normal = Mat12::Zero();
  Vec12 gradient = Vec12::Zero();
  double cost = 0.0;
};

class Solver {
 public:
  Solver(const std::vector<RigidPose>& A, const std::vector<RigidPose>& B, double w) : A_(A), B_(B), w2_(w * w) {}

  Vec6 residual(std::size_t i, const RigidPose& X, const RigidPose& Y) const {
    const RigidPose E = (A_[i] * X).inverse() * (Y * B_[i]);
    Vec6 e;
    e.head<3>() = logSO3(E.R);
    e.tail<3>() = E.t;
    return e;
  }

  double weightedNorm2(const Vec6& e) const { return w2_ * e.head<3>().squaredNorm() + e.tail<3>().squaredNorm(); }

  double cost(const std::vector<std::size_t>& used, const RigidPose& X, const RigidPose& Y) const {
    double c = 0.0;
    for (std::size_t i : used) c += weightedNorm2(residual(i, X, Y));
    return c;
  }

  void linearise(const std::vector<std::size_t>& used, const RigidPose& X, const RigidPose& Y,
                 Linearisation& L) const {
    const std::size_t n = used.size();
    L.e.resize(n);
    L.J.resize(n);
    L.normal.setZero();
    L.gradient.setZero();
    L.cost = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = used[k];
      const RigidPose E = (A_[i] * X).inverse() * (Y * B_[i]);
      const Vec3 phi = logSO3(E.R);
      const Vec3& tau = E.t;
      const Mat3 M = X.R.transpose() * A_[i].R.transpose() * Y.R;
      Mat6x12& J = L.J[k];
      J.setZero();
      J.block<3, 3>(0, 0) = -inverseLeftJacobian(phi);
      J.block<3, 3>(3, 0) = skew(tau);
      J.block<3, 3>(3, 3) = -Mat3::Identity();
      J.block<3, 3>(0, 6) = inverseRightJacobian(phi) * B_[i].R.transpose();
      J.block<3, 3>(3, 6) = -M * skew(B_[i].t);
      J.block<3, 3>(3, 9) = M;
      Vec6& e = L.e[k];
      e << phi, tau;
      Mat6x12 WJ = J;
      WJ.topRows<3>() *= w2_;
      L.normal.noalias() += J.transpose() * WJ;
      L.gradient.noalias() += WJ.transpose() * e;
      L.cost += weightedNorm2(e);
    }
  }

  double w2() const { return w2_; }

 private:
  const std::vector<RigidPose>& A_;
  const std::vector<RigidPose>& B_;
  double w2_;
};

// Shah (2013) Kronecker-product closed form over the used poses.
void closedForm(const std::vector<RigidPose>& A, const std::vector<RigidPose>& B, const std::vector<std::size_t>& used,
                RigidPose& X, RigidPose& Y) {
  // Dynamic sizes for the 18x18 and 21x21 systems: fixed-size ones this large only slow the compiler.
  Eigen::MatrixXd KtK = Eigen::MatrixXd::Zero(18, 18);
  const Mat3 I = Mat3::Identity();
  for (std::size_t i : used) {
    Mat9x18 K;
    // vec(R_A R_X) = (I (x) R_A) vec R_X, vec(R_Y R_B) = (R_B^T (x) I) vec R_Y (column-major vec).
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        K.block<3, 3>(3 * r, 3 * c) = I(r, c) * A[i].R;
        K.block<3, 3>(3 * r, 9 + 3 * c) = -B[i].R(c, r) * I;
      }
    }
    KtK.noalias() += K.transpose() * K;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(KtK);
  const Eigen::VectorXd v = eig.eigenvectors().col(0);
  Mat3 Rx = Eigen::Map<const Mat3>(v.data());
  Mat3 Ry = Eigen::Map<const Mat3>(v.data() + 9);
  if (Rx.determinant() < 0.0) Rx = -Rx, Ry = -Ry;
  X.R = orthonormalizeSvd(Rx);
  Y.R = orthonormalizeSvd(Ry);
  // [R_Ai, -I] [t_X; t_Y] = R_Y t_Bi - t_Ai: normal equations sum [I, -R_A^T; -R_A, I].
  Mat6 NtN = Mat6::Zero();
  Vec6 rhs = Vec6::Zero();
  for (std::size_t i : used) {
    const Vec3 c = Y.R * B[i].t - A[i].t;
    NtN.topLeftCorner<3, 3>() += I;
    NtN.topRightCorner<3, 3>() -= A[i].R.transpose();
    NtN.bottomLeftCorner<3, 3>() -= A[i].R;
    NtN.bottomRightCorner<3, 3>() += I;
    rhs.head<3>() += A[i].R.transpose() * c;
    rhs.tail<3>() -= c;
  }
  const Vec6 t = NtN.llt().solve(rhs);
  X.t = t.head<3>();
  Y.t = t.tail<3>();
  if (!X.t.allFinite() || !Y.t.allFinite()) X.t.setZero(), Y.t.setZero();
}

// RMS spread of the hand rotations about their second principal axis (rad).
double rotationSpread(const std::vector<RigidPose>& A, const std::vector<std::size_t>& used) {
  Mat3 sum = Mat3::Zero();
  for (std::size_t i : used) sum += A[i].R;
  const Mat3 Rbar = orthonormalizeSvd(sum);
  std::vector<Vec3> w;
  w.reserve(used.size());
  Vec3 mean = Vec3::Zero();
  for (std::size_t i : used) {
    w.push_back(logSO3(Rbar.transpose() * A[i].R));
    mean += w.back();
  }
  mean /= static_cast<double>(w.size());
  Mat3 S = Mat3::Zero();
  for (const Vec3& v : w) S += (v - mean) * (v - mean).transpose();
  S /= static_cast<double>(w.size());
  // The dynamic-size solver shared with the other eigenproblems here (each fixed-size one costs compile time).
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Eigen::MatrixXd(S), Eigen::EigenvaluesOnly);  // ascending
  return std::sqrt(std::max(eig.eigenvalues()(1), 0.0));
}

// Condition of the Jacobi-scaled normal matrix D N D, D = diag(N)^-1/2 (see the header).
double scaledCondition(const Mat12& N) {
  const Vec12 d = N.diagonal();
  if (!(d.minCoeff() > 0.0)) return std::numeric_limits<double>::infinity();
  const Vec12 s = d.cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd Ns = s.asDiagonal() * N * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Ns, Eigen::EigenvaluesOnly);
  const double lmin = eig.eigenvalues()(0), lmax = eig.eigenvalues()(11);
  if (!(lmin > 0.0)) return std::numeric_limits<double>::infinity();
  return std::sqrt(lmax / lmin);
}

// The expected residual scatter L(C) = N C - K C - C K^T + sum_i J_i P Q(C) P J_i^T (see the header), built from
// the 21 row Gram matrices T_ab = sum_i j_ia j_ib^T (12x12, j_ia = row a of J_i as a column, a <= b). With the
// per-row weights W = diag(v) (v_a = w^2 for the rotation rows, 1 for the translation rows):
//   Q(C) = sum_ab C_ab v_a v_b T_ab,   K_rs = v_s <P, T_sr>,   (sum_i J_i G J_i^T)_rs = <G, T_rs>,
// <.,.> the Frobenius product (P and G symmetric, T_ba = T_ab^T). Everything is O(N) with 12x12 blocks.
class ScatterModel {
 public:
  ScatterModel(const Linearisation& L, const Mat12& P, double w2) : P_(P), n_(static_cast<double>(L.J.size())) {
    for (int a = 0; a < 6; ++a) v_(a) = a < 3 ? w2 : 1.0;
    for (Mat12& T : T_) T.setZero();
    for (const Mat6x12& J : L.J) {
      for (int a = 0; a < 6; ++a)
        for (int b = a; b < 6; ++b) T_[index(a, b)].noalias() += J.row(a).transpose() * J.row(b);
    }
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) K_(r, c) = v_(c) * P_.cwiseProduct(T(r, c)).sum();
  }

  Mat12 Q(const Mat6& C) const {
    Mat12 q = Mat12::Zero();
    for (int a = 0; a < 6; ++a) {
      q += C(a, a) * v_(a) * v_(a) * T_[index(a, a)];
      for (int b = a + 1; b < 6; ++b) {
        const Mat12& Tab = T_[index(a, b)];
        q += (C(a, b) * v_(a) * v_(b)) * (Tab + Tab.transpose());
      }
    }
    return q;
  }

  // L(E_ab) for the basis matrix E_ab = e_a e_b^T + e_b e_a^T (E_aa = e_a e_a^T): Q(E_ab) is one Gram matrix.
  Mat6 applyBasis(int a, int b) const {
    const Vec6 ea = Vec6::Unit(a), eb = Vec6::Unit(b);
    const Mat6 E = a == b ? Mat6(ea * ea.transpose()) : Mat6(ea * eb.transpose() + eb * ea.transpose());
    const Mat12& Tab = T_[index(a, b)];
    const Mat12 q = a == b ? Mat12(v_(a) * v_(a) * Tab) : Mat12((v_(a) * v_(b)) * (Tab + Tab.transpose()));
    return finish(E, q);
  }

 private:
  static int index(int a, int b) { return a * 6 - a * (a - 1) / 2 + (b - a); }  // a <= b, row-major upper

  Mat6 finish(const Mat6& C, const Mat12& q) const {
    const Mat12 PQ = P_.lazyProduct(q);
    const Mat12 G = PQ.lazyProduct(P_);
    Mat6 out = n_ * C - K_ * C - C * K_.transpose();
    for (int r = 0; r < 6; ++r) {
      for (int c = r; c < 6; ++c) {
        const double g = G.cwiseProduct(T_[index(r, c)]).sum();
        out(r, c) += g;
        if (c != r) out(c, r) += g;
      }
    }
    return out;
  }
  Mat12 T(int a, int b) const { return a <= b ? T_[index(a, b)] : Mat12(T_[index(b, a)].transpose()); }

  const Mat12& P_;
  double n_;
  Vec6 v_;
  Mat12 T_[21];
  Mat6 K_;
};

Mat6 clipToPsd(const Mat6& C, double* most_negative) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Eigen::MatrixXd(0.5 * (C + C.transpose())));
  Vec6 l = eig.eigenvalues();
  *most_negative = std::min(0.0, l(0)) / std::max(l(5), std::numeric_limits<double>::min());
  l = l.cwiseMax(0.0);
  return eig.eigenvectors() * l.asDiagonal() * eig.eigenvectors().transpose();
}

// The isotropic model C = s_r^2 Dr + s_t^2 Dt fitted to the traces of S over the rotation and translation blocks:
// [tr_r L(Dr), tr_r L(Dt); tr_t L(Dr), tr_t L(Dt)] [s_r^2; s_t^2] = [tr_r S; tr_t S]. `expected` = L(C).
Mat6 isotropicResidualCovariance(const ScatterModel& model, const Mat6& S, Mat6* expected) {
  const Mat6 Lr = model.applyBasis(0, 0) + model.applyBasis(1, 1) + model.applyBasis(2, 2);
  const Mat6 Lt = model.applyBasis(3, 3) + model.applyBasis(4, 4) + model.applyBasis(5, 5);
  const double a = Lr.diagonal().head<3>().sum(), b = Lt.diagonal().head<3>().sum();
  const double c = Lr.diagonal().tail<3>().sum(), d = Lt.diagonal().tail<3>().sum();
  const double sr = S.diagonal().head<3>().sum(), st = S.diagonal().tail<3>().sum();
  const double det = a * d - b * c;
  const double vr = std::max((d * sr - b * st) / det, 0.0), vt = std::max((a * st - c * sr) / det, 0.0);
  *expected = vr * Lr + vt * Lt;
  Mat6 C = Mat6::Zero();
  C.diagonal() << vr, vr, vr, vt, vt, vt;
  return C;
}

// The full model: the symmetric C with L(C) = S (21 linear equations, one per upper-triangle entry).
Mat6 fullResidualCovariance(const ScatterModel& model, const Mat6& S) {
  // Dynamic sizes: a fixed-size 21x21 LU only slows the compiler.
  Eigen::MatrixXd M(21, 21);
  Eigen::VectorXd b(21);
  int k = 0;
  for (int a = 0; a < 6; ++a) {
    for (int c = a; c < 6; ++c, ++k) {
      const Mat6 LE = model.applyBasis(a, c);
      int m = 0;
      for (int r = 0; r < 6; ++r)
        for (int s = r; s < 6; ++s, ++m) M(m, k) = LE(r, s);
    }
  }
  int m = 0;
  for (int r = 0; r < 6; ++r)
    for (int s = r; s < 6; ++s, ++m) b(m) = S(r, s);
  const Eigen::VectorXd x = M.partialPivLu().solve(b);
  Mat6 C;
  k = 0;
  for (int a = 0; a < 6; ++a)
    for (int c = a; c < 6; ++c, ++k) C(a, c) = C(c, a) = x(k);
  return C;
}

// Likelihood-ratio statistic of "S ~ Wishart with E[S] = M0" (M0 = L(C_iso)) against a free covariance, with
// nu = N - 2 degrees of freedom (6N - 12 residual dof over 6 components) and Bartlett's factor
// 1 - (2p + 1 - 2 / (p + 1)) / (6 nu), p = 6: nu [tr(M0^-1 S) - log det(M0^-1 S) - 6], ~ chi2(19) under the
// isotropic model (21 free parameters against 2). Returns -1 when S or M0 is singular (exact data): not testable.
double isotropyStatistic(const Mat6& S, const Mat6& M0, double nu) {
  const Eigen::LLT<Mat6> llt0(0.5 * (M0 + M0.transpose()));
  const Eigen::LLT<Mat6> llts(0.5 * (S + S.transpose()));
  if (llt0.info() != Eigen::Success || llts.info() != Eigen::Success || !(nu > 2.2)) return -1.0;
  const Mat6 L0 = llt0.matrixL(), Ls = llts.matrixL();
  const double logdet0 = 2.0 * L0.diagonal().array().log().sum(), logdets = 2.0 * Ls.diagonal().array().log().sum();
  const double tr = llt0.solve(S).trace();
  if (!std::isfinite(logdet0) || !std::isfinite(logdets) || !std::isfinite(tr)) return -1.0;
  const double bartlett = 1.0 - (13.0 - 2.0 / 7.0) / (6.0 * nu);
  return std::max(0.0, bartlett * nu * (tr - (logdets - logdet0) - 6.0));
}

// One fit over the used poses: gates, Levenberg-Marquardt from (X, Y), final linearisation.
struct Fit {
  RigidPose X, Y;
  Linearisation L;
  Mat12 P = Mat12::Zero();
  double spread = 0.0, condition = 0.0;
  int iterations = 0;
};

}  // namespace

HandEyeResult calibrateHandEye(const HandEyeProblem& p) {
  if (!(std::isfinite(p.rotation_weight) && p.rotation_weight > 0.0)) {
    throw InvalidInputError("hand-eye: rotation_weight " + fmt(p.rotation_weight) + " m/rad must be finite and > 0");
  }
  if (!(std::isfinite(p.outlier_sigmas) && p.outlier_sigmas > 0.0)) {
    throw InvalidInputError("hand-eye: outlier_sigmas " + fmt(p.outlier_sigmas) + " must be finite and > 0");
  }
  if (p.min_poses < 3) {
    throw InvalidInputError("hand-eye: min_poses " + std::to_string(p.min_poses) + " must be >= 3");
  }
  if (!(p.min_rotation_spread >= 0.0) || !(p.max_condition > 1.0) || !(p.rotation_tolerance >= 0.0) ||
      p.max_iterations < 1) {
    throw InvalidInputError("hand-eye: options out of range: min_rotation_spread " + fmt(p.min_rotation_spread) +
                            " rad (>= 0), max_condition " + fmt(p.max_condition) + " (> 1), rotation_tolerance " +
                            fmt(p.rotation_tolerance) + " (>= 0), max_iterations " +
                            std::to_string(p.max_iterations) + " (>= 1)");
  }
  if (!(p.isotropy_confidence > 0.0 && p.isotropy_confidence < 1.0)) {
    throw InvalidInputError("hand-eye: isotropy_confidence " + fmt(p.isotropy_confidence) + " must be in (0, 1)");
  }
  if (p.hand_poses.size() != p.sensor_poses.size()) {
    throw InvalidInputError("hand-eye: hand_poses has " + std::to_string(p.hand_poses.size()) +
                            " entries, sensor_poses " + std::to_string(p.sensor_poses.size()) + " (must be equal)");
  }
  const std::vector<RigidPose> A = checkedPoses(p.hand_poses, "hand_poses", p.rotation_tolerance);
  const std::vector<RigidPose> B = checkedPoses(p.sensor_poses, "sensor_poses", p.rotation_tolerance);
  const std::size_t N = A.size();
  if (N < p.min_poses) {
    throw DegenerateInputError("hand-eye: " + std::to_string(N) + " poses, at least " +
                               std::to_string(p.min_poses) + " needed (min_poses)");
  }

  const Solver solver(A, B, p.rotation_weight);
  const double w2 = solver.w2();

  auto fit = [&](const std::vector<std::size_t>& used, const Fit* start, const std::string& stage) {
    Fit f;
    if (used.size() < p.min_poses) {
      throw DegenerateInputError("hand-eye: " + std::to_string(used.size()) + " poses left " + stage +
                                 ", at least " + std::to_string(p.min_poses) + " needed (min_poses; " +
                                 std::to_string(N - used.size()) + " of " + std::to_string(N) +
                                 " rejected as outliers)");
    }
    f.spread = rotationSpread(A, used);
    if (f.spread < p.min_rotation_spread) {
      throw DegenerateInputError("hand-eye: rotation spread " + fmt(f.spread * kRadToDeg) +
                                 " deg of the hand poses " + stage + " is below the minimum " +
                                 fmt(p.min_rotation_spread * kRadToDeg) +
                                 " deg (RMS about the second principal axis: AX = YB needs rotations about two "
                                 "non-parallel axes)");
    }
    if (start) {
      f.X = start->X;
      f.Y = start->Y;
    } else {
      closedForm(A, B, used, f.X, f.Y);
    }
    // Levenberg-Marquardt with Marquardt's diagonal scaling.
    solver.linearise(used, f.X, f.Y, f.L);
    double lambda = 1e-6;
    for (int it = 0; it < p.max_iterations; ++it) {
      Mat12 damped = f.L.normal;
      damped.diagonal() *= 1.0 + lambda;
      const Vec12 step = -damped.ldlt().solve(f.L.gradient);
      if (!step.allFinite()) break;
      // Decrease of the cost predicted by the Gauss-Newton model: -(2 g.step + step^T N step).
      const double predicted = -(2.0 * f.L.gradient.dot(step) + step.dot(f.L.normal * step));
      const bool converged = !(predicted > 1e-12 * f.L.cost + 1e-30);
      const RigidPose X1 = retract(f.X, step.segment<3>(0), step.segment<3>(3));
      const RigidPose Y1 = retract(f.Y, step.segment<3>(6), step.segment<3>(9));
      const double c1 = solver.cost(used, X1, Y1);
      ++f.iterations;
      if (c1 <= f.L.cost) {
        f.X = X1;
        f.Y = Y1;
        solver.linearise(used, f.X, f.Y, f.L);
        lambda = std::max(lambda / 10.0, 1e-12);
      } else {
        lambda *= 10.0;
      }
      if (converged || lambda > 1e12) break;
    }
    f.condition = scaledCondition(f.L.normal);
    if (!(f.condition <= p.max_condition)) {
      throw DegenerateInputError("hand-eye: normal matrix condition " + fmt(f.condition) + " " + stage +
                                 " is above the maximum " + fmt(p.max_condition) +
                                 " (the poses do not determine X and Y)");
    }
    f.P = f.L.normal.ldlt().solve(Mat12::Identity());
    f.P = (0.5 * (f.P + f.P.transpose())).eval();  // eval: no aliasing
    return f;
  };

  std::vector<std::size_t> used(N);
  for (std::size_t i = 0; i < N; ++i) used[i] = i;
  Fit f = fit(used, nullptr, "(all poses)");
  int iterations = f.iterations;
  HandEyeResult res;

  if (p.reject_outliers) {
    const double gate = p.outlier_sigmas * std::sqrt(3.0);
    for (;;) {
      std::vector<double> rot(used.size()), tra(used.size());
      for (std::size_t k = 0; k < used.size(); ++k) {
        rot[k] = f.L.e[k].head<3>().norm();
        tra[k] = f.L.e[k].tail<3>().norm();
      }
      const double sr = median(rot) / chi3Median(), st = median(tra) / chi3Median();
      std::size_t worst = used.size();
      double worst_ratio = 1.0;
      for (std::size_t k = 0; k < used.size(); ++k) {
        const double ur = rot[k] > kOutlierFloor ? rot[k] / std::max(gate * sr, kOutlierFloor) : 0.0;
        const double ut = tra[k] > kOutlierFloor ? tra[k] / std::max(gate * st, kOutlierFloor) : 0.0;
        const double u = std::max(ur, ut);
        if (u > worst_ratio) {
          worst_ratio = u;
          worst = k;
        }
      }
      if (worst == used.size()) break;
      res.outliers.push_back(used[worst]);
      if (3 * res.outliers.size() > N) {
        throw DegenerateInputError("hand-eye: more than a third of the poses are outliers (" +
                                   std::to_string(res.outliers.size()) + " of " + std::to_string(N) +
                                   " rejected, limit " + std::to_string(N / 3) +
                                   "): the hand and sensor poses do not agree");
      }
      used.erase(used.begin() + static_cast<std::ptrdiff_t>(worst));
      const Fit previous = f;
      f = fit(used, &previous, "after outlier rejection");
      iterations += f.iterations;
    }
    std::sort(res.outliers.begin(), res.outliers.end());
  }

  // Residual covariance and the sandwich.
  const std::size_t n = used.size();
  Mat6 S = Mat6::Zero();
  double ss_rot = 0.0, ss_tra = 0.0;
  for (const Vec6& e : f.L.e) {
    S.noalias() += e * e.transpose();
    ss_rot += e.head<3>().squaredNorm();
    ss_tra += e.tail<3>().squaredNorm();
  }
  const ScatterModel model(f.L, f.P, w2);
  Mat6 expected_iso;
  Mat6 C = isotropicResidualCovariance(model, S, &expected_iso);
  res.isotropy_statistic = isotropyStatistic(S, expected_iso, static_cast<double>(n) - 2.0);
  res.isotropy_limit = chi2inv(p.isotropy_confidence, 19);
  switch (p.residual_model) {
    case HandEyeResidualModel::kIsotropic: res.full_residual_covariance = false; break;
    case HandEyeResidualModel::kFull: res.full_residual_covariance = true; break;
    case HandEyeResidualModel::kAuto:
      res.full_residual_covariance = n >= p.full_covariance_min_poses && res.isotropy_statistic > res.isotropy_limit;
      break;
  }
  if (res.full_residual_covariance) {
    double most_negative = 0.0;
    C = clipToPsd(fullResidualCovariance(model, S), &most_negative);
    if (most_negative < -0.05) {
      res.warnings.push_back("the full residual covariance had a negative eigenvalue (" + fmt(most_negative) +
                             " of the largest), clipped to 0: few poses for the full 6x6 model");
    }
    if (p.residual_model == HandEyeResidualModel::kAuto) {
      res.warnings.push_back("residuals are not isotropic per block (statistic " + fmt(res.isotropy_statistic) +
                             " above " + fmt(res.isotropy_limit) + "): covariance from the full 6x6 residual model");
    }
  } else if (p.residual_model == HandEyeResidualModel::kAuto && res.isotropy_statistic > res.isotropy_limit) {
    res.warnings.push_back("residuals are not isotropic per block (statistic " + fmt(res.isotropy_statistic) +
                           " above " + fmt(res.isotropy_limit) + ") but only " + std::to_string(n) +
                           " poses are used (the full 6x6 model needs " +
                           std::to_string(p.full_covariance_min_poses) + "): the covariance may be misstated");
  }
  // lazyProduct: coefficient-based 12x12 products (no GEMM blocking for matrices this small).
  const Mat12 QP = model.Q(C).lazyProduct(f.P);
  Mat12 cov = f.P.lazyProduct(QP);
  cov = (0.5 * (cov + cov.transpose())).eval();  // eval: no aliasing
  if (!cov.allFinite() || !C.allFinite()) {
    throw DegenerateInputError("hand-eye: the covariance is not finite (condition " + fmt(f.condition) + ")");
  }
  // Internal [alpha_X; eps_X; beta_Y; gamma_Y] (child frames) -> message [dt_X; dtheta_X; dt_Y; dtheta_Y].
  Mat12 Pm = Mat12::Zero();
  Pm.topLeftCorner<6, 6>() = messageFromInternalJacobian(f.X.R);
  Pm.bottomRightCorner<6, 6>() = messageFromInternalJacobian(f.Y.R);
  const Mat12 covPt = cov.lazyProduct(Pm.transpose());
  res.joint_covariance = Pm.lazyProduct(covPt);
  res.joint_covariance = (0.5 * (res.joint_covariance + res.joint_covariance.transpose())).eval();  // eval: no aliasing
  try {
    res.hand_to_target = UncertainTransform::fromMessage(f.X.R, f.X.t, res.joint_covariance.topLeftCorner<6, 6>());
    res.base_to_sensor =
        UncertainTransform::fromMessage(f.Y.R, f.Y.t, res.joint_covariance.bottomRightCorner<6, 6>());
  } catch (const InvalidInputError& e) {
    // Only reachable with max_condition raised far above its default: a (nearly) singular normal matrix.
    throw DegenerateInputError("hand-eye: the covariance is not determined (condition " + fmt(f.condition) +
                               "): " + e.what());
  }
  // C in message order [dtau; dphi] (E_i ~ identity, so only the order changes).
  Mat6 swap = Mat6::Zero();
  swap.topRightCorner<3, 3>().setIdentity();
  swap.bottomLeftCorner<3, 3>().setIdentity();
  res.residual_covariance = swap * C * swap.transpose();

  res.rotation_residuals.resize(N);
  res.translation_residuals.resize(N);
  for (std::size_t i = 0; i < N; ++i) {
    const Vec6 e = solver.residual(i, f.X, f.Y);
    res.rotation_residuals[i] = e.head<3>().norm();
    res.translation_residuals[i] = e.tail<3>().norm();
  }
  res.rotation_residual_rms = std::sqrt(ss_rot / static_cast<double>(n));
  res.translation_residual_rms = std::sqrt(ss_tra / static_cast<double>(n));
  res.weighted_residual_rms = std::sqrt(f.L.cost / static_cast<double>(n));
  res.rotation_spread = f.spread;
  res.condition = f.condition;
  res.iterations = iterations;

  // Efficiency note: the best weight is sigma_t / sigma_r of the residuals.
  const double sr2 = C.topLeftCorner<3, 3>().trace() / 3.0, st2 = C.bottomRightCorner<3, 3>().trace() / 3.0;
  if (sr2 > 0.0 && st2 > 0.0) {
    const double best = std::sqrt(st2 / sr2);
    if (p.rotation_weight > 10.0 * best || p.rotation_weight < 0.1 * best) {
      res.warnings.push_back("rotation_weight " + fmt(p.rotation_weight) +
                             " m/rad is far from the residuals' sigma_t / sigma_r = " + fmt(best) +
                             " m/rad: the covariance is still valid, but that weight would give a tighter estimate");
    }
  }
  return res;
}

}  // namespace surgnav
