// Ultrasound probe calibration: linear start, Levenberg-Marquardt on SO(3) x R^5 (+3), covariance, robust
// outlier gate, degeneracy gates. The derivation is in us_calibration.h.
#include "surgnav/core/us_calibration.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/pivot_calibration.h"  // chi3Median
#include "surgnav/core/point_set.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr int kMaxParams = 11;
constexpr double kPoseRotationTolerance = 1e-2;  // max |R^T R - I| accepted (then projected by SVD)
constexpr int kMaxOutlierRounds = 10;
constexpr double kOutlierMinDistance = 1e-9;              // m: residuals below this are never outliers (exact data)
constexpr double kMinSpacing = 1e-9;                      // m/px
constexpr double kStartSkewWarning = 5.0 * M_PI / 180.0;  // rad

// Fixed maximum sizes: the normal equations never allocate.
using MatP = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxParams, kMaxParams>;
using VecP = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParams, 1>;
// A Jacobian block is always 3 x 11 (the point's columns zero without it): fixed-size products are unrolled.
using Mat3P = Eigen::Matrix<double, 3, kMaxParams>;
using MatFull = Eigen::Matrix<double, kMaxParams, kMaxParams>;
using VecFull = Eigen::Matrix<double, kMaxParams, 1>;

const char* const kParamNames[kMaxParams] = {"dt_x", "dt_y", "dt_z", "drx",  "dry", "drz",
                                             "dsx",  "dsy",  "dP_x", "dP_y", "dP_z"};

struct Observation {
  Eigen::Vector2d q;  // pixel (u, v)
  Mat3 R_ref_probe;
  Vec3 t_ref_probe;
  Vec3 p_probe;  // with targets: T_ref_probe^-1 target (probe frame); unused with the unknown point
};

struct State {
  Mat3 R = Mat3::Identity();                    // R_probe_image
  Vec3 t = Vec3::Zero();                        // t_probe_image (m)
  Eigen::Vector2d s = Eigen::Vector2d::Zero();  // (sx, sy) m/px
  Vec3 P = Vec3::Zero();                        // the fixed point (reference frame), unknown-point mode only
};

std::string fmtVec(const Eigen::Ref<const Eigen::VectorXd>& v, int precision = 3) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(precision);
  s << "(";
  const double half_ulp = 0.5 * std::pow(10.0, -precision);
  for (Eigen::Index i = 0; i < v.size(); ++i) s << (i ? ", " : "") << (std::abs(v(i)) < half_ulp ? 0.0 : v(i));
  s << ")";
  return s.str();
}

// An axis with the sign that makes its largest component positive (eigenvectors have an arbitrary sign).
Vec3 canonicalAxis(const Vec3& a) {
  Eigen::Index k = 0;
  a.cwiseAbs().maxCoeff(&k);
  return a(k) < 0.0 ? Vec3(-a) : a;
}

double median(std::vector<double> v) {
  const std::size_t n = v.size(), h = n / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double hi = v[h];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + h));
}

// The whole estimator over one validated observation set.
class Solver {
 public:
  Solver(const UsCalibrationProblem& pr, std::vector<Observation> obs)
      : pr_(pr),
        obs_(std::move(obs)),
        point_(pr.targets.empty()),
        aniso_(pr.elevation_sigma > 0.0),
        p_(point_ ? 11 : 8) {}

  UsCalibrationResult run();

