// The publishing rules of a stream of results about one chain, shared by the navigation session's watches
// (ErrorBound, pose, markers) and the OpenIGTLink bridge (TRANSFORM and STRING per watch):
// - a change of validity or status is always published (a body going stale between samples is news);
// - otherwise only what the caller asks for: an update of an edge on the chain, a rate tick (the session), or what
//   the rate limit lets through (the bridge);
// - per stream, stamps never decrease: a result about data older than what was published (a valid chain whose
//   common time lags an invalid verdict) is dropped;
// - one valid message per chain state: two bodies updating at the same stamp give one message.
// The status is compared as text (the message text is not: it carries an age that changes every time).
#pragma once

#include <chrono>
#include <string>
#include <string_view>

#include "surgnav/core/time.h"

namespace surgnav {

/// What was last published on a stream.
class StreamState {
 public:
  bool published() const { return published_; }
  bool lastValid() const { return valid_; }
  Stamp lastStamp() const { return stamp_; }
  const std::string& lastStatus() const { return status_; }
  /// Nothing published yet, or validity or status differ from the last publication.
  bool changed(bool valid, std::string_view status) const {
    return !published_ || valid != valid_ || status != status_;
  }
  void record(bool valid, std::string_view status, Stamp stamp) {
    published_ = true;
    valid_ = valid;
    status_ = status;  // reuses the capacity: no allocation once the longest status was seen
    stamp_ = stamp;
  }
  /// A new timeline (the clock jumped back): ordering starts over.
  void reset() { published_ = false; }

 private:
  bool published_ = false, valid_ = false;
  std::string status_;
  Stamp stamp_;
};

/// The session's rule for a watch: `requested` (an update of its chain, a rate tick) or a change publishes, in
/// stamp order, one valid message per stamp.
class WatchGate {
 public:
  /// True when the result is to be published (and then recorded as published).
  bool admit(bool valid, std::string_view status, Stamp stamp, bool requested) {
    const bool changed = state_.changed(valid, status);
    if (!requested && !changed) return false;
    if (state_.published() && stamp < state_.lastStamp()) return false;
    if (valid && state_.published() && state_.lastValid() && stamp == state_.lastStamp()) return false;
    state_.record(valid, status, stamp);
    return true;
  }
  void reset() { state_.reset(); }
  const StreamState& state() const { return state_; }

 private:
  StreamState state_;
};

/// The bridge's rule: a change goes out at once, anything else at most once per `period` (a credit of one period at
/// most, so 60 Hz input under a 50 Hz limit gives 50 Hz, not 30).
class RateLimitedGate {
 public:
  using Clock = std::chrono::steady_clock;
  bool admit(bool valid, std::string_view status, Stamp stamp, Clock::time_point now, Clock::duration period) {
    const bool changed = state_.changed(valid, status);
    if (!changed && now < next_due_) return false;
    next_due_ = changed || now - next_due_ > period ? now + period : next_due_ + period;
    state_.record(valid, status, stamp);
    return true;
  }
  const StreamState& state() const { return state_; }

 private:
  StreamState state_;
  Clock::time_point next_due_{};
};

}  // namespace surgnav
