#include "surgnav/core/pivot_calibration.h"

#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

struct Fit {
  Vec3 tip, post;
  Mat6 ata_inv;
  double cond = 0.0, spread = 0.0, ss = 0.0;
  Vec3 ss_axes = Vec3::Zero();
  int n = 0;
  std::vector<double> dist;  // |r_k| per input pose (used poses only; 0 for the others)
};

// trace(A^T B) = 1 + 2 cos(angle between A and B): monotone in the angle, no acos needed to compare.
inline double traceAtB(const Mat3& A, const Mat3& B) { return A.cwiseProduct(B).sum(); }

double angleFromTrace(double tr) {
  const double c = 0.5 * (tr - 1.0);
  return std::acos(std::max(-1.0, std::min(1.0, c)));
}

// Nearest rotation of an almost-orthonormal R: Newton-Schulz polar iterations R <- R (3I - R^T R) / 2
// (quadratic convergence; from 1e-2 to 1e-16 in four steps), SVD projection if that has not converged.
Mat3 reorthonormalize(const Mat3& R) {
  Mat3 X = R;
  for (int i = 0; i < 4; ++i) {
    const Mat3 E = X.transpose() * X - Mat3::Identity();
    if (E.cwiseAbs().maxCoeff() < 1e-15) return X;
    X = X - 0.5 * X * E;
  }
  if ((X.transpose() * X - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-13) return X;
  return orthonormalizeSvd(R);
}

}  // namespace

