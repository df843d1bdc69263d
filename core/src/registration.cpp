#include "surgnav/core/registration.h"

#include "surgnav/core/point_set.h"

#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

const char* toString(FleSource s) {
  switch (s) {
    case FleSource::kCallerRms:
      return "caller fle_rms";
    case FleSource::kCallerCovariances:
      return "caller FLE covariances";
    case FleSource::kEstimatedFromFre:
      return "estimated from FRE";
  }
  return "unknown";
}

namespace {

void checkLayout(const PrincipalLayout& L, const std::string& which, const RegistrationOptions& o) {
  checkNotDegenerate(L, which + " fiducials", o.collinearity_limit, o.coincidence_limit);
}

void checkPoints(const std::vector<Vec3>& pts, const std::string& what) {
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (!pts[i].allFinite()) {
      std::ostringstream s;
      s << what << "[" << i << "] is not finite: (" << pts[i].transpose() << ")";
      throw InvalidInputError(s.str());
    }
  }
}

inline Mat36 aMatrix(const Vec3& x) {
  Mat36 A;
  A.leftCols<3>() = -skew(x);
  A.rightCols<3>().setIdentity();
  return A;
}

// A^T C A for A = [-skew(x) I] without forming A (hot loop for large N).
inline Mat6 aTCa(const Vec3& x, const Mat3& C) {
  const Mat3 K = skew(x);
  Mat6 out;
  const Mat3 CK = C * K;
  out.topLeftCorner<3, 3>() = -K * CK;        // (-K)^T C (-K) = K^T C K = -K C K
  out.topRightCorner<3, 3>() = K * C;         // (-K)^T C = K C
  out.bottomLeftCorner<3, 3>() = -CK;         // C (-K)
  out.bottomRightCorner<3, 3>() = C;
  return out;
}

// A^T A * s for A = [-skew(x) I]: [ (|x|^2 I - x x^T)  skew(x) ; -skew(x)  I ] * s
inline void addATA(Mat6& M, const Vec3& x, double s) {
  const double xx = x.squaredNorm();
  Mat3 KtK = -x * x.transpose();
  KtK.diagonal().array() += xx;
  const Mat3 K = skew(x);
  M.topLeftCorner<3, 3>() += s * KtK;
  M.topRightCorner<3, 3>() += s * K;
  M.bottomLeftCorner<3, 3>() -= s * K;
  M.bottomRightCorner<3, 3>().diagonal().array() += s;
}

Mat6 symmetricInverse(const Mat6& M, const std::string& what) {
  Eigen::SelfAdjointEigenSolver<Mat6> eig(0.5 * (M + M.transpose()));
  const double lmax = eig.eigenvalues().maxCoeff();
  const double lmin = eig.eigenvalues().minCoeff();
  if (!(lmax > 0.0) || !(lmin > 1e-14 * lmax)) {
    std::ostringstream s;
    s << what << " is singular: eigenvalue ratio " << (lmax > 0.0 ? lmin / lmax : 0.0) << ", limit 1e-14";
    throw DegenerateInputError(s.str());
  }
  return eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
}

}  // namespace

double expectedFreSquared(double fle_rms, int n) {
  return (1.0 - 2.0 / static_cast<double>(n)) * fle_rms * fle_rms;
}

double predictTreRmsFwm(const std::vector<Vec3>& moving_points, double fle_rms, const Vec3& target_moving) {
  if (moving_points.size() < 3) {
    throw DegenerateInputError("TRE prediction needs at least 3 fiducials, got " +
                               std::to_string(moving_points.size()));
  }
  const PrincipalLayout L = principalLayout(moving_points);
  checkLayout(L, "moving", RegistrationOptions());
  const Vec3 r = target_moving - L.centroid;
  double sum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double along = r.dot(L.axes.col(k));
    const double d2 = r.squaredNorm() - along * along;
    const double f2 = L.eigenvalues.sum() - L.eigenvalues(k);  // mean squared distance from axis k
    sum += d2 / f2;
  }
  const double n = static_cast<double>(moving_points.size());
  return std::sqrt(fle_rms * fle_rms / n * (1.0 + sum / 3.0));
}

