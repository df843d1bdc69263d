// Time in the core: a Stamp is an integer count of nanoseconds (ROS's own resolution), so a stamp read from a
// tracker message leaves the node exactly as it came in (CONVENTIONS.md section 9: no double-seconds rounding).
// Durations (max_age, gaps, latencies) stay double seconds: differences of stamps are exact integers first and
// become seconds only at the end.
//
// A Stamp converts implicitly from double seconds (rounded to the nearest nanosecond) so that core code and tests
// can write `graph.addTrackedSample("pointer", 1.5, ...)`; the ROS layer never does: it uses fromNs() with the
// message's own sec/nsec. A non-finite or out-of-range double gives the invalid stamp (valid() == false), which
// every entry point refuses by name. There is deliberately no implicit conversion back to double (sec() says it).
#pragma once

#include <cmath>
#include <cstdint>
#include <iosfwd>
#include <limits>
#include <string>

namespace surgnav {

class Stamp {
 public:
  constexpr Stamp() = default;
  /// Seconds, rounded to the nearest nanosecond; NaN, +-Inf or beyond +-292 years give the invalid stamp.
  Stamp(double seconds) : ns_(fromSeconds(seconds)) {}  // NOLINT(google-explicit-constructor): see the header
  static constexpr Stamp fromNs(std::int64_t ns) { return Stamp(ns, Exact{}); }
  static constexpr Stamp invalid() { return Stamp(kInvalidNs, Exact{}); }
  static constexpr Stamp max() { return Stamp(std::numeric_limits<std::int64_t>::max(), Exact{}); }

  constexpr std::int64_t ns() const { return ns_; }
  constexpr double sec() const { return static_cast<double>(ns_) * 1e-9; }
  constexpr bool valid() const { return ns_ != kInvalidNs; }
  constexpr bool isZero() const { return ns_ == 0; }

  /// a - b in seconds (exact in nanoseconds before the conversion).
  friend constexpr double operator-(Stamp a, Stamp b) { return static_cast<double>(a.ns_ - b.ns_) * 1e-9; }
  /// The stamp `seconds` later (rounded to the nanosecond).
  friend Stamp operator+(Stamp a, double seconds) { return fromNs(a.ns_ + fromSeconds(seconds)); }
  friend Stamp operator-(Stamp a, double seconds) { return fromNs(a.ns_ - fromSeconds(seconds)); }
  Stamp& operator+=(double seconds) { return *this = *this + seconds; }

  friend constexpr bool operator==(Stamp a, Stamp b) { return a.ns_ == b.ns_; }
  friend constexpr bool operator!=(Stamp a, Stamp b) { return a.ns_ != b.ns_; }
  friend constexpr bool operator<(Stamp a, Stamp b) { return a.ns_ < b.ns_; }
  friend constexpr bool operator<=(Stamp a, Stamp b) { return a.ns_ <= b.ns_; }
  friend constexpr bool operator>(Stamp a, Stamp b) { return a.ns_ > b.ns_; }
  friend constexpr bool operator>=(Stamp a, Stamp b) { return a.ns_ >= b.ns_; }

 private:
  struct Exact {};
  static constexpr std::int64_t kInvalidNs = std::numeric_limits<std::int64_t>::min();
  constexpr Stamp(std::int64_t ns, Exact) : ns_(ns) {}
  static std::int64_t fromSeconds(double s) {
    if (!(std::abs(s) <= 9.2e9)) return kInvalidNs;  // NaN, Inf and beyond +-292 years
    const double ns = s * 1e9;
    return static_cast<std::int64_t>(ns + (ns >= 0.0 ? 0.5 : -0.5));  // round half away from zero, inline
  }

  std::int64_t ns_ = 0;
};

/// "1718000000.123456789" (nanoseconds shown exactly), "invalid" for the invalid stamp.
std::string toString(Stamp t);
std::ostream& operator<<(std::ostream& out, Stamp t);

}  // namespace surgnav