PivotCalibrationResult pivotCalibration(const std::vector<ToolPose>& poses, const PivotCalibrationOptions& o) {
  const std::size_t N = poses.size();
  if (o.min_poses < 3 || !(o.outlier_sigmas > 0.0) || o.max_outlier_iterations < 0 ||
      !(o.max_condition_number > 1.0) || !(o.min_angular_spread >= 0.0)) {
    throw InvalidInputError("pivot calibration options out of range (min_poses >= 3, outlier_sigmas > 0, "
                            "max_outlier_iterations >= 0, max_condition_number > 1, min_angular_spread >= 0)");
  }
  // Validate and re-orthonormalise.
  std::vector<Mat3> R(N);
  for (std::size_t k = 0; k < N; ++k) {
    if (!poses[k].R.allFinite() || !poses[k].p.allFinite()) {
      throw InvalidInputError("pose " + std::to_string(k) + " is not finite");
    }
    const double dev = (poses[k].R.transpose() * poses[k].R - Mat3::Identity()).cwiseAbs().maxCoeff();
    if (dev > o.rotation_tolerance || poses[k].R.determinant() <= 0.0) {
      std::ostringstream s;
      s << "pose " << k << " rotation is not a rotation: max |R^T R - I| = " << dev << ", det "
        << poses[k].R.determinant() << ", tolerance " << o.rotation_tolerance;
      throw InvalidInputError(s.str());
    }
    R[k] = reorthonormalize(poses[k].R);
  }
  if (N < static_cast<std::size_t>(o.min_poses)) {
    std::ostringstream s;
    s << "pivot calibration needs at least " << o.min_poses << " poses, got " << N;
    throw DegenerateInputError(s.str());
  }

  PivotCalibrationResult res;
  res.used.assign(N, true);

  auto fit = [&](const std::vector<bool>& used, const char* stage) {
    Fit f;
    Mat3 Rsum = Mat3::Zero();
    Vec3 psum = Vec3::Zero();
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      Rsum += R[k];
      psum += poses[k].p;
      ++f.n;
    }
    if (f.n < o.min_poses) {
      std::ostringstream s;
      s << "pivot calibration needs at least " << o.min_poses << " poses, " << f.n << " left " << stage;
      throw DegenerateInputError(s.str());
    }
    const double n = f.n;
    const Mat3 Rbar = Rsum / n;
    const Vec3 pbar = psum / n;
    // Angular spread: two-sweep farthest point from the chordal mean.
    const Mat3 Rmean = orthonormalizeSvd(Rbar);  // chordal mean (proper rotation by the SVD projection)
    std::size_t a = 0;
    double tmin = 4.0;  // trace in [-1, 3]; the smallest is the largest angle
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      const double tr = traceAtB(Rmean, R[k]);
      if (tr < tmin) tmin = tr, a = k;
    }
    tmin = 4.0;
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      tmin = std::min(tmin, traceAtB(R[a], R[k]));
    }
    f.spread = angleFromTrace(tmin);
    // A^T A = n [I, -Rbar^T; -Rbar, I]; its eigenvalues are n (1 +- sigma_i(Rbar)).
    Mat6 ata;
    ata << Mat3::Identity(), -Rbar.transpose(), -Rbar, Mat3::Identity();
    ata *= n;
    Eigen::SelfAdjointEigenSolver<Mat6> eig(ata);
    const double lmin = std::max(eig.eigenvalues().minCoeff(), 0.0);
    const double lmax = eig.eigenvalues().maxCoeff();
    f.cond = lmin > 0.0 ? std::sqrt(lmax / lmin) : std::numeric_limits<double>::infinity();
    if (f.spread < o.min_angular_spread) {
      std::ostringstream s;
      s << "pivot poses static or near-static " << stage << ": angular spread " << f.spread * kRadToDeg
        << " deg, limit " << o.min_angular_spread * kRadToDeg << " deg (condition number " << f.cond << ")";
      throw DegenerateInputError(s.str());
    }
    if (!(f.cond <= o.max_condition_number)) {
      std::ostringstream s;
      s << "pivot poses ill-conditioned " << stage << ": condition number " << f.cond << ", limit "
        << o.max_condition_number << " (rotation about a single axis leaves the tip along it undetermined)";
      throw DegenerateInputError(s.str());
    }
    f.ata_inv = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
    // Centred system (R_k - Rbar) b_tip = -(p_k - pbar), Householder QR.
    Eigen::MatrixXd B(3 * f.n, 3);
    Eigen::VectorXd c(3 * f.n);
    int row = 0;
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      B.middleRows<3>(row) = R[k] - Rbar;
      c.segment<3>(row) = pbar - poses[k].p;
      row += 3;
    }
    f.tip = B.householderQr().solve(c);
    f.post = Rbar * f.tip + pbar;
    f.dist.assign(N, 0.0);
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      const Vec3 r = R[k] * f.tip + poses[k].p - f.post;
      f.ss += r.squaredNorm();
      f.ss_axes += r.cwiseAbs2();
      f.dist[k] = r.norm();
    }
    return f;
  };

  Fit f = fit(res.used, "(all poses)");
  if (o.reject_outliers) {
    for (int it = 0; it < o.max_outlier_iterations; ++it) {
      const double thr = o.outlier_sigmas * std::sqrt(f.ss / f.n);
      bool any = false;
      for (std::size_t k = 0; k < N; ++k) {
        if (!res.used[k]) continue;
        if (f.dist[k] > thr) {
          res.used[k] = false;
          any = true;
        }
      }
      if (!any) break;
      f = fit(res.used, "after outlier rejection");
      res.outlier_iterations = it + 1;
      if (it + 1 == o.max_outlier_iterations) {
        res.warnings.push_back("outlier rejection stopped at the iteration limit (" +
                               std::to_string(o.max_outlier_iterations) + ") with poses still beyond " +
                               std::to_string(o.outlier_sigmas) + " sigma possible");
      }
    }
  }

  const double n = f.n;
  res.tip_offset = f.tip;
  res.pivot_point = f.post;
  res.poses_used = f.n;
  res.poses_rejected = static_cast<int>(N) - f.n;
  res.residual_rms = std::sqrt(f.ss / n);
  res.residual_rms_axes = (f.ss_axes / n).cwiseSqrt();
  res.residual_rms_component = std::sqrt(f.ss / (3.0 * n));
  res.sigma_hat = std::sqrt(f.ss / (3.0 * n - 6.0));
  res.covariance = res.sigma_hat * res.sigma_hat * f.ata_inv;
  res.covariance = 0.5 * (res.covariance + res.covariance.transpose());
  res.tip_covariance = res.covariance.topLeftCorner<3, 3>();
  res.pivot_covariance = res.covariance.bottomRightCorner<3, 3>();
  res.condition_number = f.cond;
  res.angular_spread = f.spread;
  res.residual_distances.resize(N);
  for (std::size_t k = 0; k < N; ++k) {
    res.residual_distances[k] = (R[k] * f.tip + poses[k].p - f.post).norm();
  }
  return res;
}

UncertainTransform tipTransform(const PivotCalibrationResult& c) {
  Mat6 cov = Mat6::Zero();
  cov.bottomRightCorner<3, 3>() = c.tip_covariance;
  return UncertainTransform::fromInternal(Mat3::Identity(), c.tip_offset, cov);
}

}  // namespace surgnav
