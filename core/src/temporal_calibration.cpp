// Temporal calibration (see temporal_calibration.h for the method, the sign convention and PLUS's).
#include "surgnav/core/temporal_calibration.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>

#include <Eigen/Dense>

#include "surgnav/core/errors.h"
#include "surgnav/core/point_set.h"

namespace surgnav {
namespace {

constexpr std::size_t kMinSamples = 10;
constexpr int kNearest = 3;                   // samples always inside the smoother's kernel
constexpr double kWiden = 1.5;                // kernel half-width over the distance to the kNearest-th sample
constexpr std::size_t kQuadraticMin = 5;      // samples needed for a local quadratic (else local linear)
constexpr double kSmoothRatio = 1.5;          // smooth the moving stream unless sparser than this x the fixed
// Candidate smoother half-widths, in mean moving sample intervals, for the cross-validation (0: the narrowest
// kernel, kWiden x the distance to the third-nearest sample).
constexpr double kBandwidths[] = {0.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0};
constexpr double kMinResolution = 1e-5;       // s, PLUS's MINIMUM_SAMPLING_RESOLUTION_SEC
constexpr double kShapeFloor = 1e-3;          // (1 - rho) difference always counted as "as good" (4.5 % rms)
constexpr double kKappaWarning = 3.0;         // residual autocorrelation inflation worth a warning
constexpr double kCorrelationWarning = 0.9;   // best correlation worth a warning
constexpr int kMaxRecentring = 50;            // fine-window moves while its minimum sits on its border

const char* const kWhat = "temporal calibration: ";

std::string num(double v) {
  std::ostringstream s;
  s << std::setprecision(6) << v;
  return s.str();
}

/// A stream with stamps relative to a common origin (keeps precision for epoch stamps).
struct Stream {
  std::vector<double> t;
  std::vector<double> v;
  std::size_t size() const { return t.size(); }
  double meanInterval() const { return (t.back() - t.front()) / static_cast<double>(t.size() - 1); }
};

void checkSignal(const TimeSignal& s, const std::string& name) {
  if (s.t.size() != s.value.size()) {
    throw InvalidInputError(kWhat + name + ": t has " + std::to_string(s.t.size()) + " stamps but value has " +
                            std::to_string(s.value.size()));
  }
  if (s.t.size() < kMinSamples) {
    throw InvalidInputError(kWhat + name + ": " + std::to_string(s.t.size()) + " samples, need at least " +
                            std::to_string(kMinSamples));
  }
  for (std::size_t i = 0; i < s.t.size(); ++i) {
    if (!std::isfinite(s.t[i])) {
      throw InvalidInputError(kWhat + name + ": t[" + std::to_string(i) + "] is " + num(s.t[i]));
    }
    if (!std::isfinite(s.value[i])) {
      throw InvalidInputError(kWhat + name + ": value[" + std::to_string(i) + "] is " + num(s.value[i]));
    }
    if (i > 0 && !(s.t[i] > s.t[i - 1])) {
      throw InvalidInputError(kWhat + name + ": stamps not strictly increasing at index " + std::to_string(i) +
                              " (t[" + std::to_string(i - 1) + "] = " + num(s.t[i - 1]) + " s, t[" +
                              std::to_string(i) + "] = " + num(s.t[i]) + " s): sort them and drop duplicates");
    }
  }
}

void checkOptions(const TemporalCalibrationOptions& o) {
  if (!(std::isfinite(o.max_lag) && o.max_lag > 0.0)) {
    throw InvalidInputError(std::string(kWhat) + "max_lag " + num(o.max_lag) + " s must be finite and > 0");
  }
  if (!(std::isfinite(o.resolution) && o.resolution >= kMinResolution && o.resolution <= o.max_lag)) {
    throw InvalidInputError(std::string(kWhat) + "resolution " + num(o.resolution) + " s must lie in [" +
                            num(kMinResolution) + ", max_lag = " + num(o.max_lag) + "] s");
  }
  if (!(std::isfinite(o.coarse_step) && (o.coarse_step == 0.0 || o.coarse_step >= o.resolution))) {
    throw InvalidInputError(std::string(kWhat) + "coarse_step " + num(o.coarse_step) +
                            " s must be 0 (automatic) or >= resolution " + num(o.resolution) + " s");
  }
  if (o.fine_span < 1) {
    throw InvalidInputError(std::string(kWhat) + "fine_span " + std::to_string(o.fine_span) + " must be >= 1");
  }
  if (!(o.min_correlation >= 0.0 && o.min_correlation < 1.0)) {
    throw InvalidInputError(std::string(kWhat) + "min_correlation " + num(o.min_correlation) + " must lie in [0, 1)");
  }
  if (!std::isfinite(o.smoothing)) {
    throw InvalidInputError(std::string(kWhat) + "smoothing " + num(o.smoothing) + " s must be finite");
  }
  if (!(std::isfinite(o.uniqueness_sigmas) && o.uniqueness_sigmas > 0.0)) {
    throw InvalidInputError(std::string(kWhat) + "uniqueness_sigmas " + num(o.uniqueness_sigmas) +
                            " must be finite and > 0");
  }
}

/// Linear interpolation, held at the end values outside the span (vtkPiecewiseFunction's clamping, which
/// plus_compatible relies on). `slope` (optional) receives the segment's slope (0 outside the span).
/// `hint` speeds up monotone queries.
double interpolate(const Stream& s, double t, std::size_t& hint, double* slope = nullptr) {
  const std::size_t n = s.size();
  if (t <= s.t.front() || t >= s.t.back()) {
    if (slope) {  // the end segment's slope exactly at an end, 0 beyond (held value)
      const bool front = t <= s.t.front();
      const std::size_t j = front ? 0 : n - 2;
      const bool on_end = front ? t == s.t.front() : t == s.t.back();
      *slope = on_end ? (s.v[j + 1] - s.v[j]) / (s.t[j + 1] - s.t[j]) : 0.0;
    }
    return t <= s.t.front() ? s.v.front() : s.v.back();
  }
  if (hint >= n - 1 || s.t[hint] > t) hint = 0;
  if (s.t[hint + 1] <= t) {
    hint = static_cast<std::size_t>(std::upper_bound(s.t.begin() + static_cast<std::ptrdiff_t>(hint), s.t.end(), t) -
                                    s.t.begin()) - 1;
  }
  const double dt = s.t[hint + 1] - s.t[hint];
  const double dv = s.v[hint + 1] - s.v[hint];
  if (slope) *slope = dv / dt;
  return s.v[hint] + (t - s.t[hint]) / dt * dv;
}

/// Local quadratic regression of a stream at t (local linear below kQuadraticMin samples in the kernel), with a
/// triangular kernel of half-width h = max(min_half_width, kWiden x the distance from t to its kNearest-th
/// sample): at least three samples weigh in, so two nearly coincident stamps cannot make a slope spike. Sample
/// `exclude` is left out (s.size(): none; used by the cross-validation). t must lie inside the span.
void localFit(const Stream& s, double t, double min_half_width, std::size_t exclude, double& value, double& slope) {
  std::size_t hint = 0;
  double lin_slope = 0.0;
  const double lin_value = interpolate(s, t, hint, &lin_slope);  // hint: the segment [hint, hint + 1] around t
  const std::size_t n = s.size();
  // Distance to the kNearest-th sample: merge outwards from t.
  std::size_t lo = hint + 1, hi = hint + 1;  // next candidates: lo - 1 leftwards, hi rightwards
  double d_far = 0.0;
  for (int found = 0; found < kNearest && (lo > 0 || hi < n);) {
    const double dl = lo > 0 ? t - s.t[lo - 1] : std::numeric_limits<double>::infinity();
    const double dr = hi < n ? s.t[hi] - t : std::numeric_limits<double>::infinity();
    const std::size_t next = dl <= dr ? lo - 1 : hi;
    d_far = std::min(dl, dr);
    if (dl <= dr) --lo; else ++hi;
    if (next != exclude) ++found;
  }
  const double h = std::max(min_half_width, kWiden * d_far);
  // Weighted least squares of v = b0 + b1 d + b2 d^2, d = (t_k - t) / h (scaled for conditioning).
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Vector3d T = Eigen::Vector3d::Zero();
  std::size_t count = 0;
  auto add = [&](std::size_t k) {
    if (k == exclude) return;
    const double d = (s.t[k] - t) / h;
    const double w = 1.0 - std::abs(d);
    const Eigen::Vector3d x(1.0, d, d * d);
    S.noalias() += w * x * x.transpose();
    T.noalias() += w * s.v[k] * x;
    ++count;
  };
  for (std::size_t k = hint + 1; k-- > 0 && t - s.t[k] < h;) add(k);
  for (std::size_t k = hint + 1; k < n && s.t[k] - t < h; ++k) add(k);
  if (count >= kQuadraticMin) {
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(S);
    if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
      const Eigen::Vector3d b = ldlt.solve(T);
      if (b.allFinite()) {
        value = b(0);
        slope = b(1) / h;
        return;
      }
    }
  }
  const double det = S(0, 0) * S(1, 1) - S(0, 1) * S(0, 1);
  if (det > 1e-12 * S(0, 0) * S(1, 1)) {
    value = (S(1, 1) * T(0) - S(0, 1) * T(1)) / det;
    slope = (S(0, 0) * T(1) - S(0, 1) * T(0)) / det / h;
    return;
  }
  if (exclude < n && exclude > 0 && exclude + 1 < n) {  // fall back on the neighbours of the left-out sample
    slope = (s.v[exclude + 1] - s.v[exclude - 1]) / (s.t[exclude + 1] - s.t[exclude - 1]);
    value = s.v[exclude - 1] + (t - s.t[exclude - 1]) * slope;
    return;
  }
  value = lin_value;
  slope = lin_slope;
}

/// Mean squared leave-one-out prediction error of localFit() at the interior samples (bandwidth selection).
double crossValidation(const Stream& s, double min_half_width) {
  double ss = 0.0;
  for (std::size_t k = 1; k + 1 < s.size(); ++k) {
    double value = 0.0, slope = 0.0;
    localFit(s, s.t[k], min_half_width, k, value, slope);
    ss += (s.v[k] - value) * (s.v[k] - value);
  }
  return ss / static_cast<double>(s.size() - 2);
}

/// The moving stream as a function of time: PLUS's linear interpolation, or the local regression of localFit()
/// evaluated once at every sample (value and slope) and joined by cubic Hermite segments (C1, so the cost is
/// smooth in the lag, and O(1) per query). Held at the end values outside the span.
class MovingModel {
 public:
  /// min_half_width < 0: linear interpolation.
  MovingModel(const Stream& s, double min_half_width)
      : s_(s), smooth_(min_half_width >= 0.0), min_half_width_(min_half_width) {
    if (!smooth_) return;
    value_.resize(s.size());
    slope_.resize(s.size());
    for (std::size_t k = 0; k < s.size(); ++k) {
      // At the two ends the fit point sits on the span's border: nudge it inside.
      const double t = std::clamp(s.t[k], s.t.front() + 1e-9 * (s.t[1] - s.t[0]),
                                  s.t.back() - 1e-9 * (s.t.back() - s.t[s.size() - 2]));
      localFit(s, t, min_half_width, s.size(), value_[k], slope_[k]);
    }
  }
  const Stream& stream() const { return s_; }

