#include "surgnav/core/pivot_calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "surgnav/core/error_bounds.h"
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
  std::vector<double> stud;  // s_k = sqrt(r_k^T (I - H_kk)^-1 r_k) per input pose (used poses only)
  double max_leverage = 0.0; // max over used poses of lambda_max(H_kk)
};

// Median of a non-empty vector (taken by value: nth_element reorders).
double median(std::vector<double> v) {
  const std::size_t n = v.size(), h = n / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double hi = v[h];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + h));
}

// CDF and density of the chi distribution with 3 degrees of freedom.
double chi3Cdf(double x) { return std::erf(x / std::sqrt(2.0)) - std::sqrt(2.0 / M_PI) * x * std::exp(-0.5 * x * x); }
double chi3Pdf(double x) { return std::sqrt(2.0 / M_PI) * x * x * std::exp(-0.5 * x * x); }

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

double chi3Median() {
  static const double m = [] {
    double x = 1.5;  // Newton on F(x) = 1/2; F is smooth and increasing, converges in a few steps
    for (int i = 0; i < 50; ++i) {
      const double dx = (chi3Cdf(x) - 0.5) / chi3Pdf(x);
      x -= dx;
      if (std::abs(dx) < 1e-15) break;
    }
    return x;
  }();
  return m;
}

