#include "surgnav/core/static_edge.h"

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

namespace surgnav {

StaticEdge makeStaticEdge(const std::string& parent, const std::string& child, const UncertainTransform& T,
                          const Provenance& provenance) {
  StaticEdge e;
  e.parent = parent;
  e.child = child;
  e.rotation = T.rotation();
  e.translation = T.translation();
  e.covariance = T.messageCovariance();
  e.provenance = provenance;
  return e;
}

void checkStaticEdgeValues(const StaticEdge& e) {
  checkRotation(e.rotation, "rotation");
  checkFinite(e.translation, "translation");
  checkCovariance(e.covariance, "covariance");
  if (e.bounds) {
    checkFinite(*e.bounds, "bounds");
    if ((e.bounds->array() < 0.0).any()) throw InvalidInputError("bounds must be >= 0");
  }
}

}  // namespace surgnav