  /// The local regression itself at t (its value and slope), or the linear interpolation.
  double direct(double t, std::size_t& hint, double* slope) const {
    if (!smooth_ || t <= s_.t.front() || t >= s_.t.back()) return operator()(t, hint, slope);
    double value = 0.0, d = 0.0;
    localFit(s_, t, min_half_width_, s_.size(), value, d);
    if (slope) *slope = d;
    return value;
  }

  /// Value at t; `slope` (optional): its time derivative (0 outside the span).
  double operator()(double t, std::size_t& hint, double* slope = nullptr) const {
    if (!smooth_) return interpolate(s_, t, hint, slope);
    double dummy = 0.0;
    interpolate(s_, t, hint, &dummy);  // positions hint
    if (t <= s_.t.front() || t >= s_.t.back()) {
      if (slope) *slope = 0.0;
      return t <= s_.t.front() ? value_.front() : value_.back();
    }
    const std::size_t j = hint;
    const double dt = s_.t[j + 1] - s_.t[j];
    const double u = (t - s_.t[j]) / dt;
    const double u2 = u * u, u3 = u2 * u;
    const double p0 = value_[j], p1 = value_[j + 1], m0 = slope_[j] * dt, m1 = slope_[j + 1] * dt;
    if (slope) {
      *slope =
          ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1) / dt;
    }
    return (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1;
  }

