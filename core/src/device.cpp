#include "surgnav/core/device.h"

#include <cmath>

namespace surgnav {

double ClockModel::timeSigma() const { return std::sqrt(offset_sigma * offset_sigma + jitter * jitter); }

Device::Device(const DeviceConfig& config) : name_(config.name) {
  jitter_.store(config.stamp_jitter);
  setOffset(config.clock_offset, config.clock_offset_sigma);
}

ClockModel Device::clock() const {
  ClockModel c;
  c.offset = static_cast<double>(offset_ns_.load()) * 1e-9;
  c.offset_sigma = offset_sigma_.load();
  c.jitter = jitter_.load();
  return c;
}

void Device::setOffset(double offset, double offset_sigma) {
  offset_ns_.store(Stamp(offset).ns());
  offset_sigma_.store(offset_sigma);
  const double j = jitter_.load();
  time_sigma_.store(std::sqrt(offset_sigma * offset_sigma + j * j));
}

}  // namespace surgnav