 private:
  // Probe-frame position of observation i's target.
  Vec3 targetInProbe(const Observation& o, const State& st) const {
    return point_ ? Vec3(o.R_ref_probe.transpose() * (st.P - o.t_ref_probe)) : o.p_probe;
  }
  // e_i = R^T (p_i - t) - S q_i (m, image frame).
  Vec3 error(const Observation& o, const State& st) const {
    const Vec3 y = st.R.transpose() * (targetInProbe(o, st) - st.t);
    return y - Vec3(st.s(0) * o.q(0), st.s(1) * o.q(1), 0.0);
  }
  // de_i / d[dt dtheta dsx dsy (dP)] (header comment).
  void jacobian(const Observation& o, const State& st, Mat3P& J) const {
    const Mat3 Rt = st.R.transpose();
    J.block<3, 3>(0, 0) = -Rt;
    J.block<3, 3>(0, 3) = Rt * skew(targetInProbe(o, st) - st.t);
    J.col(6) = Vec3(-o.q(0), 0.0, 0.0);
    J.col(7) = Vec3(0.0, -o.q(1), 0.0);
    if (point_) {
      J.block<3, 3>(0, 8) = Rt * o.R_ref_probe.transpose();
    } else {
      J.block<3, 3>(0, 8).setZero();
    }
  }
  // Inverse sigmas of the whitening at a spacing (header comment).
  Vec3 whitening(const Eigen::Vector2d& s) const {
    if (aniso_) return Vec3(1.0 / (s(0) * pr_.pixel_sigma), 1.0 / (s(1) * pr_.pixel_sigma), 1.0 / pr_.elevation_sigma);
    return Vec3::Constant(1.0 / (0.5 * (s(0) + s(1)) * pr_.pixel_sigma));
  }
  // The whitening used in a state: anisotropic, from the state's own spacing (the in-plane residuals are then
  // reprojection errors in pixels, e_x / sx = y_x / sx - u: the exact likelihood of pixel noise); isotropic, the
  // constant w_iso_ (only a common scale, so the minimiser is plain 3-D least squares whatever its value).
  Vec3 weights(const State& st) const { return aniso_ ? whitening(st.s) : w_iso_; }
  // Whitened residual r_i and, optionally, its Jacobian. Anisotropic: d(e_x / sx)/dsx adds -r_x / sx.
  Vec3 whitened(const Observation& o, const State& st, const Vec3& w, Mat3P* Jw) const {
    const Vec3 r = error(o, st).cwiseProduct(w);
    if (Jw) {
      jacobian(o, st, *Jw);
      *Jw = w.asDiagonal() * *Jw;
      if (aniso_) {
        (*Jw)(0, 6) -= r(0) / st.s(0);
        (*Jw)(1, 7) -= r(1) / st.s(1);
      }
    }
    return r;
  }
  double cost(const State& st) const {
    const Vec3 w = weights(st);
    double c = 0.0;
    for (std::size_t i = 0; i < obs_.size(); ++i)
      if (in_[i]) c += whitened(obs_[i], st, w, nullptr).squaredNorm();
    return c;
  }
  void normal(const State& st, MatP& N, VecP& g, double& c) const {
    MatFull Nf = MatFull::Zero();
    VecFull gf = VecFull::Zero();
    c = 0.0;
    const Vec3 w = weights(st);
    Mat3P J;
    for (std::size_t i = 0; i < obs_.size(); ++i) {
      if (!in_[i]) continue;
      const Vec3 r = whitened(obs_[i], st, w, &J);
      Nf.noalias() += J.transpose().lazyProduct(J);  // small: coefficient-based, not Eigen's blocked GEMM
      gf.noalias() += J.transpose() * r;
      c += r.squaredNorm();
    }
    N = Nf.topLeftCorner(p_, p_);
    g = gf.head(p_);
  }
  State step(const State& st, const VecP& d) const {
    State out = st;
    out.t += d.segment<3>(0);
    out.R = expSO3(d.segment<3>(3)) * st.R;
    out.s += d.segment<2>(6);
    if (point_) out.P += d.segment<3>(8);
    return out;
  }

  int countInliers() const { return static_cast<int>(std::count(in_.begin(), in_.end(), 1)); }
  void checkLayout(const char* stage);
  State linearStart();
  void levenbergMarquardt(State& st);
  // Condition number of the scaled normal matrix; `weakest` gets the eigenvector of its smallest eigenvalue.
  double scaledCondition(const MatP& N, VecP* weakest) const;
  // The scaled condition of N; DegenerateInputError naming the weakest combination above max_condition.
  double checkCondition(const MatP& N, const char* stage) const;
  std::vector<double> standardizedResiduals(const State& st) const;

