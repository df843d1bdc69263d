#include "surgnav/core/bounded_error.h"

#include <cmath>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "surgnav/core/errors.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

WorstCase3 boundedWorstCase(const Eigen::Matrix<double, 3, 6>& G, const BoundedErrorResult& a, double eps,
                            double beta) {
  if (!std::isfinite(eps) || eps < 0.0 || !std::isfinite(beta) || beta < 0.0) {
    std::ostringstream s;
    s << "error bounds must be finite and >= 0 (m): marker_bound " << eps << ", model_bound " << beta;
    throw InvalidInputError(s.str());
  }
  if (beta > 0.0 && !a.with_model_errors) {
    throw InvalidInputError("model_bound " + std::to_string(beta) +
                            " m given, but the analysis was made without model-point errors");
  }
  const Eigen::MatrixXd C = G * a.sensitivity;  // 3 x (3N or 6N)
  const Eigen::Index n3 = 3 * static_cast<Eigen::Index>(a.marker_count);
  WorstCase3 w;
  w.axes = eps * C.leftCols(n3).cwiseAbs().rowwise().sum();
  if (a.with_model_errors) w.axes += beta * C.rightCols(n3).cwiseAbs().rowwise().sum();
  w.norm = w.axes.norm();
  return w;
}

BoundedErrorResult boundedErrorAnalysis(const std::vector<Vec3>& b, const std::vector<Vec3>& v, double eps,
                                        double beta, const std::vector<Vec3>& tips) {
  if (!std::isfinite(eps) || eps < 0.0 || !std::isfinite(beta) || beta < 0.0) {
    std::ostringstream s;
    s << "error bounds must be finite and >= 0 (m): marker_bound " << eps << ", model_bound " << beta;
    throw InvalidInputError(s.str());
  }
  for (std::size_t i = 0; i < tips.size(); ++i) {
    if (!tips[i].allFinite()) throw InvalidInputError("tip " + std::to_string(i) + " is not finite");
  }
  RegistrationProblem P;
  P.fixed_points = v;
  P.moving_points = b;
  P.fle_rms = 0.0;
  const RegistrationResult reg = registerPoints(P);  // validates, refuses degenerate layouts
  BoundedErrorResult a;
  a.T_tracker_body.R = reg.T_fixed_moving.rotation();
  a.T_tracker_body.t = reg.T_fixed_moving.translation();
  const std::size_t n = b.size();
  Mat6 M = Mat6::Zero();
  std::vector<Mat36> A(n);
  for (std::size_t k = 0; k < n; ++k) {
    A[k].leftCols<3>() = -skew(b[k]);
    A[k].rightCols<3>().setIdentity();
    M += A[k].transpose() * A[k];
  }
  Eigen::SelfAdjointEigenSolver<Mat6> eig(M);
  const Mat6 Minv =
      eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  const bool with_beta = beta > 0.0;
  a.marker_count = static_cast<int>(n);
  a.with_model_errors = with_beta;
  a.sensitivity.resize(6, (with_beta ? 6 : 3) * static_cast<Eigen::Index>(n));
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Matrix<double, 6, 3> MA = Minv * A[k].transpose();
    a.sensitivity.middleCols<3>(3 * k) = MA * a.T_tracker_body.R.transpose();
    if (with_beta) a.sensitivity.middleCols<3>(3 * (n + k)) = -MA;
  }
  Eigen::Matrix<double, 3, 6> G = Eigen::Matrix<double, 3, 6>::Zero();
  G.leftCols<3>() = a.T_tracker_body.R;
  a.rotation = boundedWorstCase(G, a, eps, beta);
  G.setZero();
  G.leftCols<3>().setIdentity();
  a.rotation_body = boundedWorstCase(G, a, eps, beta);
  G.setZero();
  G.rightCols<3>() = a.T_tracker_body.R;
  a.translation = boundedWorstCase(G, a, eps, beta);
  a.message_bounds << a.translation.axes, a.rotation.axes;
  for (const Vec3& q : tips) {
    G.leftCols<3>() = -a.T_tracker_body.R * skew(q);
    G.rightCols<3>() = a.T_tracker_body.R;
    a.tips_tracker.push_back(a.T_tracker_body.R * q + a.T_tracker_body.t);
    a.tips.push_back(boundedWorstCase(G, a, eps, beta));
  }
  return a;
}

}  // namespace surgnav
