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

/// T_parent_child with its covariance in the public message convention (doc/conventions.md section 3:
/// [dt; dtheta] in the PARENT frame, row-major ROS order; m^2, m rad, rad^2) and optional worst-case bounds per
/// component of the same vector (m, rad; section 4).
struct StaticEdge {
  std::string parent;
  std::string child;
  Mat3 rotation = Mat3::Identity();  ///< R_parent_child
  Vec3 translation = Vec3::Zero();   ///< t_parent_child (m)
  Mat6 covariance = Mat6::Zero();
  std::optional<Vec6> bounds;
  /// Stands in until a calibration or registration replaces it (an identity CT registration, say): kept in the
  /// tree for its structure, never used in a chain (lookups through it are UNCALIBRATED).
  bool placeholder = false;
  Provenance provenance;

  /// "'parent' -> 'child'" for messages.
  std::string name() const { return "'" + parent + "' -> '" + child + "'"; }
};

/// The edge T_parent_child = T with its covariance in the message convention and no bounds.
StaticEdge makeStaticEdge(const std::string& parent, const std::string& child, const UncertainTransform& T,
                          const Provenance& provenance);

/// Throws InvalidInputError naming the field unless the rotation is proper, the translation finite, the
/// covariance symmetric PSD and the bounds (if any) finite and >= 0. Names are the caller's rule.
void checkStaticEdgeValues(const StaticEdge& e);

}  // namespace surgnav