  const UsCalibrationProblem& pr_;
  const std::vector<Observation> obs_;
  const bool point_;
  const bool aniso_;
  const int p_;
  Vec3 w_iso_ = Vec3::Ones();
  std::vector<char> in_;
  Eigen::Vector2d pixel_spread_ = Eigen::Vector2d::Zero();
  Vec3 rotation_spread_ = Vec3::Zero();
  int iterations_ = 0;
  bool lm_unconverged_ = false;
  double start_skew_ = 0.0;  // rad, |90 deg - angle(a, b)| of the first linear start
  std::vector<std::string> warnings_;
};

void Solver::checkLayout(const char* stage) {
  const int n = countInliers();
  const int needed = point_ ? kUsMinObservationsPoint : kUsMinObservationsTargets;
  const int total = static_cast<int>(obs_.size());
  if (n < needed) {
    std::ostringstream s;
    s << "ultrasound calibration needs at least " << needed << " observations "
      << (point_ ? "with one fixed unknown point (11 unknowns)" : "with given targets (8 unknowns)");
    if (n < total) {
      s << ", " << n << " left " << stage << " (" << total - n << " of " << total << " rejected as outliers)";
    } else {
      s << ", got " << n;
    }
    throw DegenerateInputError(s.str());
  }
  std::vector<Vec3> px;
  px.reserve(n);
  for (std::size_t i = 0; i < obs_.size(); ++i)
    if (in_[i]) px.emplace_back(obs_[i].q(0), obs_[i].q(1), 0.0);
  const PrincipalLayout L = principalLayout(px);
  pixel_spread_ = L.spreads.head<2>();
  if (!(L.spreads(0) >= kUsMinPixelSpread)) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(2);
    s << "ultrasound calibration " << stage << ": pixels coincident: all within " << L.spreads(0)
      << " px (RMS) of pixel " << fmtVec(L.centroid.head<2>(), 1) << ", below " << kUsMinPixelSpread
      << " px; the pixel spacing is unobservable (image the target at different places in the image)";
    throw DegenerateInputError(s.str());
  }
  if (!(L.spreads(1) >= pr_.min_pixel_spread_ratio * L.spreads(0))) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(2);
    s << "ultrasound calibration " << stage << ": pixels collinear: their spread across the line through "
      << fmtVec(L.centroid.head<2>(), 1) << " along " << fmtVec(canonicalAxis(L.axes.col(0)).head<2>()) << " is "
      << L.spreads(1) << " px, below " << 100.0 * pr_.min_pixel_spread_ratio << " % of the " << L.spreads(0)
      << " px along it; the pixel spacing across that line is unobservable";
    throw DegenerateInputError(s.str());
  }
  // Rotation spread about the principal axes of log(Rmean^T R_i) (probe frame).
  Mat3 Rsum = Mat3::Zero();
  for (std::size_t i = 0; i < obs_.size(); ++i)
    if (in_[i]) Rsum += obs_[i].R_ref_probe;
  const Mat3 Rmean = orthonormalizeSvd(Rsum);
  std::vector<Vec3> w;
  w.reserve(n);
  for (std::size_t i = 0; i < obs_.size(); ++i)
    if (in_[i]) w.push_back(logSO3(Rmean.transpose() * obs_[i].R_ref_probe));
  const PrincipalLayout W = principalLayout(w);
  rotation_spread_ = W.spreads;
  if (point_ && !(W.spreads(1) >= pr_.min_rotation_spread)) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(2);
    s << "ultrasound calibration " << stage << ": probe rotation spread " << W.spreads(1) * kRadToDeg
      << " deg (RMS) about its second principal axis " << fmtVec(canonicalAxis(W.axes.col(1)))
      << " (probe frame) is below the minimum " << pr_.min_rotation_spread * kRadToDeg
      << " deg: with one fixed unknown point the probe must rotate about at least two independent axes";
    if (W.spreads(0) < pr_.min_rotation_spread) {
      s << " (the probe poses only translate: largest rotation spread " << W.spreads(0) * kRadToDeg << " deg)";
    } else {
      s << " (it rotates only about " << fmtVec(canonicalAxis(W.axes.col(0))) << ", " << W.spreads(0) * kRadToDeg
        << " deg, which leaves the point and the image offset along that axis inseparable)";
    }
    throw DegenerateInputError(s.str());
  }
}

