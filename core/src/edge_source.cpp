#include "surgnav/core/edge_source.h"

#include <limits>

namespace surgnav {

const char* toString(EdgeKind kind) {
  switch (kind) {
    case EdgeKind::None: return "none";
    case EdgeKind::Static: return "static";
    case EdgeKind::Placeholder: return "placeholder";
    case EdgeKind::Tracked: return "tracked";
    case EdgeKind::Joint: return "joint";
  }
  return "?";
}

double EdgeSource::maxRotationWarning() const { return std::numeric_limits<double>::infinity(); }

}  // namespace surgnav
