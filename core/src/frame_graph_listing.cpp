// Read-only listings of the frame graph: frames with their status, static and tracked edges, a frame's kind and
// parent, a body's buffered samples (frame_graph.h).
#include <mutex>
#include <string>
#include <vector>

#include "frame_graph_frame.h"
#include "surgnav/core/errors.h"

namespace surgnav {

std::vector<FrameInfo> FrameGraph::listFrames() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const Stamp now_stamp = now();
  std::vector<FrameInfo> list;
  list.reserve(frames_.size());
  for (const auto& f : frames_) {
    FrameInfo info;
    info.name = f->name;
    info.kind = f->kind;
    if (f->parent != kNoFrame) info.parent = frames_[f->parent]->name;
    if (f->kind == EdgeKind::Static || f->kind == EdgeKind::Placeholder) {
      info.provenance = f->description.provenance;
      if (f->kind == EdgeKind::Placeholder) info.status = LookupStatus::Uncalibrated;
    } else if (f->kind == EdgeKind::Tracked || f->kind == EdgeKind::Joint) {
      BufferFailure bf;
      const BufferStatus st = f->kind == EdgeKind::Tracked ? f->tracked->state(now_stamp, bf)
                                                           : f->joint->jointState(f->joint_index, now_stamp, bf);
      info.status = toLookupStatus(st);
      if (f->buffered() && f->newestStamp(info.newest_stamp)) info.age = now_stamp - info.newest_stamp;
      if (f->kind == EdgeKind::Tracked) info.sample_count = f->tracked->buffer().counters().count;
    }
    list.push_back(std::move(info));
  }
  return list;
}

std::vector<StaticEdge> FrameGraph::staticEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<StaticEdge> edges;
  for (const auto& f : frames_) {
    if (f->kind == EdgeKind::Static || f->kind == EdgeKind::Placeholder) edges.push_back(f->description);
  }
  return edges;
}

std::vector<TrackedEdgeInfo> FrameGraph::trackedEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<TrackedEdgeInfo> edges;
  for (const auto& f : frames_) {
    if (f->kind != EdgeKind::Tracked) continue;
    TrackedEdgeInfo info;
    info.parent = frames_[f->parent]->name;
    info.child = f->name;
    info.config = f->tracked->config();
    TrackedSample newest;
    if (f->tracked->buffer().newest(newest)) info.newest = newest;
    const auto counters = f->tracked->buffer().counters();
    info.sample_count = counters.count;
    info.repeated_stamps = counters.repeated_stamps;
    info.dropped_out_of_order = counters.dropped_out_of_order;
    info.rejected_future = f->rejected_future.load(std::memory_order_relaxed);
    edges.push_back(std::move(info));
  }
  return edges;
}

EdgeKind FrameGraph::edgeKind(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->kind;
}

std::string FrameGraph::parentOf(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->parent == kNoFrame ? std::string() : frames_[frames_[id]->parent]->name;
}

std::vector<TrackedSample> FrameGraph::trackedSamples(const std::string& body) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(body);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + body + "'");
  if (frames_[id]->kind != EdgeKind::Tracked) {
    throw TreeStructureError("frame '" + body + "' has no tracked edge");
  }
  return frames_[id]->tracked->buffer().samples();
}

}  // namespace surgnav