// Solves the scaled least squares A x = B (columns of A scaled to unit norm; Householder QR, column pivoting).
Eigen::MatrixXd solveScaled(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  Eigen::VectorXd d = A.colwise().norm().transpose();
  for (Eigen::Index j = 0; j < d.size(); ++j)
    if (!(d(j) > 0.0)) d(j) = 1.0;
  const Eigen::MatrixXd As = A * d.cwiseInverse().asDiagonal();
  const Eigen::MatrixXd Xs = As.colPivHouseholderQr().solve(B);
  return d.cwiseInverse().asDiagonal() * Xs;
}

State Solver::linearStart() {
  const int n = countInliers();
  Vec3 a, b;
  State st;
  if (!point_) {
    // p_i = u_i a + v_i b + t: three n x 3 solves sharing the design [u v 1].
    Eigen::MatrixXd A(n, 3), B(n, 3);
    int row = 0;
    for (std::size_t i = 0; i < obs_.size(); ++i) {
      if (!in_[i]) continue;
      A.row(row) << obs_[i].q(0), obs_[i].q(1), 1.0;
      B.row(row) = obs_[i].p_probe.transpose();
      ++row;
    }
    const Eigen::MatrixXd X = solveScaled(A, B);
    a = X.row(0).transpose();
    b = X.row(1).transpose();
    st.t = X.row(2).transpose();
  } else {
    // R_i (u_i a + v_i b + t) - P = -t_i over x = [a; b; t; P].
    Eigen::MatrixXd A(3 * n, 12);
    Eigen::MatrixXd c(3 * n, 1);
    int row = 0;
    for (std::size_t i = 0; i < obs_.size(); ++i) {
      if (!in_[i]) continue;
      const Observation& o = obs_[i];
      A.block<3, 3>(row, 0) = o.q(0) * o.R_ref_probe;
      A.block<3, 3>(row, 3) = o.q(1) * o.R_ref_probe;
      A.block<3, 3>(row, 6) = o.R_ref_probe;
      A.block<3, 3>(row, 9) = -Mat3::Identity();
      c.block<3, 1>(row, 0) = -o.t_ref_probe;
      row += 3;
    }
    const Eigen::VectorXd x = solveScaled(A, c).col(0);
    a = x.segment<3>(0);
    b = x.segment<3>(3);
    st.t = x.segment<3>(6);
    st.P = x.segment<3>(9);
  }
  st.s = Eigen::Vector2d(a.norm(), b.norm());
  // A real image has 1e-6..1e-3 m/px and sx/sy near 1: below 1e-9 m/px (1 um over a 1000-px image) or an anisotropy
  // of 1e4 the targets do not follow the pixels.
  if (!a.allFinite() || !b.allFinite() || !st.t.allFinite() || !(st.s.minCoeff() > kMinSpacing) ||
      !(st.s.minCoeff() > 1e-4 * st.s.maxCoeff())) {
    std::ostringstream s;
    s << "ultrasound calibration: the linear start gives no pixel scale (|a| = " << st.s(0) << ", |b| = " << st.s(1)
      << " m/px): the targets do not move with the pixels";
    throw DegenerateInputError(s.str());
  }
  const Vec3 x = a / st.s(0), y = b / st.s(1);
  const Vec3 z = x.cross(y);
  start_skew_ = std::abs(std::asin(std::max(-1.0, std::min(1.0, x.dot(y)))));
  if (!(z.norm() > 1e-6)) {
    throw DegenerateInputError(
        "ultrasound calibration: the linear start's image axes are parallel (the targets "
        "vary along one direction only)");
  }
  Mat3 M;
  M << x, y, z.normalized();
  st.R = orthonormalizeSvd(M);
  return st;
}

