// Request checks of the navigation session (internal to core/src/navigation_session*.cpp).
#pragma once

#include <atomic>
#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include "surgnav/core/calibration_file.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/navigation_session.h"

namespace surgnav {

/// A slot of the kMaxLongCalls waits, released on every way out.
struct NavigationSession::LongCall {
  LongCall(std::atomic<int>& count, const std::string& service) : n(count) {
    if (++n > kMaxLongCalls) {
      --n;
      throw InvalidInputError(service + " refused: " + std::to_string(kMaxLongCalls) +
                              " long calls are already running: try again when one ends");
    }
  }
  ~LongCall() { --n; }
  LongCall(const LongCall&) = delete;
  LongCall& operator=(const LongCall&) = delete;
  std::atomic<int>& n;
};

/// The positions (graph time, tracker frame) of the bodies a calibration records; the input thread appends.
struct NavigationSession::Recording {
  static constexpr std::size_t kMaxSamples = 1000000;  // 60 s of a 1 kHz body is 60 000
  std::atomic<bool> active{false};
  std::mutex mutex;
  std::size_t body_a = 0, body_b = 0;
  std::vector<double> t_a, t_b;  // s since `origin`
  std::vector<Vec3> p_a, p_b;
  Stamp origin;
};

}  // namespace surgnav

namespace surgnav::session_checks {

inline void requireSize(std::size_t size, const std::string& field) {
  if (size > NavigationSession::kMaxRequestItems) {
    throw InvalidInputError("field '" + field + "' has " + std::to_string(size) + " entries, more than the cap of " +
                            std::to_string(NavigationSession::kMaxRequestItems));
  }
}

/// The points of a request field, each finite (InvalidInputError naming field[i]).
inline const std::vector<Vec3>& finitePoints(const std::vector<Vec3>& points, const std::string& field) {
  requireSize(points.size(), field);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) throw InvalidInputError(field + "[" + std::to_string(i) + "] contains NaN or Inf");
  }
  return points;
}

/// A duration field in (0, kMaxDuration] s; 0 = `fallback`.
inline double durationField(double value, double fallback, const std::string& field) {
  const double v = value == 0.0 ? fallback : value;
  if (!(std::isfinite(v) && v > 0.0 && v <= NavigationSession::kMaxDuration)) {
    throw InvalidInputError("field '" + field + "' must be in (0, " + std::to_string(int(NavigationSession::kMaxDuration)) +
                            "] s (0 = default), got " + fmt(value));
  }
  return v;
}

inline Provenance provenanceNow(const std::string& method, int64_t samples, double residual) {
  Provenance p;
  p.date = isoTimestampUtc();
  p.method = method;
  p.samples = samples;
  p.residual = residual;
  return p;
}

}  // namespace surgnav::session_checks