 private:
  const Stream& s_;
  bool smooth_;
  double min_half_width_;
  std::vector<double> value_, slope_;
};

/// Mean and sample standard deviation (N - 1) of x[begin..end).
void meanStd(const std::vector<double>& x, std::size_t begin, std::size_t end, double& mean, double& sd) {
  mean = 0.0;
  for (std::size_t i = begin; i < end; ++i) mean += x[i];
  mean /= static_cast<double>(end - begin);
  double ss = 0.0;
  for (std::size_t i = begin; i < end; ++i) ss += (x[i] - mean) * (x[i] - mean);
  sd = end - begin > 1 ? std::sqrt(ss / static_cast<double>(end - begin - 1)) : 0.0;
}

/// The PLUS SSD cost of one lag, both polarities at once.
struct LagCost {
  double ssd[2] = {0.0, 0.0};  ///< [0]: polarity +1, [1]: polarity -1
  double moving_sd = 0.0;      ///< standard deviation of the interpolated moving values
};

/// Scores lags: the fixed samples against the moving stream interpolated at their stamps + lag.
class LagScorer {
 public:
  LagScorer(const Stream& fixed, const MovingModel& moving, bool plus) : fixed_(fixed), moving_(moving), plus_(plus) {
    const std::size_t n = fixed_.size();
    f_norm_.resize(n);
    m_.resize(n);
    if (!plus_) {  // normalised once: the window is the same for every lag
      double mean = 0.0, sd = 0.0;
      meanStd(fixed_.v, 0, n, mean, sd);
      for (std::size_t i = 0; i < n; ++i) f_norm_[i] = (fixed_.v[i] - mean) / sd;
    }
  }

  LagCost operator()(double lag) {
    const std::size_t n = fixed_.size();
    std::size_t hint = 0;
    for (std::size_t i = 0; i < n; ++i) m_[i] = moving_(fixed_.t[i] + lag, hint);
    LagCost c;
    double m_mean = 0.0;
    meanStd(m_, 0, n, m_mean, c.moving_sd);
    // PLUS keeps a flat stretch unscaled (factor 1) rather than dividing by ~0.
    const double m_scale = c.moving_sd < 1e-10 ? 1.0 : 1.0 / c.moving_sd;
    if (plus_) normaliseFixedOnShiftedSpan(lag);
    for (std::size_t i = 0; i < n; ++i) {
      const double m = (m_[i] - m_mean) * m_scale;
      const double dp = f_norm_[i] - m, dn = f_norm_[i] + m;
      c.ssd[0] += dp * dp;
      c.ssd[1] += dn * dn;
    }
    return c;
  }

