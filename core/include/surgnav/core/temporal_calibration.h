// Temporal calibration: the constant offset between two devices' clocks, from one motion both devices saw
// (ROS-free). The core of `~calibrate_time_offset` (CONVENTIONS.md section 9); it takes two time-stamped 1-D
// position signals, as PLUS toolkit's temporal calibration does, so recordings can be calibrated offline.
//
// Reference method: PLUS toolkit, vtkPlusTemporalCalibrationAlgo (PlusToolkit/PlusLib,
// src/PlusCalibration/vtkTemporalCalibrationAlgo/), re-implemented here, not copied.
//
// SIGN CONVENTION. `offset` is the number to ADD to `signal`'s stamps to put them on `reference`'s clock:
//     signal stamp + offset = reference clock time of the same instant,
// i.e. the device `clock_offset` of section 9 when `reference` is on the graph's clock. Relation to PLUS:
// PLUS reports TrackerLagSec = MovingLagSec = lambda, the lag of its "moving" stream (the tracker) behind its
// "fixed" stream (the video): the fixed signal at fixed stamp t matches the moving signal at moving stamp
// t + lambda, so lambda > 0 when the tracker data lags the video. Hence
//     signal = PLUS's moving (tracker) stream, reference = its fixed (video) stream:  offset = -TrackerLagSec;
//     signal = PLUS's fixed (video) stream, reference = its moving (tracker) stream:  offset = +TrackerLagSec.
// Swapping the two arguments negates the offset (exactly when the same stream is interpolated in both calls).
// The two clocks must already agree to within max_lag (the search range) and overlap by more than 2 max_lag: a
// gross difference (another epoch, a boot-time clock) is removed before calling. Stamps may be large (epoch
// seconds): they are taken relative to the first fixed stamp inside.
//
// THE METHOD (default). Below, "fixed" is the stream used at its own stamps and "moving" the one evaluated at
// the fixed stamps + lag (PLUS's roles; options.moving picks them, by default the denser stream is the moving
// one, as PLUS recommends: the dense tracker is evaluated at the sparse video stamps).
//   1. Window: the fixed samples with stamps in [max(F0, M0 + L), min(Fn, Mn - L)], L = max_lag, F0..Fn and
//      M0..Mn the two streams' spans: every shifted stamp t_i + lag, |lag| <= L, then lies inside the moving
//      span, so no value is ever extrapolated and every lag is scored on the same N samples. As PLUS, the common
//      span must be longer than 2 L; the window must hold at least 10 samples.
//   2. The moving stream as a function of time. A moving stream not sparser than 1.5 x the fixed one is
//      smoothed: a local quadratic regression (local linear below 5 samples) with a triangular kernel of
//      half-width h = max(h_cv, 1.5 x the distance to the third-nearest sample), h_cv chosen by leave-one-out
//      cross-validation among {0, 2, 3, 4, 6, 8, 12, 16} mean moving intervals; evaluated at every moving sample
//      (value and slope) and joined by cubic Hermite segments. The kernel is symmetric (zero phase: it moves no
//      lag). Why not PLUS's linear interpolation: the cost of a linear interpolant of a dense noisy stream is
//      rough (its slope noise sqrt(2) sigma / dt), its lag scatters far more than its curvature predicts
//      (60 Hz against 60 Hz, 1 mm noise on a 20 mm motion, 10 s: standard deviation 7.0 ms against a predicted
//      0.69 ms; smoothed: 1.50 ms against 1.50 ms). A sparser moving stream is interpolated linearly, as PLUS.
//      options.smoothing overrides the choice.
//   3. Normalisation (PLUS's STD mode): the fixed window values to zero mean and unit sample standard deviation
//      (N - 1); for each candidate lag the N moving values m_i(lag) = m(t_i + lag) likewise.
//   4. Cost (PLUS's SSD): SSD(lag) = sum_i (f~_i - p m~_i(lag))^2 for the polarity p = +1 or -1 (a principal
//      axis has no sign). With both normalised over the same N samples SSD = 2 (N - 1) (1 - p rho(lag)), rho
//      the Pearson correlation: independent of units, scales and biases; both polarities come from one pass.
//   5. Search (PLUS's): a coarse grid over [-L, L] with step <= coarse_step (0: the mean sample interval of the
//      fixed window, PLUS's image frame period), then a grid of step `resolution` over +-fine_span coarse steps
//      around the coarse minimum (PLUS: 3), clipped to [-L, L] (recentred while the minimum sits on its border),
//      then a parabola through the fine minimum and its two neighbours (sub-resolution; PLUS stops at the grid).
//      The polarity is the one of the lower cost (PLUS adopts the one of the smaller |lag|).
//   6. Refusals (DegenerateInputError): the minimum on the edge of [-L, L] (the true offset may lie beyond:
//      widen max_lag); a best correlation below min_correlation (the streams did not see the same motion); a
//      minimum that is not unique: another local minimum of the coarse cost of either polarity (refined on the
//      fine grid) as low as the best within d = max(uniqueness_sigmas^2 4 q* / N_eff, 1e-3), q = SSD / (2 (N - 1))
//      (= 1 - rho) and q* its value at the optimum; for the same polarity only when a bump higher than the
//      candidate by d separates the two (else it is the same basin). d is the cost difference whose z-score
//      0.5 sqrt(N_eff dq / q*) is uniqueness_sigmas; 1e-3: normalised shapes within sqrt(2e-3) = 4.5 % rms.
//      Typical of a motion periodic within the lag range.
//   7. Figures, in the value unit of the MOVING stream (see signal_is_moving):
//      error      = sqrt(SSD*) s_m  (PLUS's CalibrationError = sqrt(-BestCorrelationValue) /
//                   BestCorrelationNormalizationFactor, s_m the standard deviation of the moving values at the
//                   optimum). The root of a SUM: it grows as sqrt(N) (compare runs of similar N);
//      rms_error  = sqrt(SSD* / N) s_m, the RMS misfit of the aligned signals;
//      max_error  = max_i |f~_i - p m~_i| s_m (PLUS's MaxCalibrationError).
//   8. offset_sigma (Gauss-Newton on the model f_i = a p m(t_i + lag) + b): with the residuals r_i of the linear
//      fit at the optimum, s^2 = sum r_i^2 / (N - 3), the sensitivities g_i = a p m'(t_i + lag) (m' the slope of
//      the local regression itself at t_i + lag, or of the linear segment) made orthogonal to [1, m] (a and b are
//      fitted too):  offset_sigma^2 = kappa s^2 / sum g_i^2.  kappa = max(1, 1 + 2 sum_{k=1..K} (1 - k/(K+1))
//      rho_k) inflates for the autocorrelation rho_k of the residuals (Bartlett weights; K = max(4 (N/100)^(2/9),
//      4 x moving interval / fixed interval), at most N/4): N_eff = N / kappa. It counts sample noise and stamp
//      jitter of both streams (both show in the residuals). Monte Carlo (std of the estimate / mean sigma, 100-400
//      seeded trials of 10-20 s): 0.9-1.2 for dense or equal rates, 0.05-1 mm noise on a 20 mm motion, and for a
//      sparse stream interpolated at a dense one with 1 mm noise; conservative (about 1.5) when the sparse
//      stream's interpolation error dominates its noise (it counts as noise; the default roles avoid that case).
//      Slow model errors (a non-linear video metric, a bent path) correlate the residuals over longer than K
//      samples and are then underestimated (a warning names kappa above 3).
//
// plus_compatible = true reproduces PLUS's computation itself, quirks included, to compare with its numbers:
//   - the moving stream linearly interpolated, the fixed stream over the whole common span [A, B] =
//     [max(F0, M0), min(Fn, Mn)], the moving stream cropped to [A + L, B - L] and held at its end values outside
//     (vtkPiecewiseFunction's clamping): near both ends of the span fixed samples are compared with a constant;
//     those residuals are part of PLUS's CalibrationError and usually give its MaxCalibrationError;
//   - per lag, the fixed values normalised over its samples with stamps in [F0 + lag, Fn + lag] (PLUS
//     normalises its fixed signal in place at every lag) while the SSD sums over all of them;
//   - coarse grid -L + k step (k >= 0, up to L), fine grid from the coarse minimum - fine_span steps, not clipped,
//     no parabola; each polarity searched on its own, the one of the smaller |lag| adopted;
//   - max_error with the moving values normalised over its samples strictly inside (F0 + lambda, Fn + lambda)
//     (as PLUS; PLUS's fixed normalisation there is that of the last lag it evaluated, here that of lambda:
//     0.005 mm apart on PLUS's test data).
//   The refusals of step 6 still apply (q* is then the clamped cost); offset_sigma and the correlation use the
//   samples that see real moving data. PLUS computes its principal axis from the tracker samples in
//   [A + L, B - L] only: principalAxisSignal()'s axis window reproduces that.
//
// Reproduction (core/test/test_temporal_calibration.cpp: PLUS's water-tank recording, its line-segmentation
// baseline as the video signal): plus_compatible gives TrackerLagSec -0.0648266 s, CalibrationError 25.01 mm and
// MaxCalibrationError 9.66 mm against PLUS's -0.0648266 s, 25.0423 and 9.60017 (its tolerances 0.005 s and 1.0);
// the default method gives -0.0638 s and error 19.5 mm (no clamped ends).
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "surgnav/core/types.h"