void Solver::levenbergMarquardt(State& st) {
  MatP N;
  VecP g;
  double c = 0.0;
  normal(st, N, g, c);
  double lambda = 1e-6;
  for (int it = 0; it < pr_.max_iterations; ++it) {
    ++iterations_;
    MatP A = N;
    A.diagonal() += lambda * N.diagonal();
    const VecP d = A.ldlt().solve(-g);
    if (!d.allFinite()) break;
    const State trial = step(st, d);
    const double c_trial = !(trial.s.minCoeff() > 0.0) ? std::numeric_limits<double>::infinity() : cost(trial);
    if (std::isfinite(c_trial) && c_trial < c) {
      const double decrease = c - c_trial;
      const double scaled_step = std::sqrt(d.dot(N.diagonal().cwiseProduct(d)));  // in units of the stated noise
      st = trial;
      normal(st, N, g, c);
      lambda = std::max(0.1 * lambda, 1e-12);
      if (decrease <= 1e-14 * c_trial || scaled_step < 1e-9) return;
    } else {
      lambda *= 10.0;
      if (lambda > 1e8) return;  // no descent left: at the minimum to rounding
    }
  }
  lm_unconverged_ = true;
}

double Solver::scaledCondition(const MatP& N, VecP* weakest) const {
  VecP d = N.diagonal();
  for (int j = 0; j < p_; ++j) {
    if (!(d(j) > 0.0)) {  // a parameter without any influence
      if (weakest) *weakest = VecP::Unit(p_, j);
      return std::numeric_limits<double>::infinity();
    }
    d(j) = 1.0 / std::sqrt(d(j));
  }
  const MatP Ns = d.asDiagonal() * N * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<MatP> eig(Ns);
  const double lmin = eig.eigenvalues()(0), lmax = eig.eigenvalues()(p_ - 1);
  if (weakest) *weakest = eig.eigenvectors().col(0);
  return lmin > 0.0 ? lmax / lmin : std::numeric_limits<double>::infinity();
}

double Solver::checkCondition(const MatP& N, const char* stage) const {
  VecP v;
  const double cond = scaledCondition(N, &v);
  if (cond <= pr_.max_condition) return cond;
  // Name the combination: components of the weakest eigenvector, largest first.
  std::vector<int> idx(p_);
  for (int j = 0; j < p_; ++j) idx[j] = j;
  std::sort(idx.begin(), idx.end(), [&](int x, int y) { return std::abs(v(x)) > std::abs(v(y)); });
  std::ostringstream s;
  s << "ultrasound calibration ill-conditioned " << stage << ": condition number " << cond
    << " of the scaled normal matrix is above the limit " << pr_.max_condition
    << "; the least determined parameter combination is";
  s.setf(std::ios::fixed);
  s.precision(2);
  for (int k = 0; k < p_ && (k == 0 || std::abs(v(idx[k])) >= 0.2); ++k) {
    const double x = v(idx[k]) * (v(idx[0]) < 0 ? -1.0 : 1.0);
    s << (k == 0 ? " " : (x < 0 ? " - " : " + ")) << (k == 0 ? x : std::abs(x)) << " " << kParamNames[idx[k]];
  }
  s << " (pixel spread " << pixel_spread_(0) << " x " << pixel_spread_(1) << " px, probe rotation spread "
    << rotation_spread_(0) * kRadToDeg << " / " << rotation_spread_(1) * kRadToDeg << " / "
    << rotation_spread_(2) * kRadToDeg << " deg RMS)";
  throw DegenerateInputError(s.str());
}

