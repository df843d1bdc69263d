// Static edges created at run time (registrations, calibrations, set_transform) and their persistence.
#include "surgnav/core/errors.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

std::string NavigationNode::storeStaticEdge(const std::string& parent, const std::string& child,
                                            const UncertainTransform& T, const std::optional<Vec6>& bounds,
                                            const CalibrationProvenance& provenance, bool store) {
  if (!graph_->hasFrame(parent)) {
    throw UnknownFrameError("unknown parent frame '" + parent + "' (the parent of a new edge must exist)");
  }
  // A new child frame is created (edgeKind() throws for unknown frames).
  const EdgeKind kind = graph_->hasFrame(child) ? graph_->edgeKind(child) : EdgeKind::None;
  if (kind == EdgeKind::Tracked) {
    throw TreeStructureError("'" + child + "' is a tracked body: its edge belongs to the tracker and cannot be set");
  }
  if (kind == EdgeKind::Static) {
    // Replacing keeps the parent: moving an existing frame under another parent is a second parent.
    for (const StaticEdgeInfo& e : graph_->staticEdges()) {
      if (e.child == child && e.parent != parent) {
        throw TreeStructureError("edge '" + parent + "' -> '" + child + "' would give '" + child +
                                 "' a second parent (it already has '" + e.parent + "')");
      }
    }
  }
  StaticProvenance graph_provenance;
  graph_provenance.time = ros::Time::now().toSec();
  graph_provenance.method = provenance.method;
  graph_provenance.sample_count = static_cast<int>(provenance.samples);
  graph_provenance.residual = provenance.residual;
  // Bounds are kept in the edge's error sources; the graph re-derives them from the message covariance when
  // none are given, so pass both.
  const Mat6 cov = T.messageCovariance();
  if (kind == EdgeKind::Static) {
    graph_->replaceStatic(parent, child, T.rotation(), T.translation(), cov, bounds, graph_provenance);
  } else {
    graph_->addStatic(parent, child, T.rotation(), T.translation(), cov, bounds, graph_provenance);
  }
  publishStaticTransforms();
  std::string note = "edge '" + parent + "' -> '" + child + "' " + (kind == EdgeKind::Static ? "replaced" : "created");
  if (!store) return note;
  CalibrationEntry entry;
  entry.parent = parent;
  entry.child = child;
  entry.rotation = T.rotation();
  entry.translation = T.translation();
  entry.covariance = cov;
  entry.bounds = bounds;
  entry.provenance = provenance;
  {
    std::lock_guard<std::mutex> lock(calibration_mutex_);
    calibration_data_.upsert(entry);
  }
  return note + "; " + saveCalibration();
}

std::string NavigationNode::saveCalibration() {
  if (calibration_path_.empty()) throw ConfigError("no calibration file configured: nothing can be persisted");
  std::lock_guard<std::mutex> lock(calibration_mutex_);
  const CalibrationSaveResult r = saveCalibrationFile(calibration_path_, calibration_data_);
  std::string note = "saved " + std::to_string(calibration_data_.entries.size()) + " calibration(s) to '" +
                     calibration_path_ + "'";
  if (r.previous_corrupt) note += " (the previous file was corrupt and was moved to '" + r.corrupt_path + "')";
  ROS_INFO_STREAM("surgnav: " << note);
  return note;
}

}  // namespace surgnav
