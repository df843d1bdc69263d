// The navigation session's temporal calibration (~calibrate_time_offset, navigation_session.h): two bodies of two
// devices moving rigidly together, their positions recorded (or taken from their buffers), each projected on its
// first principal axis, the two 1-D signals aligned (temporal_calibration.h); the device's new offset stored
// through the write path and applied.
#include <cmath>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/navigation_session.h"
#include "session_checks.h"

namespace surgnav {

void NavigationSession::record(std::size_t body, Stamp stamp, const RigidPose& T) {
  Recording& r = *recording_;
  if (!r.active.load(std::memory_order_acquire)) return;
  std::lock_guard<std::mutex> lock(r.mutex);
  if (body == r.body_a && r.t_a.size() < Recording::kMaxSamples) {
    r.t_a.push_back(stamp - r.origin);
    r.p_a.push_back(T.t);
  } else if (body == r.body_b && r.t_b.size() < Recording::kMaxSamples) {
    r.t_b.push_back(stamp - r.origin);
    r.p_b.push_back(T.t);
  }
}

namespace {

/// The valid buffered samples of a body as (s since origin, position).
void bufferedSamples(const FrameGraph& graph, const std::string& frame, Stamp origin, std::vector<double>& t,
                     std::vector<Vec3>& p) {
  for (const TrackedSample& s : graph.trackedSamples(frame)) {
    if (!s.valid) continue;
    t.push_back(s.stamp - origin);
    p.push_back(s.pose.t);
  }
}

}  // namespace

TimeOffsetReply NavigationSession::calibrateTimeOffset(const TimeOffsetRequest& req, const std::string& caller,
                                                      Clock& clock) {
  Device* device = findDevice(req.device);
  Device* reference = findDevice(req.reference_device);
  if (!device) throw InvalidInputError("no device named '" + req.device + "' in the scene");
  if (!reference) throw InvalidInputError("no device named '" + req.reference_device + "' in the scene (reference_device)");
  if (device == reference) throw InvalidInputError("device and reference_device are both '" + req.device + "'");
  const std::size_t a = findBody(req.frame), b = findBody(req.reference_frame);
  if (a == bodies_.size() || body_device_[a] != device) {
    throw InvalidInputError("frame '" + req.frame + "' is not a tracked body of device '" + req.device + "'");
  }
  if (b == bodies_.size() || body_device_[b] != reference) {
    throw InvalidInputError("reference_frame '" + req.reference_frame + "' is not a tracked body of device '" +
                            req.reference_device + "'");
  }
  if (!(std::isfinite(req.duration) && req.duration >= 0.0 && req.duration <= kMaxDuration)) {
    throw InvalidInputError("field 'duration' must be in [0, " + fmt(kMaxDuration) + "] s (0 = the buffered samples), got " +
                            fmt(req.duration));
  }
  TemporalCalibrationOptions options;
  options.max_lag = req.max_lag == 0.0 ? 0.5 : req.max_lag;
  if (!(std::isfinite(options.max_lag) && options.max_lag > 0.0 && options.max_lag <= 2.0)) {
    throw InvalidInputError("field 'max_lag' must be in (0, 2] s (0 = 0.5), got " + fmt(req.max_lag));
  }

  // The two position streams on the graph's clock (the device's current offset applied), as s since an origin.
  std::vector<double> t_a, t_b;
  std::vector<Vec3> p_a, p_b;
  const Stamp origin = graph_->now();
  if (req.duration > 0.0) {
    LongCall slot(long_calls_, "calibrate_time_offset");
    Recording& r = *recording_;
    {
      std::lock_guard<std::mutex> lock(r.mutex);
      if (r.active.load()) throw InvalidInputError("calibrate_time_offset refused: another calibration is recording");
      r.body_a = a;
      r.body_b = b;
      r.t_a.clear();
      r.t_b.clear();
      r.p_a.clear();
      r.p_b.clear();
      r.origin = origin;
      r.active.store(true, std::memory_order_release);
    }
    const Stamp start = clock.now();
    const double wall_start = clock.wallSeconds();
    bool ok = true;
    while ((clock.now() - start) < req.duration && clock.wallSeconds() - wall_start < req.duration + 5.0) {
      if (!clock.sleep(0.01)) {
        ok = false;
        break;
      }
    }
    std::lock_guard<std::mutex> lock(r.mutex);
    r.active.store(false, std::memory_order_release);
    if (!ok) throw InvalidInputError("calibrate_time_offset: shutting down");
    t_a.swap(r.t_a);
    t_b.swap(r.t_b);
    p_a.swap(r.p_a);
    p_b.swap(r.p_b);
  } else {
    bufferedSamples(*graph_, req.frame, origin, t_a, p_a);
    bufferedSamples(*graph_, req.reference_frame, origin, t_b, p_b);
  }
  const std::string what = "calibrate_time_offset '" + req.device + "' against '" + req.reference_device + "'";
  for (const auto& [n, frame] : {std::make_pair(t_a.size(), req.frame), std::make_pair(t_b.size(), req.reference_frame)}) {
    if (n < 10) {
      throw DegenerateInputError(what + ": only " + std::to_string(n) + " samples of '" + frame +
                                 "' (the body must be tracked during the recording)");
    }
  }
  TimeOffsetReply reply;
  try {
    const TimeSignal signal = principalAxisSignal(t_a, p_a);
    const TimeSignal ref = principalAxisSignal(t_b, p_b);
    reply.alignment = calibrateTemporalOffset(signal, ref, options);
  } catch (const Error& e) {
    throw DegenerateInputError(what + ": " + e.what());
  }
  const TemporalCalibrationResult& r = reply.alignment;
  const ClockModel before = device->clock();
  const ClockModel ref_clock = reference->clock();
  reply.previous_offset = before.offset;
  reply.offset = before.offset + r.offset;
  // The reference's own offset is uncertain too: the device's offset inherits it.
  reply.offset_sigma = std::sqrt(r.offset_sigma * r.offset_sigma + ref_clock.offset_sigma * ref_clock.offset_sigma);
  reply.error = std::sqrt(std::max(0.0, 2.0 * (1.0 - r.correlation)));
  if (!(std::abs(reply.offset) <= kMaxClockOffset)) {
    throw DegenerateInputError(what + ": the offset " + fmt(reply.offset) + " s is beyond +-" + fmt(kMaxClockOffset) +
                               " s: synchronise the clocks first");
  }
  std::ostringstream msg;
  msg.precision(4);
  msg << what << ": offset " << reply.offset * 1e3 << " ms (was " << before.offset * 1e3 << " ms, change "
      << r.offset * 1e3 << " ms), sigma " << reply.offset_sigma * 1e3 << " ms, correlation " << r.correlation << " over "
      << r.samples << " samples";
  for (const std::string& w : r.warnings) msg << "; warning: " << w;
  if (req.store) {
    StoredDeviceClock stored;
    stored.name = device->name();
    stored.clock_offset = reply.offset;
    stored.clock_offset_sigma = reply.offset_sigma;
    stored.provenance = session_checks::provenanceNow("temporal_calibration", static_cast<int64_t>(r.samples),
                                                      r.rms_error);
    stored.provenance.note = "against device '" + reference->name() + "', bodies '" + req.frame + "' / '" +
                             req.reference_frame + "'";
    std::vector<std::string> names;
    for (const auto& d : devices_) names.push_back(d->name());
    const WriteResult w = store_->writeDeviceClock(caller, stored, names);
    if (!w.accepted) throw Error(w.message);
    device->setOffset(reply.offset, reply.offset_sigma);
    // The buffered samples move with the clock, so the device's edges stay continuous on the graph's time.
    for (std::size_t body : device->bodies) graph_->shiftTracked(bodies_[body]->config().frame, r.offset);
    for (std::size_t chain : device->chains) chains_[chain]->shift(r.offset);
    graph_->bumpVersion();
    reply.stored = true;
    msg << "; " << w.message;
    listener_.log(LogLevel::Info, "calibrate_time_offset by " + caller + ": " + msg.str());
  }
  reply.message = msg.str();
  return reply;
}

}  // namespace surgnav
