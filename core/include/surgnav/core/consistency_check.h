// Consistency checks between redundant paths, live (doc/conventions.md section 8): the relation T_a_b of two
// frames reached by independent chains (a second patient reference, a marker on the table, a checkpoint on the
// robot) is captured once (~capture_relation, persisted with its covariance) and then tested on every update with
// the 6-D Mahalanobis distance of consistency.h: d2 = z^T C^+ z, C = C_live + C_expected, consistent while
// d2 <= chi2inv(confidence, 6).
//
// Correlation assumption: the live relation and the captured one are treated as independent (C = C_live +
// C_expected). Tracked edges meet this: the expectation is averaged over a window of samples, the live relation
// is a later sample with its own tracker noise. Edges the two share unchanged (a static edge on both paths, e.g.
// a registration between frame_a and frame_b) are then counted twice, so the test is less sensitive to errors of
// those shared edges than it could be (more conservative, never a false alarm from them) and their own changes
// are not what it detects: a check is meant for relations whose paths share no static edge. Two bodies seen by
// the same camera share the camera (a common-mode error of the tracker that moves both alike): it cancels in
// T_a_b to first order, which the model does not credit (again conservative).
//
// Threading: setExpected() from a service thread, evaluate() from the tracker thread (a mutex guards the
// expectations); the states are read by the evaluating thread.
#pragma once

#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "surgnav/core/consistency.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/scene_config.h"

namespace surgnav {

/// The last evaluation of one check.
struct CheckState {
  ConsistencyCheckConfig config;
  bool captured = false;           ///< an expected relation exists
  bool valid = false;              ///< the live relation could be evaluated
  bool consistent = true;          ///< valid and d2 <= threshold (an unarmed or unevaluable check does not fail)
  std::string status = "NOT_CAPTURED";  ///< OK, INCONSISTENT, NOT_CAPTURED, or the live lookup's status
  std::string message;
  TransformDiscrepancy discrepancy;
  Stamp stamp;
  std::vector<FrameId> path;       ///< the live relation's chain (for "is this update on it")
};

class ConsistencyMonitor {
 public:
  explicit ConsistencyMonitor(const std::vector<ConsistencyCheckConfig>& checks);

  std::size_t size() const { return states_.size(); }
  const CheckState& state(std::size_t i) const { return states_[i]; }
  /// The index of the check called `name` (size() when none).
  std::size_t find(const std::string& name) const;

  /// The captured T_a_b of a check (parent = frame_a, child = frame_b; message-convention covariance).
  void setExpected(const std::string& name, const StaticEdge& relation);

  /// Evaluates check i at the latest common time; returns true when its `consistent` flag changed.
  bool evaluate(std::size_t i, const FrameGraph& graph);
  /// Whether an update of `frame` can change check i (its chain holds it, or it has not been walked yet).
  bool dependsOn(std::size_t i, FrameId frame) const;

  /// The first failing check that guards `watch`, or nullptr.
  const CheckState* failingGuard(const std::string& watch) const;

 private:
  std::vector<CheckState> states_;
  mutable std::mutex mutex_;  // guards expected_
  std::vector<std::optional<UncertainTransform>> expected_;
  LookupResult scratch_;
};

}  // namespace surgnav
