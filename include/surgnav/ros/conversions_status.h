// Conversions of listings and diagnostics: FrameStatus, Consistency, DiagnosticStatus (conversions.h has the rules).
#pragma once

#include <string>

#include <diagnostic_msgs/DiagnosticStatus.h>

#include "surgnav/Consistency.h"
#include "surgnav/FrameStatus.h"
#include "surgnav/ImageGeometry.h"
#include "surgnav/core/calibration_store.h"
#include "surgnav/core/consistency_check.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/session_requests.h"
#include "surgnav/core/tracked_body.h"

namespace surgnav::ros_conv {

// ----- listings and diagnostics -----
/// One ~list_frames row: the graph's FrameInfo, the body's topic ("" for untracked frames) and the write path's
/// record of a static edge.
surgnav::FrameStatus toFrameStatus(const FrameInfo& frame, const std::string& topic, const EdgeRecord& record);
/// The /diagnostics status of one tracked body.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const BodyHealth& health);
/// ~consistency: one check's last evaluation.
surgnav::Consistency toConsistency(const CheckState& state);
/// The /diagnostics status of one consistency check.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const CheckState& state);
/// The /diagnostics status of one kinematic chain.
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const ChainHealth& health);
/// A key/value pair for a DiagnosticStatus.
diagnostic_msgs::KeyValue keyValue(const std::string& key, const std::string& value);

/// The pixel geometry of an image edge (edge.image must be set), stamped.
surgnav::ImageGeometry toImageGeometry(const StaticEdge& edge, const ros::Time& stamp);

/// The /diagnostics status of the write path (the calibration file, the lock, skipped entries).
diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const CalibrationHealth& health);

}  // namespace surgnav::ros_conv