  /// PLUS normalises its fixed values in place at each lag over the samples with stamps in
  /// [F0 + lag, Fn + lag] (first index at or after the start, last at or before the end).
  void normaliseFixedOnShiftedSpan(double lag) {
    const std::size_t n = fixed_.size();
    const double start = fixed_.t.front() + lag, stop = fixed_.t.back() + lag;
    std::size_t first = 0, last = n - 1;
    for (std::size_t i = 0; i < n; ++i) {
      if (fixed_.t[i] >= start) {
        first = i;
        break;
      }
    }
    for (std::size_t i = n - 1; i != 0; --i) {
      if (fixed_.t[i] <= stop) {
        last = i;
        break;
      }
    }
    double mean = 0.0, sd = 0.0;
    meanStd(fixed_.v, first, last + 1, mean, sd);
    const double scale = sd < 1e-10 ? 1.0 : 1.0 / sd;
    for (std::size_t i = 0; i < n; ++i) f_norm_[i] = (fixed_.v[i] - mean) * scale;
  }

  const std::vector<double>& fixedNormalised() const { return f_norm_; }
  const std::vector<double>& movingValues() const { return m_; }

 private:
  const Stream& fixed_;
  const MovingModel& moving_;
  bool plus_;
  std::vector<double> f_norm_;
  std::vector<double> m_;
};

/// A cost curve on a lag grid for both polarities, as 1 - p rho = SSD / (2 (N - 1)).
struct Curve {
  std::vector<double> lag;
  std::vector<double> q[2];
};

/// The minimum of a fine grid search.
struct FineMinimum {
  double lag = 0.0;
  double ssd = 0.0;
  bool at_edge = false;  ///< on -max_lag or +max_lag
};

/// Default mode: grid of `res` around `centre`, clipped to [-L, L] (the edges themselves included), recentred
/// while the minimum is on a border that is not an edge; then a parabola through the minimum and neighbours.
FineMinimum fineSearchDefault(LagScorer& score, int p, double centre, double half_width, double res, double L) {
  const int half = static_cast<int>(std::ceil(half_width / res - 1e-9));
  FineMinimum best;
  for (int iteration = 0; iteration <= kMaxRecentring; ++iteration) {
    std::vector<double> lags;
    if (centre - half * res < -L) lags.push_back(-L);
    for (int j = -half; j <= half; ++j) {
      const double lag = centre + j * res;
      if (lag > -L && lag < L) lags.push_back(lag);
    }
    if (centre + half * res > L) lags.push_back(L);
    std::vector<double> ssd(lags.size());
    std::size_t k = 0;
    for (std::size_t i = 0; i < lags.size(); ++i) {
      ssd[i] = score(lags[i]).ssd[p];
      if (ssd[i] < ssd[k]) k = i;
    }
    best.lag = lags[k];
    best.ssd = ssd[k];
    best.at_edge = std::abs(lags[k]) >= L;
    if (best.at_edge) return best;
    if (k == 0 || k + 1 == lags.size()) {  // on the border of the window, inside the range: move the window
      centre = lags[k];
      continue;
    }
    // Vertex of the parabola through three equally spaced points (neighbours of an interior grid point).
    const double a = ssd[k - 1], b = ssd[k], c = ssd[k + 1];
    const double h1 = lags[k] - lags[k - 1], h2 = lags[k + 1] - lags[k];
    const double denom = a - 2.0 * b + c;
    if (std::abs(h1 - h2) < 1e-9 * res && denom > 0.0) {
      const double shift = std::clamp(0.5 * (a - c) / denom, -0.5, 0.5) * res;
      const LagCost at = score(best.lag + shift);
      if (at.ssd[p] <= best.ssd) {
        best.lag += shift;
        best.ssd = at.ssd[p];
      }
    }
    return best;
  }
  return best;
}

/// plus_compatible: PLUS's grid lo + j step while <= hi (first of equal minima), no clipping, no refinement.
FineMinimum gridSearchPlus(LagScorer& score, int p, double lo, double hi, double step, Curve* curve) {
  FineMinimum best;
  best.ssd = std::numeric_limits<double>::infinity();
  for (int j = 0;; ++j) {
    const double lag = lo + j * step;
    if (lag > hi + 1e-12) break;
    const LagCost c = score(lag);
    if (curve) {
      curve->lag.push_back(lag);
      for (int s = 0; s < 2; ++s) curve->q[s].push_back(c.ssd[s]);
    }
    if (c.ssd[p] < best.ssd) {
      best.ssd = c.ssd[p];
      best.lag = lag;
    }
  }
  return best;
}

/// The estimated value at the vertex of a coarse local minimum k (parabola through k-1, k, k+1 when interior).
double vertexValue(const std::vector<double>& q, std::size_t k) {
  if (k == 0 || k + 1 == q.size()) return q[k];
  const double denom = q[k - 1] - 2.0 * q[k] + q[k + 1];
  if (!(denom > 0.0)) return q[k];
  const double d = q[k + 1] - q[k - 1];
  return q[k] - d * d / (8.0 * denom);
}

bool isLocalMinimum(const std::vector<double>& q, std::size_t k) {
  const bool left = k == 0 || q[k] <= q[k - 1];
  const bool right = k + 1 == q.size() || q[k] <= q[k + 1];
  return left && right;
}

/// Bartlett-weighted autocorrelation inflation of the residuals, kappa >= 1.
double autocorrelationInflation(const std::vector<double>& r, std::size_t K) {
  double r0 = 0.0;
  for (double x : r) r0 += x * x;
  if (!(r0 > 0.0)) return 1.0;
  double kappa = 1.0;
  for (std::size_t k = 1; k <= K && k < r.size(); ++k) {
    double rk = 0.0;
    for (std::size_t i = 0; i + k < r.size(); ++i) rk += r[i] * r[i + k];
    kappa += 2.0 * (1.0 - static_cast<double>(k) / static_cast<double>(K + 1)) * rk / r0;
  }
  return std::max(kappa, 1.0);
}

/// offset_sigma and the aligned fit's statistics at `lag` (see the header, step 8).
struct Uncertainty {
  double sigma = 0.0;
  double kappa = 1.0;
  double correlation = 0.0;
  std::size_t used = 0;
};

Uncertainty gaussNewtonSigma(const Stream& fixed, const MovingModel& model, double lag, double polarity) {
  const Stream& moving = model.stream();
  std::vector<double> x, y, d;
  std::size_t hint = 0;
  for (std::size_t i = 0; i < fixed.size(); ++i) {
    const double t = fixed.t[i] + lag;
    if (t < moving.t.front() || t > moving.t.back()) continue;  // clamped (plus_compatible): no information
    double slope = 0.0;
    const double m = model.direct(t, hint, &slope);
    x.push_back(polarity * m);
    d.push_back(polarity * slope);
    y.push_back(fixed.v[i]);
  }
  Uncertainty u;
  u.used = x.size();
  if (u.used < kMinSamples) {
    throw DegenerateInputError(std::string(kWhat) + "only " + std::to_string(u.used) +
                               " fixed samples overlap the moving stream at the optimum (need " +
                               std::to_string(kMinSamples) + ")");
  }
  const double n = static_cast<double>(u.used);
  double xm = 0.0, ym = 0.0;
  for (std::size_t i = 0; i < u.used; ++i) {
    xm += x[i];
    ym += y[i];
  }
  xm /= n;
  ym /= n;
  double sxx = 0.0, sxy = 0.0, syy = 0.0;
  for (std::size_t i = 0; i < u.used; ++i) {
    sxx += (x[i] - xm) * (x[i] - xm);
    sxy += (x[i] - xm) * (y[i] - ym);
    syy += (y[i] - ym) * (y[i] - ym);
  }
  if (!(sxx > 0.0) || !(syy > 0.0)) {
    throw DegenerateInputError(std::string(kWhat) + "no motion in the aligned samples (a flat stretch of the " +
                               (sxx > 0.0 ? "fixed" : "moving") + " stream)");
  }
  u.correlation = sxy / std::sqrt(sxx * syy);
  const double a = sxy / sxx;  // fixed units per moving unit
  std::vector<double> r(u.used), g(u.used);
  double ss = 0.0;
  for (std::size_t i = 0; i < u.used; ++i) {
    r[i] = (y[i] - ym) - a * (x[i] - xm);
    ss += r[i] * r[i];
    g[i] = a * d[i];  // d f_i / d lag, fixed units per second
  }
  // Orthogonal to [1, x]: the scale a and bias b are fitted too.
  double gm = 0.0, gx = 0.0;
  for (std::size_t i = 0; i < u.used; ++i) gm += g[i];
  gm /= n;
  for (std::size_t i = 0; i < u.used; ++i) gx += (g[i] - gm) * (x[i] - xm);
  double sgg = 0.0;
  for (std::size_t i = 0; i < u.used; ++i) {
    const double gp = (g[i] - gm) - gx / sxx * (x[i] - xm);
    sgg += gp * gp;
  }
  if (!(sgg > 0.0)) {
    throw DegenerateInputError(std::string(kWhat) + "the moving stream has no slope at the aligned samples");
  }
  const double s2 = ss / (n - 3.0);
  const double nw = std::ceil(4.0 * std::pow(n / 100.0, 2.0 / 9.0));
  const double interp = std::ceil(4.0 * moving.meanInterval() / fixed.meanInterval());
  const std::size_t K = std::min(static_cast<std::size_t>(std::max(nw, interp)), u.used / 4);
  u.kappa = autocorrelationInflation(r, K);
  u.sigma = std::sqrt(u.kappa * s2 / sgg);
  return u;
}

}  // namespace

