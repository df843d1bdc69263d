// The frame graph's per-frame record (internal to core/src/frame_graph*.cpp).
#pragma once

#include <memory>
#include <string>

#include "surgnav/core/format.h"
#include "surgnav/core/frame_graph.h"

namespace surgnav {

struct FrameGraph::Frame {
  std::string name;
  FrameId parent = kNoFrame;
  /// The edge parent -> this frame (none for a root).
  std::unique_ptr<EdgeSource> edge;
  /// The same edge when it is tracked (the tracker input inserts into it), else null.
  TrackedEdgeSource* tracked = nullptr;

  EdgeKind kind() const { return edge ? edge->kind() : EdgeKind::None; }
  bool buffered() const { return edge && edge->timeDependent(); }
  /// The static or placeholder edge (kind() Static or Placeholder only).
  const StaticEdge& staticEdge() const { return static_cast<const StaticEdgeSource&>(*edge).edge(); }
};

/// A stamp or duration for a message (15 significant digits).
inline std::string fmtTime(double t) { return fmt(t, 15); }
inline std::string fmtTime(Stamp t) { return toString(t); }

/// The lookup status of a buffer evaluation.
inline LookupStatus toLookupStatus(BufferStatus s) {
  switch (s) {
    case BufferStatus::Ok: return LookupStatus::Ok;
    case BufferStatus::NoData: return LookupStatus::NoData;
    case BufferStatus::Missing: return LookupStatus::Missing;
    case BufferStatus::Stale: return LookupStatus::Stale;
    case BufferStatus::Extrapolation: return LookupStatus::Extrapolation;
    case BufferStatus::Gap: return LookupStatus::Gap;
    case BufferStatus::OutOfLimits: return LookupStatus::OutOfLimits;
  }
  return LookupStatus::InvalidArgument;
}

}  // namespace surgnav
