// Typed errors of the surgnav core. Every message names the frame, field or value at fault.
// The ROS layer catches surgnav::Error at callback and service boundaries and answers success = false.
#pragma once

#include <stdexcept>
#include <string>

namespace surgnav {

/// Base of every error the core throws.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad input: NaN/Inf, a non-orthonormal rotation, a covariance that is not symmetric PSD, a confidence
/// outside (0, 1), mismatched sizes.
class InvalidInputError : public Error {
 public:
  using Error::Error;
};

/// Input that is well formed but cannot determine the answer (collinear fiducials, a static pivot set,
/// a Cayley parameter at a half turn).
class DegenerateInputError : public Error {
 public:
  using Error::Error;
};

/// A frame name the graph does not know.
class UnknownFrameError : public Error {
 public:
  using Error::Error;
};

/// Two frames without a path between them.
class NotConnectedError : public Error {
 public:
  using Error::Error;
};

/// An edge that would give a frame a second parent or close a loop, or that the caller may not change.
class TreeStructureError : public Error {
 public:
  using Error::Error;
};

/// A chain through a placeholder edge (a registration or calibration that has not been made yet).
class UncalibratedError : public Error {
 public:
  using Error::Error;
};

/// A tracked edge whose newest sample is older than its max_age.
class StaleDataError : public Error {
 public:
  using Error::Error;
};

/// A tracked edge whose body the tracker reported lost (or sent NaN for), or that has no sample yet.
class MissingDataError : public Error {
 public:
  using Error::Error;
};

/// A query outside a tracked edge's buffered time range.
class ExtrapolationError : public Error {
 public:
  using Error::Error;
};

/// Scene configuration or calibration file problems (the message names the entry or the file).
class ConfigError : public Error {
 public:
  using Error::Error;
};

}  // namespace surgnav
