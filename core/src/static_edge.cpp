#include "surgnav/core/static_edge.h"

#include <cmath>

#include "surgnav/core/errors.h"

namespace surgnav {

StaticEdge::StaticEdge(std::string parent_frame, std::string child_frame, UncertainTransform T_parent_child,
                       Provenance origin)
    : parent(std::move(parent_frame)),
      child(std::move(child_frame)),
      provenance(std::move(origin)),
      T_(std::move(T_parent_child)),
      covariance_(T_.messageCovariance()) {}

StaticEdge StaticEdge::measured(std::string parent, std::string child, const Mat3& R, const Vec3& t,
                                const Mat6& covariance, const std::optional<Vec6>& bounds, double bound_sigmas,
                                Provenance provenance) {
  StaticEdge e;
  e.parent = std::move(parent);
  e.child = std::move(child);
  try {
    e.T_ = UncertainTransform::fromMessage(R, t, covariance, bounds, bound_sigmas);
  } catch (const InvalidInputError& ex) {
    throw InvalidInputError("static edge " + e.name() + ": " + ex.what());
  }
  e.covariance_ = covariance;
  e.bounds = bounds;
  e.provenance = std::move(provenance);
  return e;
}

Mat3 ImageSpec::pointCovariance(double u, double v) const {
  const double su = u * pixel_spacing_sigma.x(), sv = v * pixel_spacing_sigma.y();
  return Vec3(su * su, sv * sv, elevation_sigma * elevation_sigma).asDiagonal();
}

void checkImageSpec(const ImageSpec& image, const std::string& what) {
  if (!(image.pixel_spacing.allFinite() && (image.pixel_spacing.array() > 0.0).all())) {
    throw InvalidInputError(what + ": pixel_spacing must be finite and > 0 m/pixel");
  }
  if (!(image.pixel_spacing_sigma.allFinite() && (image.pixel_spacing_sigma.array() >= 0.0).all())) {
    throw InvalidInputError(what + ": pixel_spacing_sigma must be finite and >= 0 m/pixel");
  }
  if (!(std::isfinite(image.elevation_sigma) && image.elevation_sigma >= 0.0)) {
    throw InvalidInputError(what + ": elevation_sigma must be finite and >= 0 m");
  }
}

StaticEdge normalized(const StaticEdge& edge, double bound_sigmas) {
  StaticEdge e = StaticEdge::measured(edge.parent, edge.child, edge.rotation(), edge.translation(), edge.covariance(),
                                      edge.bounds, bound_sigmas, edge.provenance);
  e.placeholder = edge.placeholder;
  e.image = edge.image;
  return e;
}

}  // namespace surgnav
