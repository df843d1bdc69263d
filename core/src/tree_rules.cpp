#include "surgnav/core/tree_rules.h"

#include "surgnav/core/errors.h"

namespace surgnav {

void checkTreeEdge(const std::string& parent, const std::string& child, const ParentOf& parent_of) {
  const std::string edge = "edge '" + parent + "' -> '" + child + "'";
  if (parent == child) throw TreeStructureError(edge + ": a frame cannot be its own parent");
  const std::string current = parent_of(child);
  if (!current.empty() && current != parent) {
    throw TreeStructureError(edge + " would give '" + child + "' a second parent (frame '" + child +
                             "' already has parent '" + current + "')");
  }
  std::string cycle = parent;
  // The walk is bounded: an existing loop (a broken caller) must not hang the check.
  int depth = 0;
  for (std::string a = parent_of(parent); !a.empty() && ++depth < 100000; a = parent_of(a)) {
    cycle += " -> " + a;
    if (a == child) throw TreeStructureError(edge + " closes a loop (" + cycle + " -> " + parent + ")");
  }
}

}  // namespace surgnav
