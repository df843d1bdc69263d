// A device: one source of stamped data with one clock (an optical tracker with its bodies, a second tracker, a
// robot's joint-state driver), CONVENTIONS.md section 9. It owns the clock model of its stamps:
//   graph time = device stamp + clock_offset          (applied once, at ingest, by the navigation session)
//   sigma_t^2  = clock_offset_sigma^2 + stamp_jitter^2 (a sample's time uncertainty: the motion term of
//                                                      tracked_buffer.h adds V sigma_t^2 V^T to its covariance)
// The scene gives the model (`devices:`); a stored ~calibrate_time_offset replaces the offset and its sigma (the
// jitter is the scene's: a user measures it, doc/time.md). Thread safety: the clock is read per sample by the input
// thread and set by a service thread: atomics.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "surgnav/core/scene_config.h"
#include "surgnav/core/time.h"

namespace surgnav {

struct ClockModel {
  double offset = 0.0;        ///< s
  double offset_sigma = 0.0;  ///< s
  double jitter = 0.0;        ///< s
  /// sqrt(offset_sigma^2 + jitter^2) (s).
  double timeSigma() const;
};

class Device {
 public:
  explicit Device(const DeviceConfig& config);
  const std::string& name() const { return name_; }
  ClockModel clock() const;
  /// A calibrated offset and its sigma (s); the jitter stays.
  void setOffset(double offset, double offset_sigma);
  /// The graph time of a device stamp; 0 stays 0 (a driver's "not visible").
  Stamp toGraphTime(Stamp device_stamp) const {
    return device_stamp.isZero() ? device_stamp
                                 : Stamp::fromNs(device_stamp.ns() + offset_ns_.load(std::memory_order_relaxed));
  }
  double timeSigma() const { return time_sigma_.load(std::memory_order_relaxed); }

  std::vector<std::size_t> bodies;  ///< its tracked bodies (scene order)
  std::vector<std::size_t> chains;  ///< its kinematic chains (scene order)

 private:
  std::string name_;
  std::atomic<std::int64_t> offset_ns_{0};
  std::atomic<double> offset_sigma_{0.0}, jitter_{0.0}, time_sigma_{0.0};
};

}  // namespace surgnav