// One function for the whole estimator (checks, the fit lambda, the robust outlier iteration, gates, statistics),
// in the order of the header's derivation; the fit is a local lambda because it shares the re-orthonormalised
// rotations and the options with the iteration around it.
PivotCalibrationResult pivotCalibration(const std::vector<RigidPose>& poses, const PivotCalibrationOptions& o) {
  const std::size_t N = poses.size();
  if (o.min_poses < 3 || o.min_poses_after_rejection < 3 || !(o.outlier_sigmas > 0.0) || o.max_outlier_iterations < 0 ||
      !(o.max_condition_number > 1.0) || !(o.min_angular_spread >= 0.0) || !(o.outlier_min_distance >= 0.0)) {
    std::ostringstream s;
    s << "pivot calibration options out of range: min_poses " << o.min_poses << " (>= 3), outlier_sigmas "
      << o.outlier_sigmas << " (> 0), max_outlier_iterations " << o.max_outlier_iterations
      << " (>= 0), max_condition_number " << o.max_condition_number << " (> 1), min_angular_spread "
      << o.min_angular_spread << " rad (>= 0), outlier_min_distance " << o.outlier_min_distance << " m (>= 0)";
    throw InvalidInputError(s.str());
  }
  // Validate and re-orthonormalise.
  std::vector<Mat3> R(N);
  for (std::size_t k = 0; k < N; ++k) {
    if (!poses[k].R.allFinite() || !poses[k].t.allFinite()) {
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
      psum += poses[k].t;
      ++f.n;
    }
    const int needed =
        f.n == static_cast<int>(N) ? o.min_poses : std::min(o.min_poses, o.min_poses_after_rejection);
    if (f.n < needed) {
      std::ostringstream s;
      s << "pivot calibration needs at least " << needed << " poses, " << f.n << " left " << stage << " ("
        << N - static_cast<std::size_t>(f.n) << " of " << N << " rejected as outliers)";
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
      c.segment<3>(row) = pbar - poses[k].t;
      row += 3;
    }
    f.tip = B.householderQr().solve(c);
    f.post = Rbar * f.tip + pbar;
    f.dist.assign(N, 0.0);
    f.stud.assign(N, 0.0);
    // Leverage block H_kk = A_k (A^T A)^-1 A_k^T, A_k = [R_k  -I]; Cov(r_k) = sigma^2 (I - H_kk).
    const Mat3 P11 = f.ata_inv.topLeftCorner<3, 3>(), P12 = f.ata_inv.topRightCorner<3, 3>();
    const Mat3 P22 = f.ata_inv.bottomRightCorner<3, 3>();
    for (std::size_t k = 0; k < N; ++k) {
      if (!used[k]) continue;
      const Vec3 r = R[k] * f.tip + poses[k].t - f.post;
      f.ss += r.squaredNorm();
      f.ss_axes += r.cwiseAbs2();
      f.dist[k] = r.norm();
      const Mat3 RP12 = R[k] * P12;
      Mat3 H = R[k] * P11 * R[k].transpose() - RP12 - RP12.transpose() + P22;
      H = (0.5 * (H + H.transpose())).eval();  // eval: no aliasing
      // s_k^2 = r^T (I - H)^-1 r. While the leverage lambda_max(H) <= |H|_F (H is symmetric) stays well below 1,
      // I - H is well conditioned and one Cholesky solve gives s_k (an iterative eigendecomposition per pose cost
      // half of the whole calibration). lambda_max itself (closed form) only where it can raise the maximum.
      const double upper = H.norm();
      if (upper > f.max_leverage) f.max_leverage = std::max(f.max_leverage, largestSymmetricEigenvalue(H));
      const Mat3 M = Mat3::Identity() - H;
      double s2 = 0.0;
      const Eigen::LLT<Mat3> llt(M);
      if (upper < 1.0 - 1e-6 && llt.info() == Eigen::Success) {
        s2 = r.dot(llt.solve(r));
      } else {
        // 1 - h_i -> 0 only for a pose that alone determines a direction (an outlier there is invisible);
        // the floor keeps s_k finite (r_k is ~0 along that direction anyway).
        const Eigen::SelfAdjointEigenSolver<Mat3> he(M);
        const Vec3 q = he.eigenvectors().transpose() * r;
        for (int i = 0; i < 3; ++i) s2 += q(i) * q(i) / std::max(he.eigenvalues()(i), 1e-12);
      }
      f.stud[k] = std::sqrt(s2);
    }
    return f;
  };

  // Robust per-component noise estimate of a fit: median of the standardised distances over chi_3's median.
  auto robustSigma = [&](const Fit& f) {
    std::vector<double> s;
    s.reserve(f.n);
    for (std::size_t k = 0; k < N; ++k)
      if (res.used[k]) s.push_back(f.stud[k]);
    return median(std::move(s)) / chi3Median();
  };

  Fit f = fit(res.used, "(all poses)");
  res.robust_sigma = robustSigma(f);
  if (o.reject_outliers) {
    for (int it = 0; it < o.max_outlier_iterations; ++it) {
      const double thr = std::max(o.outlier_sigmas * std::sqrt(3.0) * res.robust_sigma, o.outlier_min_distance);
      bool any = false;
      for (std::size_t k = 0; k < N; ++k) {
        if (!res.used[k]) continue;
        if (f.stud[k] > thr) {
          res.used[k] = false;
          any = true;
        }
      }
      if (!any) break;
      f = fit(res.used, "after outlier rejection");
      res.robust_sigma = robustSigma(f);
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
  res.covariance = (0.5 * (res.covariance + res.covariance.transpose())).eval();  // eval: no aliasing
  res.tip_covariance = res.covariance.topLeftCorner<3, 3>();
  res.pivot_covariance = res.covariance.bottomRightCorner<3, 3>();
  res.condition_number = f.cond;
  res.angular_spread = f.spread;
  res.residual_distances.resize(N);
  for (std::size_t k = 0; k < N; ++k) {
    res.residual_distances[k] = (R[k] * f.tip + poses[k].t - f.post).norm();
  }
  res.standardized_residuals = f.stud;
  res.max_leverage = f.max_leverage;
  if (f.max_leverage > o.leverage_warning) {
    std::ostringstream s;
    s << "a pose has leverage " << f.max_leverage << " (limit " << o.leverage_warning
      << "): an outlier in it is hard to detect; record more poses or a wider fan";
    res.warnings.push_back(s.str());
  }
  return res;
}

UncertainTransform tipTransform(const PivotCalibrationResult& c) {
  Mat6 cov = Mat6::Zero();
  cov.bottomRightCorner<3, 3>() = c.tip_covariance;
  return UncertainTransform::fromInternal(Mat3::Identity(), c.tip_offset, cov);
}

}  // namespace surgnav

namespace surgnav {

void PivotCollector::start(const std::string& tool) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (running_) {
    throw InvalidInputError("a pivot collection of '" + tool_ + "' is already running (STOP_AND_SOLVE or CANCEL it)");
  }
  running_ = true;
  tool_ = tool;
  poses_.clear();
  dropped_ = 0;
  first_ = Stamp();
  expired_ = false;
}

void PivotCollector::add(const std::string& tool, const RigidPose& T, Stamp stamp) {
  if (!running_.load(std::memory_order_acquire)) return;
  std::lock_guard<std::mutex> lock(mutex_);
  if (!running_ || tool != tool_) return;
  if (stamp > Stamp()) {
    if (first_.isZero()) first_ = stamp;
    if (stamp - first_ > max_duration_) {
      running_ = false;
      expired_ = true;
      return;
    }
  }
  if (poses_.size() >= max_poses_) {
    poses_.pop_front();
    ++dropped_;
  }
  poses_.push_back(T);
}

bool PivotCollector::expired() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return expired_;
}

void PivotCollector::requireRunning(const std::string& tool) const {
  if (!running_ && !expired_) throw InvalidInputError("no pivot collection is running (call START first)");
  if (tool != tool_) throw InvalidInputError("the running collection is of '" + tool_ + "', not '" + tool + "'");
}

std::vector<RigidPose> PivotCollector::snapshot(const std::string& tool) const {
  std::lock_guard<std::mutex> lock(mutex_);
  requireRunning(tool);
  return std::vector<RigidPose>(poses_.begin(), poses_.end());
}

std::vector<RigidPose> PivotCollector::stop(const std::string& tool) {
  std::lock_guard<std::mutex> lock(mutex_);
  requireRunning(tool);
  running_ = false;
  expired_ = false;
  std::vector<RigidPose> out(poses_.begin(), poses_.end());
  poses_.clear();
  return out;
}

bool PivotCollector::running() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return running_;
}

std::size_t PivotCollector::dropped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

}  // namespace surgnav