// s_i = sqrt(r_i^T (I -+ H_ii)^-1 r_i) for every observation (minus for the inliers, plus for those left out).
std::vector<double> Solver::standardizedResiduals(const State& st) const {
  const Vec3 w = weights(st);
  MatP N;
  VecP g;
  double c = 0.0;
  normal(st, N, g, c);
  MatFull Ninv = MatFull::Zero();  // padded to the fixed size: the per-observation products stay unrolled
  Ninv.topLeftCorner(p_, p_) = N.ldlt().solve(MatP::Identity(p_, p_));
  std::vector<double> out(obs_.size());
  Mat3P J;
  for (std::size_t i = 0; i < obs_.size(); ++i) {
    const Vec3 r = whitened(obs_[i], st, w, &J);
    const Mat3P JN = J.lazyProduct(Ninv);
    Mat3 H = JN.lazyProduct(J.transpose());
    H = (0.5 * (H + H.transpose())).eval();  // eval: no aliasing
    const Mat3 M = in_[i] ? Mat3(Mat3::Identity() - H) : Mat3(Mat3::Identity() + H);
    // While the leverage (lambda_max(H) <= |H|_F) stays below 1, one Cholesky solve; near 1 (one observation alone
    // determines a direction, r is ~0 along it anyway) an eigendecomposition with a floor keeps s_i finite.
    const Eigen::LLT<Mat3> llt(M);
    double s2 = 0.0;
    if ((!in_[i] || H.norm() < 1.0 - 1e-6) && llt.info() == Eigen::Success) {
      s2 = r.dot(llt.solve(r));
    } else {
      const Eigen::SelfAdjointEigenSolver<Mat3> he(M);
      const Vec3 qv = he.eigenvectors().transpose() * r;
      for (int k = 0; k < 3; ++k) s2 += qv(k) * qv(k) / std::max(he.eigenvalues()(k), 1e-12);
    }
    out[i] = std::sqrt(s2);
  }
  return out;
}