TimeSignal principalAxisSignal(const std::vector<double>& t, const std::vector<Vec3>& positions, double min_spread,
                               double axis_t_min, double axis_t_max) {
  const std::string what = "principal-axis signal: ";
  if (t.size() != positions.size()) {
    throw InvalidInputError(what + "t has " + std::to_string(t.size()) + " stamps but positions has " +
                            std::to_string(positions.size()));
  }
  if (positions.empty()) throw InvalidInputError(what + "no positions");
  if (!(std::isfinite(min_spread) && min_spread >= 0.0)) {
    throw InvalidInputError(what + "min_spread " + num(min_spread) + " m must be finite and >= 0");
  }
  if (std::isnan(axis_t_min) || std::isnan(axis_t_max) || !(axis_t_min <= axis_t_max)) {
    throw InvalidInputError(what + "axis window [" + num(axis_t_min) + ", " + num(axis_t_max) + "] s is empty");
  }
  std::vector<Vec3> window;
  for (std::size_t i = 0; i < positions.size(); ++i) {
    if (!positions[i].allFinite()) throw InvalidInputError(what + "positions[" + std::to_string(i) + "] is not finite");
    if (!std::isfinite(t[i])) throw InvalidInputError(what + "t[" + std::to_string(i) + "] is " + num(t[i]));
    if (t[i] >= axis_t_min && t[i] <= axis_t_max) window.push_back(positions[i]);
  }
  if (window.size() < 2) {
    throw DegenerateInputError(what + std::to_string(window.size()) + " samples in the axis window [" +
                               num(axis_t_min) + ", " + num(axis_t_max) + "] s, need at least 2");
  }
  const PrincipalLayout layout = principalLayout(window);
  // Relative floor: rounding leaves a spread of ~1e-16 x the coordinates of a still set.
  const double floor = std::max(min_spread, 1e-12 * (1.0 + layout.centroid.norm()));
  if (!(layout.spreads(0) >= floor)) {
    throw DegenerateInputError(what + "the positions do not move: first principal spread " + num(layout.spreads(0)) +
                               " m is below the minimum " + num(min_spread) + " m");
  }
  Vec3 axis = layout.axes.col(0);
  Eigen::Index largest = 0;
  axis.cwiseAbs().maxCoeff(&largest);
  if (axis(largest) < 0.0) axis = -axis;
  TimeSignal out;
  out.t = t;
  out.value.reserve(positions.size());
  for (const Vec3& p : positions) out.value.push_back((p - layout.centroid).dot(axis));
  return out;
}

