#include "surgnav/core/consistency_check.h"

#include <algorithm>
#include <sstream>

namespace surgnav {

ConsistencyMonitor::ConsistencyMonitor(const std::vector<ConsistencyCheckConfig>& checks)
    : expected_(checks.size()) {
  for (const ConsistencyCheckConfig& c : checks) {
    CheckState s;
    s.config = c;
    s.discrepancy.threshold = chi2inv(c.confidence, kDiscrepancyDof);
    s.discrepancy.confidence = c.confidence;
    states_.push_back(std::move(s));
  }
}

std::size_t ConsistencyMonitor::find(const std::string& name) const {
  for (std::size_t i = 0; i < states_.size(); ++i)
    if (states_[i].config.name == name) return i;
  return states_.size();
}

void ConsistencyMonitor::setExpected(const std::string& name, const StaticEdge& r) {
  const std::size_t i = find(name);
  if (i == states_.size()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  expected_[i] = r.transform();
}

bool ConsistencyMonitor::dependsOn(std::size_t i, FrameId frame) const {
  const std::vector<FrameId>& p = states_[i].path;
  return p.empty() || std::find(p.begin(), p.end(), frame) != p.end();
}

bool ConsistencyMonitor::evaluate(std::size_t i, const FrameGraph& graph) {
  CheckState& s = states_[i];
  const bool was = s.consistent;
  std::optional<UncertainTransform> expected;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    expected = expected_[i];
  }
  s.captured = expected.has_value();
  graph.tryLookup(s.config.frame_a, s.config.frame_b, 0.0, Vec3::Zero(), s.config.confidence, scratch_);
  s.stamp = scratch_.stamp;
  if (scratch_.ok()) s.path = scratch_.path;
  if (!s.captured) {
    s.valid = false;
    s.consistent = true;
    s.status = "NOT_CAPTURED";
    s.message = "no relation captured yet (call capture_relation with name '" + s.config.name + "')";
  } else if (!scratch_.ok()) {
    s.valid = false;
    s.consistent = true;  // cannot be judged now: the guarded chains report their own state
    s.status = toString(scratch_.status);
    s.message = scratch_.message;
  } else {
    s.discrepancy = transformDiscrepancy(scratch_.T_target_source, *expected, s.config.confidence);
    s.valid = true;
    s.consistent = s.discrepancy.consistent;
    s.status = s.consistent ? "OK" : "INCONSISTENT";
    if (s.consistent) {
      s.message.clear();
    } else {
      std::ostringstream m;
      m.precision(4);
      m << "consistency check '" << s.config.name << "' (" << s.config.frame_b << " in " << s.config.frame_a
        << ") fails: d2 = " << s.discrepancy.d2 << " > " << s.discrepancy.threshold << " (confidence "
        << s.config.confidence << "); the relation moved by " << s.discrepancy.translation_error * 1e3 << " mm and "
        << s.discrepancy.rotation_error * 180.0 / M_PI << " deg since it was captured";
      s.message = m.str();
    }
  }
  return s.consistent != was;
}

const CheckState* ConsistencyMonitor::failingGuard(const std::string& watch) const {
  for (const CheckState& s : states_) {
    if (s.consistent) continue;
    if (std::find(s.config.guards.begin(), s.config.guards.end(), watch) != s.config.guards.end()) return &s;
  }
  return nullptr;
}

}  // namespace surgnav