namespace surgnav {

/// A time-stamped 1-D signal: t in seconds (strictly increasing; any clock), value in any unit.
struct TimeSignal {
  std::vector<double> t;
  std::vector<double> value;
};

/// The 1-D motion signal of a 3-D position stream (PLUS's tracker-side signal): each position minus the
/// centroid, projected on the first principal axis of the positions (the axis's largest component is made
/// positive, so the sign is reproducible; calibrateTemporalOffset() tries both polarities anyway). t is passed
/// through. InvalidInputError for a size mismatch, no samples, NaN/Inf; DegenerateInputError when the positions
/// do not move: first principal spread (RMS extent, m) below min_spread (m).
/// axis_t_min, axis_t_max (s): only the samples with t in [axis_t_min, axis_t_max] define the axis and the
/// centroid (PLUS uses the tracker samples in [A + max_lag, B - max_lag], see the header comment); every sample is
/// projected.
TimeSignal principalAxisSignal(const std::vector<double>& t, const std::vector<Vec3>& positions,
                               double min_spread = 1e-4,
                               double axis_t_min = -std::numeric_limits<double>::infinity(),
                               double axis_t_max = std::numeric_limits<double>::infinity());

/// Which stream is interpolated (PLUS's "moving" stream); the other is used at its own stamps ("fixed").
enum class MovingStream {
  kDenser,     ///< the one with the higher mean sample rate (ties: signal), PLUS's recommendation
  kSignal,     ///< `signal`
  kReference,  ///< `reference`
};

struct TemporalCalibrationOptions {
  double max_lag = 0.5;       ///< s, search range [-max_lag, +max_lag] (PLUS's default); > 0
  double resolution = 0.001;  ///< s, step of the fine lag grid (PLUS's SamplingResolutionSec); >= 1e-5, <= max_lag
  double coarse_step = 0.0;   ///< s, coarse grid step; 0 = the mean sample interval of the fixed stream (PLUS)
  int fine_span = 3;          ///< the fine grid covers +-fine_span coarse steps (PLUS: 3); >= 1
  MovingStream moving = MovingStream::kDenser;
  /// s, the moving stream's model (step 2): < 0 (default): automatic (cross-validated smoother, or linear
  /// interpolation of a sparser moving stream); 0: linear interpolation (PLUS); > 0: the smoother with at least
  /// this kernel half-width. Ignored (linear) when plus_compatible.
  double smoothing = -1.0;
  double min_correlation = 0.5;   ///< refused below this best Pearson correlation; in [0, 1)
  double uniqueness_sigmas = 3.0; ///< z-score a competing minimum must be worse by (step 6); > 0
  bool plus_compatible = false;   ///< reproduce PLUS's computation (see the header comment)
};

struct TemporalCalibrationResult {
  double offset = 0.0;        ///< s: add to `signal`'s stamps to put them on `reference`'s clock
  double offset_sigma = 0.0;  ///< s: standard deviation of offset (step 8)
  double error = 0.0;         ///< PLUS's CalibrationError, moving stream's unit (see the header comment)
  double max_error = 0.0;     ///< PLUS's MaxCalibrationError, moving stream's unit
  double rms_error = 0.0;     ///< RMS misfit of the aligned signals, moving stream's unit
  double correlation = 0.0;   ///< Pearson correlation of the aligned signals (polarity applied), <= 1
  double correlation_sign = 1.0;  ///< +1 or -1: the polarity that matched
  double plus_lag = 0.0;      ///< s: PLUS's MovingLagSec (TrackerLagSec): -offset if signal_is_moving, else +offset
  bool signal_is_moving = true;   ///< whether `signal` was the interpolated stream (the unit of the errors)
  std::size_t samples = 0;        ///< fixed samples in the cost at the optimum
  double effective_samples = 0.0; ///< N_eff = samples / kappa
  std::vector<std::string> warnings;  ///< e.g. the minimum's confidence region reaching the edge of the range
};

/// Estimates the clock offset of `signal` against `reference` (see the header comment for the method, the sign
/// and PLUS's). InvalidInputError for NaN/Inf, unsorted or duplicate stamps, a size mismatch, fewer than 10
/// samples, bad options; DegenerateInputError for a signal without motion, an overlap too short for the lag
/// range, a minimum on the edge of the range, a minimum that is not unique, a best correlation below
/// min_correlation (the message says which).
TemporalCalibrationResult calibrateTemporalOffset(const TimeSignal& signal, const TimeSignal& reference,
                                                  const TemporalCalibrationOptions& options = {});

}  // namespace surgnav