UsCalibrationResult Solver::run() {
  const std::size_t n = obs_.size();
  in_.assign(n, 1);
  checkLayout("(all observations)");
  State st = linearStart();
  w_iso_ = whitening(st.s);
  MatP N;
  VecP g;
  double c = 0.0;
  normal(st, N, g, c);
  checkCondition(N, "at the linear start");
  levenbergMarquardt(st);

  if (pr_.reject_outliers) {
    for (int round = 0;; ++round) {
      const std::vector<double> sres = standardizedResiduals(st);
      std::vector<double> s_in;
      for (std::size_t i = 0; i < n; ++i)
        if (in_[i]) s_in.push_back(sres[i]);
      const double sigma_rob = median(std::move(s_in)) / chi3Median();
      const double gate = pr_.outlier_sigmas * std::sqrt(3.0) * sigma_rob;
      std::vector<char> in_new(n);
      std::size_t rejected = 0;
      for (std::size_t i = 0; i < n; ++i) {
        in_new[i] = !(sres[i] > gate && error(obs_[i], st).norm() > kOutlierMinDistance);
        rejected += !in_new[i];
      }
      if (in_new == in_) break;
      if (2 * rejected > n) {
        std::ostringstream s;
        s << "ultrasound calibration: " << rejected << " of " << n << " observations are outliers beyond "
          << pr_.outlier_sigmas << " robust sigmas, more than half: the data do not fit one calibration";
        throw DegenerateInputError(s.str());
      }
      if (round == kMaxOutlierRounds) {
        warnings_.push_back("outlier rejection stopped after " + std::to_string(kMaxOutlierRounds) +
                            " rounds with the inlier set still changing");
        break;
      }
      in_ = in_new;
      checkLayout("after outlier rejection");
      levenbergMarquardt(st);
    }
  }
  // Statistics and covariance over the inliers (isotropic: the whitening of the final spacing, so that sigma_hat
  // compares with pixel_sigma; neither the covariance nor the scaled condition depends on that common scale).
  w_iso_ = whitening(st.s);
  normal(st, N, g, c);
  UsCalibrationResult res;
  res.condition = checkCondition(N, "at the solution");
  const int n_in = countInliers();
  const double dof = 3.0 * n_in - p_;
  res.sigma_hat = std::sqrt(c / dof);
  MatP cov = N.ldlt().solve(MatP::Identity(p_, p_));
  cov = (0.5 * (cov + cov.transpose()) * (res.sigma_hat * res.sigma_hat)).eval();  // eval: no aliasing
  res.T_probe_image.R = st.R;
  res.T_probe_image.t = st.t;
  res.pixel_spacing = st.s;
  res.covariance = cov.topLeftCorner<8, 8>();
  if (point_) {
    res.point = st.P;
    res.point_covariance = cov.block<3, 3>(8, 8);
  }
  res.residuals.resize(n);
  double ss = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    res.residuals[i] = error(obs_[i], st).norm();
    if (in_[i])
      ss += res.residuals[i] * res.residuals[i];
    else
      res.outliers.push_back(i);
  }
  res.residual_rms = std::sqrt(ss / n_in);
  res.rotation_spread = rotation_spread_;
  res.pixel_spread = pixel_spread_;
  res.iterations = iterations_;
  res.warnings = warnings_;
  if (lm_unconverged_) {
    res.warnings.push_back("Levenberg-Marquardt reached max_iterations (" + std::to_string(pr_.max_iterations) +
                           ") before converging");
  }
  if (start_skew_ > kStartSkewWarning) {
    std::ostringstream s;
    s << "the linear start's image axes are " << start_skew_ * kRadToDeg
      << " deg from perpendicular: the data may not follow a rigid image with a pixel scale";
    res.warnings.push_back(s.str());
  }
  if (!res.outliers.empty()) {
    res.warnings.push_back(std::to_string(res.outliers.size()) + " of " + std::to_string(n) +
                           " observations rejected as outliers");
  }
  if (res.sigma_hat > 3.0 || res.sigma_hat < 1.0 / 3.0) {
    std::ostringstream s;
    s << "the residuals are " << res.sigma_hat << " times the stated noise (pixel_sigma " << pr_.pixel_sigma
      << " px, elevation_sigma " << pr_.elevation_sigma << " m); the covariance follows the residuals";
    res.warnings.push_back(s.str());
  }
  if (!(res.covariance.allFinite() && res.point_covariance.allFinite() && std::isfinite(res.residual_rms))) {
    throw DegenerateInputError("ultrasound calibration: the covariance is not finite (degenerate data)");
  }
  return res;
}

}  // namespace