TemporalCalibrationResult calibrateTemporalOffset(const TimeSignal& signal, const TimeSignal& reference,
                                                  const TemporalCalibrationOptions& options) {
  checkSignal(signal, "signal");
  checkSignal(reference, "reference");
  checkOptions(options);
  const double L = options.max_lag;
  const bool plus = options.plus_compatible;

  // Roles: the moving stream is interpolated at the fixed stream's stamps.
  const double rate_signal = static_cast<double>(signal.t.size() - 1) / (signal.t.back() - signal.t.front());
  const double rate_reference =
      static_cast<double>(reference.t.size() - 1) / (reference.t.back() - reference.t.front());
  bool signal_is_moving = true;
  if (options.moving == MovingStream::kReference) signal_is_moving = false;
  if (options.moving == MovingStream::kDenser) signal_is_moving = rate_signal >= rate_reference;
  const TimeSignal& moving_in = signal_is_moving ? signal : reference;
  const TimeSignal& fixed_in = signal_is_moving ? reference : signal;
  const std::string moving_name = signal_is_moving ? "signal" : "reference";
  const std::string fixed_name = signal_is_moving ? "reference" : "signal";

  // The common span [A, B]; PLUS requires A + L < B - L.
  const double origin = fixed_in.t.front();
  const double F0 = fixed_in.t.front() - origin, Fn = fixed_in.t.back() - origin;
  const double M0 = moving_in.t.front() - origin, Mn = moving_in.t.back() - origin;
  const double A = std::max(F0, M0), B = std::min(Fn, Mn);
  if (!(A + L < B - L)) {
    throw DegenerateInputError(std::string(kWhat) + "overlap too short for the lag range: the streams share " +
                               num(std::max(B - A, 0.0)) + " s, need more than 2 max_lag = " + num(2.0 * L) + " s");
  }
  // Windows (header, step 1; plus_compatible: PLUS's).
  const double fixed_lo = plus ? A : std::max(F0, M0 + L), fixed_hi = plus ? B : std::min(Fn, Mn - L);
  const double moving_lo = plus ? A + L : -std::numeric_limits<double>::infinity();
  const double moving_hi = plus ? B - L : std::numeric_limits<double>::infinity();
  Stream fixed, moving;
  for (std::size_t i = 0; i < fixed_in.t.size(); ++i) {
    const double t = fixed_in.t[i] - origin;
    if (t >= fixed_lo && t <= fixed_hi) {
      fixed.t.push_back(t);
      fixed.v.push_back(fixed_in.value[i]);
    }
  }
  for (std::size_t i = 0; i < moving_in.t.size(); ++i) {
    const double t = moving_in.t[i] - origin;
    if (t >= moving_lo && t <= moving_hi) {
      moving.t.push_back(t);
      moving.v.push_back(moving_in.value[i]);
    }
  }
  if (fixed.size() < kMinSamples || moving.size() < 2) {
    throw DegenerateInputError(std::string(kWhat) + "overlap too short for the lag range: " +
                               std::to_string(fixed.size()) + " " + fixed_name + " samples and " +
                               std::to_string(moving.size()) + " " + moving_name +
                               " samples in the window, need at least " + std::to_string(kMinSamples) + " and 2");
  }
  for (const auto* s : {&fixed, &moving}) {
    double mean = 0.0, sd = 0.0;
    meanStd(s->v, 0, s->size(), mean, sd);
    if (!(sd > 1e-12 * std::max(1.0, std::abs(mean)))) {
      throw DegenerateInputError(std::string(kWhat) + (s == &fixed ? fixed_name : moving_name) +
                                 ": no motion: the values are constant (" + num(mean) + ") over the window");
    }
  }
  const std::size_t N = fixed.size();
  const double two_dof = 2.0 * static_cast<double>(N - 1);  // SSD of uncorrelated normalised signals

  // Coarse grid (header, step 5).
  const double step_wanted = options.coarse_step > 0.0 ? options.coarse_step : fixed.meanInterval();
  const double coarse = std::max(step_wanted, options.resolution);
  const double half_width = options.fine_span * coarse;
  // The moving stream's model (header, step 2).
  const double dt_fixed = fixed.meanInterval(), dt_moving = moving.meanInterval();
  double min_half_width = options.smoothing > 0.0 ? options.smoothing : -1.0;  // -1: linear interpolation
  if (!plus && options.smoothing < 0.0 && dt_moving <= kSmoothRatio * dt_fixed) {
    double best_cv = std::numeric_limits<double>::infinity();
    for (double c : kBandwidths) {
      const double cv = crossValidation(moving, c * dt_moving);
      if (cv < best_cv) {
        best_cv = cv;
        min_half_width = c * dt_moving;
      }
    }
  }
  if (plus) min_half_width = -1.0;
  const MovingModel model(moving, min_half_width);
  LagScorer score(fixed, model, plus);
  Curve curve;
  int polarity_index = 0;
  std::size_t k_best = 0;  // the coarse minimum the fine search started from
  FineMinimum best;
  if (!plus) {
    const int intervals = std::max(1, static_cast<int>(std::ceil(2.0 * L / coarse - 1e-9)));
    const double step = 2.0 * L / intervals;
    for (int k = 0; k <= intervals; ++k) {
      const double lag = k == intervals ? L : -L + k * step;
      const LagCost c = score(lag);
      curve.lag.push_back(lag);
      for (int s = 0; s < 2; ++s) curve.q[s].push_back(c.ssd[s] / two_dof);
    }
    for (int s = 0; s < 2; ++s) {
      for (std::size_t k = 0; k < curve.lag.size(); ++k) {
        if (curve.q[s][k] < curve.q[polarity_index][k_best]) {
          polarity_index = s;
          k_best = k;
        }
      }
    }
    best = fineSearchDefault(score, polarity_index, curve.lag[k_best], half_width, options.resolution, L);
  } else {
    // Each polarity on its own, the smaller |lag| adopted (PLUS's rule, ties to the inverted one as PLUS).
    Curve coarse_curve;
    gridSearchPlus(score, 0, -L, L, coarse, &coarse_curve);
    FineMinimum per[2];
    std::size_t coarse_best[2] = {0, 0};
    for (int s = 0; s < 2; ++s) {
      std::size_t& k = coarse_best[s];  // first of equal minima, as PLUS's strict comparison
      for (std::size_t i = 1; i < coarse_curve.lag.size(); ++i) {
        if (coarse_curve.q[s][i] < coarse_curve.q[s][k]) k = i;
      }
      const double c = coarse_curve.lag[k];
      per[s] = gridSearchPlus(score, s, c - half_width, c + half_width, options.resolution, nullptr);
    }
    polarity_index = std::abs(per[0].lag) < std::abs(per[1].lag) ? 0 : 1;
    k_best = coarse_best[polarity_index];
    best = per[polarity_index];
    best.at_edge = std::abs(best.lag) >= L - 0.5 * options.resolution;
    curve.lag = coarse_curve.lag;
    for (int s = 0; s < 2; ++s) {
      for (double v : coarse_curve.q[s]) curve.q[s].push_back(v / two_dof);
    }
  }
  const double polarity = polarity_index == 0 ? 1.0 : -1.0;
  const double to_offset = signal_is_moving ? -1.0 : 1.0;  // offset = to_offset * lambda
  if (best.at_edge) {
    throw DegenerateInputError(std::string(kWhat) + "the cost is lowest at the edge of the search range (offset " +
                               num(to_offset * best.lag) + " s, max_lag " + num(L) +
                               " s): the offset may lie beyond it; widen max_lag");
  }

  // Figures at the optimum (header, step 7).
  const LagCost at = score(best.lag);
  TemporalCalibrationResult result;
  result.plus_lag = best.lag;
  result.offset = to_offset * best.lag;
  result.correlation_sign = polarity;
  result.signal_is_moving = signal_is_moving;
  result.samples = N;
  result.error = std::sqrt(at.ssd[polarity_index]) * at.moving_sd;
  result.rms_error = std::sqrt(at.ssd[polarity_index] / static_cast<double>(N)) * at.moving_sd;
  {
    const std::vector<double>& f = score.fixedNormalised();
    std::vector<double> m(N);
    double m_mean = 0.0, m_sd = 0.0;
    if (!plus) {
      m = score.movingValues();
      meanStd(m, 0, N, m_mean, m_sd);
    } else {
      // PLUS: the moving samples strictly inside (F0 + lambda, Fn + lambda), normalised, interpolated (clamped).
      Stream inside;
      for (std::size_t j = 0; j < moving.size(); ++j) {
        if (moving.t[j] > fixed.t.front() + best.lag && moving.t[j] < fixed.t.back() + best.lag) {
          inside.t.push_back(moving.t[j]);
          inside.v.push_back(moving.v[j]);
        }
      }
      if (inside.size() < 2) throw DegenerateInputError(std::string(kWhat) + "no moving samples at the optimum");
      meanStd(inside.v, 0, inside.size(), m_mean, m_sd);
      std::size_t hint = 0;
      for (std::size_t i = 0; i < N; ++i) m[i] = interpolate(inside, fixed.t[i] + best.lag, hint);
    }
    const double m_scale = m_sd < 1e-10 ? 1.0 : 1.0 / m_sd;
    double worst = 0.0;
    for (std::size_t i = 0; i < N; ++i) {
      worst = std::max(worst, std::abs(f[i] - polarity * (m[i] - m_mean) * m_scale));
    }
    result.max_error = worst * at.moving_sd;
  }

  // Offset uncertainty and correlation (header, step 8).
  const Uncertainty u = gaussNewtonSigma(fixed, model, best.lag, polarity);
  result.offset_sigma = u.sigma;
  result.correlation = u.correlation;
  result.effective_samples = static_cast<double>(u.used) / u.kappa;
  if (result.correlation < options.min_correlation) {
    throw DegenerateInputError(std::string(kWhat) + "the streams do not match: best correlation " +
                               num(result.correlation) + " (offset " + num(result.offset) +
                               " s) is below min_correlation " + num(options.min_correlation));
  }

  // Uniqueness (header, step 6): another coarse local minimum statistically as low as the best.
  const double q_best = at.ssd[polarity_index] / two_dof;  // the curve's own measure at the optimum
  const double z = options.uniqueness_sigmas;
  const double threshold = std::max(z * z * 4.0 * q_best / result.effective_samples, kShapeFloor);
  for (int s = 0; s < 2; ++s) {
    const std::vector<double>& q = curve.q[s];
    for (std::size_t k = 0; k < q.size(); ++k) {
      if (s == polarity_index && k == k_best) continue;
      if (!isLocalMinimum(q, k)) continue;
      // Coarse vertex first (cheap); a candidate within one curvature unit of the threshold is refined on
      // the fine grid over +-1 coarse step (a coarse parabola misjudges a narrow minimum).
      double v = vertexValue(q, k);
      const double curvature = k > 0 && k + 1 < q.size() ? std::abs(q[k - 1] + q[k + 1] - 2.0 * q[k]) : 0.0;
      if (std::min(v, q[k]) > q_best + threshold + curvature) continue;
      v = std::min(v, q[k]);
      const double step = curve.lag.size() > 1 ? curve.lag[1] - curve.lag[0] : coarse;
      for (double lag = std::max(curve.lag[k] - step, -L); lag <= std::min(curve.lag[k] + step, L) + 1e-12;
           lag += options.resolution) {
        v = std::min(v, score(lag).ssd[s] / two_dof);
      }
      if (v > q_best + threshold) continue;
      if (s == polarity_index) {
        // A distinct basin only when a bump of the same significance separates it from the best one.
        double bump = -std::numeric_limits<double>::infinity();
        for (std::size_t i = std::min(k, k_best) + 1; i < std::max(k, k_best); ++i) bump = std::max(bump, q[i]);
        if (bump - v <= threshold) {
          if (k == 0 || k + 1 == q.size()) {
            result.warnings.push_back("the minimum's confidence region reaches the edge of the search range (offset " +
                                      num(to_offset * curve.lag[k]) + " s): widen max_lag to see beyond it");
          }
          continue;
        }
      }
      std::ostringstream msg;
      msg << kWhat << "minimum not unique: ";
      if (s != polarity_index) msg << "the inverted polarity at ";
      msg << "offset " << num(to_offset * curve.lag[k]) << " s fits as well as offset " << num(result.offset)
          << " s (1 - correlation " << num(v) << " vs " << num(q_best) << ", difference below "
          << num(threshold) << ")";
      if (k == 0 || k + 1 == q.size()) msg << "; at the edge of the search range the offset may lie beyond max_lag";
      msg << ": a motion periodic within the lag range? record a less regular motion or narrow max_lag";
      throw DegenerateInputError(msg.str());
    }
  }
  if (result.correlation < kCorrelationWarning) {
    result.warnings.push_back("low correlation " + num(result.correlation) +
                              " of the aligned signals: check that both streams saw the same motion");
  }
  if (u.kappa > kKappaWarning) {
    result.warnings.push_back("residuals strongly autocorrelated (kappa " + num(u.kappa) +
                              "): a model mismatch between the streams; offset_sigma may be optimistic");
  }
  return result;
}

}  // namespace surgnav
