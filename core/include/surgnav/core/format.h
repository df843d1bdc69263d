// Numbers in messages: the one formatting helper of the core (error messages, logs, the calibration file).
#pragma once

#include <string>

namespace surgnav {

/// `v` with `precision` significant digits (ostream's general format: 6 by default; 15 for stamps and durations
/// in messages, 17 for a double that must read back exactly).
std::string fmt(double v, int precision = 6);

}  // namespace surgnav
