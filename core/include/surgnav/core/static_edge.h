// One static edge of the frame tree and where it came from: the single description shared by the scene file,
// the calibration file, the frame graph's listing and the write path (calibration_store.h).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Where an edge came from.
struct Provenance {
  std::string date;       ///< ISO 8601 UTC of the measurement, e.g. "2024-05-01T12:00:00Z" ("" = unknown)
  std::string method;     ///< config, pivot, paired_point, set_transform, capture_relation, manual, ...
  int64_t samples = 0;    ///< poses / fiducials / samples used (>= 0)
  double residual = 0.0;  ///< RMS fit residual (m, >= 0; pivot RMS distance, FRE, ...)
  std::string note;       ///< free text (optional)
};

/// The pixel geometry of an ultrasound image frame (the child of a static edge; CONVENTIONS.md section 9): pixel
/// (u, v) is the point (sx u, sy v, 0) of the image frame (origin at pixel (0, 0), x along columns, y along rows,
/// z out of plane).
struct ImageSpec {
  Eigen::Vector2d pixel_spacing = Eigen::Vector2d::Ones();        ///< (sx, sy), m/pixel, > 0
  Eigen::Vector2d pixel_spacing_sigma = Eigen::Vector2d::Zero();  ///< standard deviations of sx, sy (m/pixel)
  double elevation_sigma = 0.0;  ///< out-of-plane (beam thickness) standard deviation (m)
  /// The point of pixel (u, v) in the image frame (m).
  Vec3 point(double u, double v) const { return Vec3(pixel_spacing.x() * u, pixel_spacing.y() * v, 0.0); }
  /// Its covariance from the spacing and the beam thickness (image frame, m^2): diag(u^2 sx_sigma^2,
  /// v^2 sy_sigma^2, elevation_sigma^2).
  Mat3 pointCovariance(double u, double v) const;
};
/// Throws InvalidInputError naming the field unless the spacing is finite and > 0 and the sigmas finite and >= 0.
void checkImageSpec(const ImageSpec& image, const std::string& what);

/// T_parent_child with its error model: the transform with its covariance and worst-case error sources
/// (uncertain_transform.h), the explicit per-component bounds it was given (m, rad; message convention, section 4;
/// none = bound_sigmas * sigma), and where it came from. covariance() is the message-convention covariance
/// ([dt; dtheta] in the PARENT frame, row-major ROS order; m^2, m rad, rad^2) exactly as given, so that the
/// calibration file round-trips it bit for bit (converting to the internal form and back would not).
struct StaticEdge {
  std::string parent;
  std::string child;
  std::optional<Vec6> bounds;    ///< explicit worst-case bounds as given (persisted with the edge)
  /// Stands in until a calibration or registration replaces it (an identity CT registration, say): kept in the
  /// tree for its structure, never used in a chain (lookups through it are UNCALIBRATED).
  bool placeholder = false;
  Provenance provenance;
  /// The child is an ultrasound image frame: its pixel geometry (pixels are a query unit on it).
  std::optional<ImageSpec> image;

  StaticEdge() = default;
  /// The edge with T as given (its covariance and error sources are used as they are).
  StaticEdge(std::string parent, std::string child, UncertainTransform T, Provenance provenance = {});
  /// A measured edge from its message-convention covariance and optional bounds, validated (InvalidInputError
  /// names the edge and the field: rotation, translation, covariance, bounds).
  static StaticEdge measured(std::string parent, std::string child, const Mat3& R, const Vec3& t,
                             const Mat6& covariance = Mat6::Zero(),
                             const std::optional<Vec6>& bounds = std::nullopt,
                             double bound_sigmas = kDefaultBoundSigmas, Provenance provenance = {});

  /// T_parent_child with its error model, as chains use it.
  const UncertainTransform& transform() const { return T_; }
  const Mat3& rotation() const { return T_.rotation(); }
  const Vec3& translation() const { return T_.translation(); }
  /// Message convention (CONVENTIONS.md section 3), as given.
  const Mat6& covariance() const { return covariance_; }
  /// "'parent' -> 'child'" for messages.
  std::string name() const { return "'" + parent + "' -> '" + child + "'"; }

 private:
  UncertainTransform T_;
  Mat6 covariance_ = Mat6::Zero();
};

/// The edge as the calibration file holds it and a restart loads it: T rebuilt from its rotation, translation,
/// message-convention covariance and explicit bounds with `bound_sigmas`, so that a live write and a restart give
/// the same chains (a registration's transform carries sources of its own that a file does not keep).
StaticEdge normalized(const StaticEdge& edge, double bound_sigmas);

}  // namespace surgnav