// One function for the whole estimator (validation, weighted Arun fit, optional ML refinement, residuals, FLE,
// covariance, TRE), in sections: every quantity is used where it is derived, and the sections follow the
// header's derivation in order. Splitting it would pass half a dozen intermediate matrices between functions.
RegistrationResult registerPoints(const RegistrationProblem& P, const RegistrationOptions& opt) {
  const std::size_t n = P.fixed_points.size();
  if (P.moving_points.size() != n) {
    std::ostringstream s;
    s << "mismatched point counts: " << n << " fixed, " << P.moving_points.size() << " moving";
    throw InvalidInputError(s.str());
  }
  if (!P.weights.empty() && P.weights.size() != n) {
    std::ostringstream s;
    s << "mismatched weight count: " << P.weights.size() << " weights for " << n << " pairs";
    throw InvalidInputError(s.str());
  }
  if (!P.fle_covariances.empty() && P.fle_covariances.size() != n) {
    std::ostringstream s;
    s << "mismatched FLE covariance count: " << P.fle_covariances.size() << " for " << n << " pairs";
    throw InvalidInputError(s.str());
  }
  if (n < 3) {
    throw DegenerateInputError("registration needs at least 3 point pairs, got " + std::to_string(n));
  }
  checkPoints(P.fixed_points, "fixed_points");
  checkPoints(P.moving_points, "moving_points");
  checkPoints(P.targets, "targets");
  for (std::size_t i = 0; i < P.weights.size(); ++i) {
    if (!std::isfinite(P.weights[i]) || !(P.weights[i] > 0.0)) {
      std::ostringstream s;
      s << "weights[" << i << "] must be finite and > 0, got " << P.weights[i];
      throw InvalidInputError(s.str());
    }
  }
  if (P.fle_rms && (!std::isfinite(*P.fle_rms) || *P.fle_rms < 0.0)) {
    std::ostringstream s;
    s << "fle_rms must be finite and >= 0 (m), got " << *P.fle_rms;
    throw InvalidInputError(s.str());
  }
  std::vector<Mat3> Cinv;
  if (!P.fle_covariances.empty()) {
    Cinv.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      checkCovariance(P.fle_covariances[i], "fle_covariances[" + std::to_string(i) + "]");
      if (opt.anisotropic_fit) {
        Eigen::LLT<Mat3> llt(P.fle_covariances[i]);
        if (llt.info() != Eigen::Success) {
          throw InvalidInputError("fle_covariances[" + std::to_string(i) +
                                  "] must be positive definite for the anisotropic fit");
        }
        Cinv.push_back(llt.solve(Mat3::Identity()));
      }
    }
  }

  RegistrationResult res;
  const PrincipalLayout Lm = principalLayout(P.moving_points);
  const PrincipalLayout Lf = principalLayout(P.fixed_points);
  checkLayout(Lm, "moving", opt);
  checkLayout(Lf, "fixed", opt);
  res.principal_spreads = Lm.spreads;
  res.principal_axes = Lm.axes;
  for (int k = 0; k < 2; ++k) {
    const double a = Lm.spreads(k), b = Lm.spreads(k + 1);
    if (b > opt.collinearity_limit * Lm.spreads(0) && (a - b) < opt.symmetry_warning * a) {
      std::ostringstream s;
      s << "near-symmetric fiducial layout: principal spreads " << a << " m and " << b << " m differ by "
        << (a - b) / a << " (warning below " << opt.symmetry_warning
        << "); swapped or mis-paired fiducials may go unnoticed";
      res.warnings.push_back(s.str());
    }
  }

  // ---- weighted Arun / Umeyama ----
  const bool weighted = !P.weights.empty();
  auto w = [&](std::size_t i) { return weighted ? P.weights[i] : 1.0; };
  double wsum = 0.0;
  Vec3 cx = Vec3::Zero(), cy = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    wsum += w(i);
    cx += w(i) * P.moving_points[i];
    cy += w(i) * P.fixed_points[i];
  }
  cx /= wsum;
  cy /= wsum;
  Mat3 Hc = Mat3::Zero();  // sum w (x - cx)(y - cy)^T
  for (std::size_t i = 0; i < n; ++i) {
    Hc.noalias() += w(i) * (P.moving_points[i] - cx) * (P.fixed_points[i] - cy).transpose();
  }
  Mat3 R = orthonormalizeSvd(arunRotation(Hc, &res.reflection_corrected));
  Vec3 t = cy - R * cx;

  // ---- optional anisotropic ML refinement (Gauss-Newton, right perturbation) ----
  const bool ml_aniso = opt.anisotropic_fit && !Cinv.empty();
  if (ml_aniso) {
    for (int it = 0; it < opt.max_iterations; ++it) {
      Mat6 H = Mat6::Zero();
      Vec6 g = Vec6::Zero();
      for (std::size_t i = 0; i < n; ++i) {
        const Vec3 r = P.fixed_points[i] - (R * P.moving_points[i] + t);
        const Mat3 W = R.transpose() * Cinv[i] * R;  // moving-frame information
        const Mat36 A = aMatrix(P.moving_points[i]);
        H.noalias() += A.transpose() * W * A;
        g.noalias() += A.transpose() * (W * (R.transpose() * r));
      }
      const Vec6 eta = H.ldlt().solve(g);
      t += R * eta.tail<3>();
      R = orthonormalizeSvd(R * expSO3(eta.head<3>()));
      res.iterations = it + 1;
      if (eta.norm() < opt.step_tolerance) break;
    }
  }

  // ---- residuals, FRE ----
  res.residuals.resize(n);
  double ss = 0.0, wss = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    res.residuals[i] = P.fixed_points[i] - (R * P.moving_points[i] + t);
    const double r2 = res.residuals[i].squaredNorm();
    ss += r2;
    wss += w(i) * r2;
  }
  res.fre_rms = std::sqrt(ss / static_cast<double>(n));
  res.fre_weighted_rms = std::sqrt(wss / wsum);

  // ---- information matrices in the moving frame (A_i about the raw moving coordinates) ----
  // Scale-free sums for the FLE estimate and the isotropic covariance.
  Mat6 M = Mat6::Zero(), S2 = Mat6::Zero(), G = Mat6::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& x = P.moving_points[i];
    addATA(M, x, w(i));
    if (weighted) {
      addATA(S2, x, w(i) * w(i));
      addATA(G, x, 1.0);
    }
  }
  if (!weighted) {
    S2 = M;
    G = M;
  }
  const Mat6 Minv = symmetricInverse(M, "registration information matrix");
  const double dof_factor = weighted ? 3.0 * n - 12.0 + (Minv * S2 * Minv * G).trace() : 3.0 * n - 6.0;
  res.fle_rms_estimated = std::sqrt(3.0 * ss / dof_factor);

  // ---- covariance ----
  Mat6 cov;
  bool isotropic = true;
  if (!P.fle_covariances.empty()) {
    isotropic = false;
    res.fle_source = FleSource::kCallerCovariances;
    double tr = 0.0;
    for (const Mat3& C : P.fle_covariances) tr += C.trace();
    res.fle_rms_used = std::sqrt(tr / static_cast<double>(n));
    if (ml_aniso) {
      Mat6 H = Mat6::Zero();
      for (std::size_t i = 0; i < n; ++i) H += aTCa(P.moving_points[i], R.transpose() * Cinv[i] * R);
      cov = symmetricInverse(H, "registration information matrix H");
    } else {
      Mat6 S = Mat6::Zero();
      for (std::size_t i = 0; i < n; ++i) {
        S += (w(i) * w(i)) * aTCa(P.moving_points[i], R.transpose() * P.fle_covariances[i] * R);
      }
      cov = Minv * S * Minv;
    }
  } else {
    if (P.fle_rms) {
      res.fle_source = FleSource::kCallerRms;
      res.fle_rms_used = *P.fle_rms;
    } else {
      res.fle_source = FleSource::kEstimatedFromFre;
      res.fle_rms_used = res.fle_rms_estimated;
    }
    const double sigma2 = res.fle_rms_used * res.fle_rms_used / 3.0;  // per axis
    cov = weighted ? Mat6(sigma2 * Minv * S2 * Minv) : Mat6(sigma2 * Minv);
  }
  cov = (0.5 * (cov + cov.transpose())).eval();  // eval: no aliasing
  res.covariance = cov;
  res.T_fixed_moving = UncertainTransform::fromInternal(R, t, cov);

  // ---- targets ----
  const bool fwm_ok = !weighted && isotropic;
  res.targets.reserve(P.targets.size());
  for (const Vec3& r : P.targets) {
    TargetError te;
    te.target_moving = r;
    te.position_fixed = R * r + t;
    const Mat36 J = res.T_fixed_moving.pointJacobian(r);
    te.covariance = J * cov * J.transpose();
    te.tre_rms = std::sqrt(std::max(te.covariance.trace(), 0.0));
    te.tre_rms_fwm = fwm_ok ? predictTreRmsFwm(P.moving_points, res.fle_rms_used, r)
                            : std::numeric_limits<double>::quiet_NaN();
    res.targets.push_back(te);
  }
  return res;
}

}  // namespace surgnav