UsCalibrationResult calibrateUsProbe(const UsCalibrationProblem& pr) {
  const std::size_t n = pr.pixels.size();
  auto bad = [](const std::string& m) { throw InvalidInputError("ultrasound calibration: " + m); };
  if (pr.probe_poses.size() != n) {
    bad("probe_poses has " + std::to_string(pr.probe_poses.size()) + " entries, pixels " + std::to_string(n));
  }
  if (!pr.targets.empty() && pr.targets.size() != n) {
    bad("targets has " + std::to_string(pr.targets.size()) + " entries, pixels " + std::to_string(n) +
        " (empty = one fixed unknown point)");
  }
  {
    std::ostringstream s;
    if (!(std::isfinite(pr.pixel_sigma) && pr.pixel_sigma > 0.0))
      s << "pixel_sigma " << pr.pixel_sigma << " px must be finite and > 0";
    else if (!(std::isfinite(pr.elevation_sigma) && pr.elevation_sigma >= 0.0))
      s << "elevation_sigma " << pr.elevation_sigma << " m must be finite and >= 0";
    else if (!(std::isfinite(pr.outlier_sigmas) && pr.outlier_sigmas > 0.0))
      s << "outlier_sigmas " << pr.outlier_sigmas << " must be finite and > 0";
    else if (pr.max_iterations < 1)
      s << "max_iterations " << pr.max_iterations << " must be >= 1";
    else if (!(std::isfinite(pr.min_rotation_spread) && pr.min_rotation_spread >= 0.0))
      s << "min_rotation_spread " << pr.min_rotation_spread << " rad must be finite and >= 0";
    else if (!(pr.min_pixel_spread_ratio >= 0.0 && pr.min_pixel_spread_ratio < 1.0))
      s << "min_pixel_spread_ratio " << pr.min_pixel_spread_ratio << " must be in [0, 1)";
    else if (!(pr.max_condition > 1.0))
      s << "max_condition " << pr.max_condition << " must be > 1";
    if (!s.str().empty()) bad(s.str());
  }
  std::vector<Observation> obs(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::string idx = "[" + std::to_string(i) + "]";
    if (!pr.pixels[i].allFinite()) bad("pixels" + idx + " is not finite " + fmtVec(pr.pixels[i]));
    const RigidPose& T = pr.probe_poses[i];
    if (!T.R.allFinite() || !T.t.allFinite()) bad("probe_poses" + idx + " is not finite");
    const double dev = (T.R.transpose() * T.R - Mat3::Identity()).cwiseAbs().maxCoeff();
    if (dev > kPoseRotationTolerance || !(T.R.determinant() > 0.0)) {
      std::ostringstream s;
      s << "probe_poses" << idx << " rotation is not a rotation: max |R^T R - I| = " << dev << ", det "
        << T.R.determinant() << ", tolerance " << kPoseRotationTolerance;
      bad(s.str());
    }
    obs[i].q = pr.pixels[i];
    obs[i].R_ref_probe = dev > 1e-12 ? orthonormalizeSvd(T.R) : T.R;
    obs[i].t_ref_probe = T.t;
    if (!pr.targets.empty()) {
      if (!pr.targets[i].allFinite()) bad("targets" + idx + " is not finite " + fmtVec(pr.targets[i]));
      obs[i].p_probe = obs[i].R_ref_probe.transpose() * (pr.targets[i] - T.t);
    }
  }
  return Solver(pr, std::move(obs)).run();
}

Vec3 usPixelToProbe(const RigidPose& T_probe_image, const Eigen::Vector2d& s, const Eigen::Vector2d& q) {
  return T_probe_image * Vec3(s(0) * q(0), s(1) * q(1), 0.0);
}

Vec3 usPixelToReference(const RigidPose& T_ref_probe, const RigidPose& T_probe_image, const Eigen::Vector2d& s,
                        const Eigen::Vector2d& q) {
  return T_ref_probe * usPixelToProbe(T_probe_image, s, q);
}

Mat3 usPixelCovarianceInProbe(const UsCalibrationResult& r, const Eigen::Vector2d& q) {
  const Mat3& R = r.T_probe_image.R;
  const Vec3 lever = R * Vec3(r.pixel_spacing(0) * q(0), r.pixel_spacing(1) * q(1), 0.0);
  Eigen::Matrix<double, 3, 8> J;
  J.block<3, 3>(0, 0) = Mat3::Identity();
  J.block<3, 3>(0, 3) = -skew(lever);
  J.col(6) = R.col(0) * q(0);
  J.col(7) = R.col(1) * q(1);
  const Mat3 C = J * r.covariance * J.transpose();
  return 0.5 * (C + C.transpose());
}

Eigen::Matrix4d usImageToProbeMatrix(const RigidPose& T, const Eigen::Vector2d& s) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.block<3, 1>(0, 0) = T.R.col(0) * s(0);
  M.block<3, 1>(0, 1) = T.R.col(1) * s(1);
  M.block<3, 1>(0, 2) = T.R.col(2) * (0.5 * (s(0) + s(1)));
  M.block<3, 1>(0, 3) = T.t;
  return M;
}

}  // namespace surgnav
