// The rules of the frame tree (CONVENTIONS.md section 2), written once for the scene validation, the frame graph
// and the write path: every frame has at most one parent and no chain of parents loops.
#pragma once

#include <functional>
#include <string>

namespace surgnav {

/// The current parent of a frame ("" for a root or a frame not in the tree).
using ParentOf = std::function<std::string(const std::string& frame)>;

/// Throws TreeStructureError naming both frames when the edge parent -> child
///   - connects a frame to itself ("... cannot be its own parent"),
///   - gives child a second parent: child already has a parent other than `parent` ("... a second parent (frame
///     'c' already has parent 'x')"); the same parent again is a replacement and allowed,
///   - or closes a loop: child is `parent` or one of its ancestors ("... closes a loop (p -> ... -> c -> p)").
void checkTreeEdge(const std::string& parent, const std::string& child, const ParentOf& parent_of);

}  // namespace surgnav
