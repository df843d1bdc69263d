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
    info.kind = f->kind();
    if (f->parent != kNoFrame) info.parent = frames_[f->parent]->name;
    if (info.kind == EdgeKind::Static || info.kind == EdgeKind::Placeholder) {
      info.provenance = f->staticEdge().provenance;
      if (info.kind == EdgeKind::Placeholder) info.status = LookupStatus::Uncalibrated;
    } else if (f->edge) {
      BufferFailure bf;
      info.status = toLookupStatus(f->edge->state(now_stamp, bf));
      if (f->buffered() && f->edge->newestStamp(info.newest_stamp)) info.age = now_stamp - info.newest_stamp;
      if (f->tracked) info.sample_count = f->edge->sampleCount();
    }
    list.push_back(std::move(info));
  }
  return list;
}

std::vector<StaticEdge> FrameGraph::staticEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<StaticEdge> edges;
  for (const auto& f : frames_) {
    if (f->kind() == EdgeKind::Static || f->kind() == EdgeKind::Placeholder) edges.push_back(f->staticEdge());
  }
  return edges;
}

std::vector<TrackedEdgeInfo> FrameGraph::trackedEdges() const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  std::vector<TrackedEdgeInfo> edges;
  for (const auto& f : frames_) {
    if (!f->tracked) continue;
    const TrackedPoseBuffer& b = f->tracked->buffer();
    TrackedEdgeInfo info;
    info.parent = frames_[f->parent]->name;
    info.child = f->name;
    info.config = b.config();
    TrackedSample newest;
    if (b.buffer().newest(newest)) info.newest = newest;
    const auto counters = b.buffer().counters();
    info.sample_count = counters.count;
    info.repeated_stamps = counters.repeated_stamps;
    info.dropped_out_of_order = counters.dropped_out_of_order;
    info.rejected_future = f->tracked->rejected_future.load(std::memory_order_relaxed);
    edges.push_back(std::move(info));
  }
  return edges;
}

EdgeKind FrameGraph::edgeKind(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->kind();
}

std::string FrameGraph::parentOf(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + frame + "'");
  return frames_[id]->parent == kNoFrame ? std::string() : frames_[frames_[id]->parent]->name;
}

std::optional<ImageSpec> FrameGraph::imageSpec(const std::string& frame) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(frame);
  if (id == kNoFrame) return std::nullopt;
  const EdgeKind kind = frames_[id]->kind();
  if (kind != EdgeKind::Static && kind != EdgeKind::Placeholder) return std::nullopt;
  return frames_[id]->staticEdge().image;
}

std::vector<TrackedSample> FrameGraph::trackedSamples(const std::string& body) const {
  std::shared_lock<std::shared_mutex> lock(topology_mutex_);
  const FrameId id = findFrameLocked(body);
  if (id == kNoFrame) throw UnknownFrameError("unknown frame '" + body + "'");
  if (!frames_[id]->tracked) throw TreeStructureError("frame '" + body + "' has no tracked edge");
  return frames_[id]->tracked->buffer().buffer().samples();
}

}  // namespace surgnav
