// The frame graph's per-frame record (internal to core/src/frame_graph*.cpp).
#pragma once

#include <atomic>
#include <memory>
#include <sstream>
#include <string>

#include "surgnav/core/frame_graph.h"

namespace surgnav {

struct FrameGraph::Frame {
  std::string name;
  FrameId parent = kNoFrame;
  EdgeKind kind = EdgeKind::None;
  // Static or placeholder edge parent -> this frame: the transform used in chains and its description.
  UncertainTransform T_static;
  StaticEdge description;
  // Tracked edge parent -> this frame (kept across reconfiguration; reset when the edge is removed).
  std::unique_ptr<TrackedPoseBuffer> tracked;
  std::atomic<std::uint64_t> rejected_future{0};
  // Joint edge parent -> this frame.
  std::shared_ptr<JointEdgeSource> joint;
  std::size_t joint_index = 0;

  bool buffered() const {
    return kind == EdgeKind::Tracked || (kind == EdgeKind::Joint && joint->timeDependent(joint_index));
  }
  bool newestStamp(Stamp& out) const {
    return kind == EdgeKind::Tracked ? tracked->buffer().newestStamp(out) : joint->newestStamp(out);
  }
};

/// A stamp or duration for a message (15 significant digits: microseconds at Unix times).
inline std::string fmtTime(double t) {
  std::ostringstream s;
  s.precision(15);
  s << t;
  return s.str();
}

/// The lookup status of a buffer evaluation.
inline LookupStatus toLookupStatus(BufferStatus s) {
  switch (s) {
    case BufferStatus::Ok: return LookupStatus::Ok;
    case BufferStatus::NoData: return LookupStatus::NoData;
    case BufferStatus::Missing: return LookupStatus::Missing;
    case BufferStatus::Stale: return LookupStatus::Stale;
    case BufferStatus::Extrapolation: return LookupStatus::Extrapolation;
    case BufferStatus::Gap: return LookupStatus::Gap;
  }
  return LookupStatus::InvalidArgument;
}

}  // namespace surgnav
