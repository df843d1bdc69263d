// Message conversions of the listings and diagnostics: FrameStatus, Consistency and the DiagnosticStatus of a
// tracked body, a consistency check and a kinematic chain (declared in include/surgnav/ros/conversions_status.h).
#include <string>

#include "surgnav/ros/conversions_status.h"
#include "surgnav/ros/conversions_session.h"

#include "surgnav/core/format.h"
#include "conversions_detail.h"

namespace surgnav::ros_conv {


using detail::stampOrZero;

surgnav::FrameStatus toFrameStatus(const FrameInfo& f, const std::string& topic, const EdgeRecord& record) {
  surgnav::FrameStatus m;
  m.name = f.name;
  m.parent = f.parent;
  switch (f.kind) {
    case EdgeKind::Tracked: m.kind = m.KIND_TRACKED; break;
    case EdgeKind::Joint: m.kind = m.KIND_JOINT; break;
    case EdgeKind::Static:
    case EdgeKind::Placeholder: m.kind = m.KIND_STATIC; break;
    case EdgeKind::None: m.kind = m.KIND_ROOT; break;
  }
  m.topic = topic;
  const bool buffered = f.kind == EdgeKind::Tracked || f.kind == EdgeKind::Joint;
  if (buffered && f.newest_stamp > 0.0) m.stamp = stampOrZero(f.newest_stamp);
  m.age = buffered ? (f.newest_stamp > 0.0 ? f.age : -1.0) : 0.0;
  m.valid = f.valid();
  m.status = errorBoundStatus(f.status);
  m.persisted = record.persisted;
  if (f.kind == EdgeKind::Static || f.kind == EdgeKind::Placeholder) {
    const Provenance& p = f.provenance;
    m.source = p.method.empty() ? "scene" : (p.method == "config" ? "scene" : p.method + " " + p.date);
    if (f.kind == EdgeKind::Placeholder) m.source += " (placeholder)";
    if (record.stored && !record.persisted) {
      m.source += "; not persisted (the calibration file holds " + record.stored_provenance.method + " " +
                  record.stored_provenance.date + ", used after a restart)";
    }
  }
  return m;
}

diagnostic_msgs::KeyValue keyValue(const std::string& key, const std::string& value) {
  diagnostic_msgs::KeyValue k;
  k.key = key;
  k.value = value;
  return k;
}

diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const BodyHealth& h) {
  diagnostic_msgs::DiagnosticStatus status;
  status.name = "surgnav: " + h.frame;
  status.hardware_id = h.topic;
  const bool ok = h.status == LookupStatus::Ok;
  status.level = ok ? diagnostic_msgs::DiagnosticStatus::OK : diagnostic_msgs::DiagnosticStatus::WARN;
  status.message = ok ? "tracking" : std::string(toString(h.status));
  auto n = [](std::uint64_t v) { return std::to_string(v); };
  status.values.push_back(keyValue("status", toString(h.status)));
  status.values.push_back(keyValue("rate (Hz)", fmt(h.rate)));
  status.values.push_back(keyValue("age (s)", h.age >= 0.0 ? fmt(h.age) : "n/a"));
  status.values.push_back(keyValue("received", n(h.received)));
  status.values.push_back(keyValue("accepted", n(h.accepted)));
  status.values.push_back(keyValue("lost (stamp 0 or NaN)", n(h.lost)));
  status.values.push_back(keyValue("frame_id empty or '/'-prefixed, taken as the tracker", n(h.frame_id_substituted)));
  status.values.push_back(keyValue("rejected frame_id", n(h.rejected_frame_id)));
  status.values.push_back(keyValue("rejected quaternion", n(h.rejected_quaternion)));
  status.values.push_back(keyValue("rejected distance (max_distance)", n(h.rejected_distance)));
  status.values.push_back(keyValue("rejected covariance", n(h.rejected_covariance)));
  status.values.push_back(keyValue("rejected out of order", n(h.rejected_out_of_order)));
  status.values.push_back(keyValue("rejected future stamp", n(h.rejected_future)));
  status.values.push_back(keyValue("rejected other", n(h.rejected_other)));
  if (h.fit_error >= 0.0) status.values.push_back(keyValue("marker fit error (m)", fmt(h.fit_error)));
  if (h.fle_used > 0.0) status.values.push_back(keyValue("FLE used (m)", fmt(h.fle_used)));
  status.values.push_back(keyValue("last rejection", h.last_rejection));
  status.values.push_back(keyValue("device", h.device));
  status.values.push_back(keyValue("latency p50 (s)", h.latency_p50 >= 0.0 ? fmt(h.latency_p50) : "n/a"));
  status.values.push_back(keyValue("latency p99 (s)", h.latency_p99 >= 0.0 ? fmt(h.latency_p99) : "n/a"));
  status.values.push_back(keyValue("speed (m/s)", fmt(h.speed)));
  status.values.push_back(keyValue("angular speed (rad/s)", fmt(h.angular_speed)));
  return status;
}

surgnav::Consistency toConsistency(const CheckState& s) {
  surgnav::Consistency m;
  m.header.frame_id = s.config.frame_a;
  m.header.stamp = stampOrZero(s.stamp);
  m.name = s.config.name;
  m.frame_a = s.config.frame_a;
  m.frame_b = s.config.frame_b;
  m.confidence = s.config.confidence;
  m.threshold = s.discrepancy.threshold;
  m.valid = s.valid;
  m.consistent = s.valid && s.consistent;
  m.status = s.status;
  m.message = s.message;
  if (s.valid) {
    m.translation_error = s.discrepancy.translation_error;
    m.rotation_error = s.discrepancy.rotation_error;
    m.d2 = std::isfinite(s.discrepancy.d2) ? s.discrepancy.d2 : std::numeric_limits<double>::max();
  }
  return m;
}

diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const CheckState& s) {
  diagnostic_msgs::DiagnosticStatus status;
  status.name = "surgnav: consistency " + s.config.name;
  status.hardware_id = s.config.frame_a + " -> " + s.config.frame_b;
  status.level = !s.consistent ? diagnostic_msgs::DiagnosticStatus::ERROR
                 : s.valid     ? diagnostic_msgs::DiagnosticStatus::OK
                               : diagnostic_msgs::DiagnosticStatus::WARN;
  status.message = s.consistent ? (s.valid ? "consistent" : s.status) : s.message;
  status.values.push_back(keyValue("status", s.status));
  status.values.push_back(keyValue("d2", fmt(s.discrepancy.d2)));
  status.values.push_back(keyValue("threshold", fmt(s.discrepancy.threshold)));
  status.values.push_back(keyValue("translation error (m)", fmt(s.discrepancy.translation_error)));
  status.values.push_back(keyValue("rotation error (rad)", fmt(s.discrepancy.rotation_error)));
  std::string guards;
  for (const std::string& g : s.config.guards) guards += (guards.empty() ? "" : ", ") + g;
  status.values.push_back(keyValue("guards", guards));
  return status;
}

diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const ChainHealth& h) {
  diagnostic_msgs::DiagnosticStatus status;
  status.name = "surgnav: chain " + h.name;
  status.hardware_id = h.topic;
  const char* state = h.status == BufferStatus::Ok ? "OK" : h.status == BufferStatus::NoData ? "NO_DATA"
                      : h.status == BufferStatus::Missing ? "MISSING" : "STALE";
  const double age = h.age;
  const bool ok = h.status == BufferStatus::Ok;
  status.level = ok ? diagnostic_msgs::DiagnosticStatus::OK : diagnostic_msgs::DiagnosticStatus::WARN;
  status.message = ok ? "joint states arriving" : std::string(state);
  auto n = [](std::uint64_t v) { return std::to_string(v); };
  status.values.push_back(keyValue("status", state));
  status.values.push_back(keyValue("rate (Hz)", fmt(h.rate)));
  status.values.push_back(keyValue("age (s)", age >= 0.0 ? fmt(age) : "n/a"));
  status.values.push_back(keyValue("received", n(h.received)));
  status.values.push_back(keyValue("accepted", n(h.accepted)));
  status.values.push_back(keyValue("lost (joint absent or NaN)", n(h.lost)));
  status.values.push_back(keyValue("rejected", n(h.rejected)));
  status.values.push_back(keyValue("last problem", h.last_problem));
  return status;
}

surgnav::ImageGeometry toImageGeometry(const StaticEdge& edge, const ros::Time& stamp) {
  surgnav::ImageGeometry g;
  g.header.frame_id = edge.child;
  g.header.stamp = stamp;
  g.parent_frame = edge.parent;
  const ImageSpec& s = *edge.image;
  g.pixel_spacing = {s.pixel_spacing.x(), s.pixel_spacing.y()};
  g.pixel_spacing_sigma = {s.pixel_spacing_sigma.x(), s.pixel_spacing_sigma.y()};
  g.elevation_sigma = s.elevation_sigma;
  return g;
}

diagnostic_msgs::DiagnosticStatus toDiagnosticStatus(const CalibrationHealth& h) {
  diagnostic_msgs::DiagnosticStatus status;
  status.name = "surgnav: calibration";
  status.hardware_id = h.path.empty() ? "(none)" : h.path;
  status.level = h.error ? diagnostic_msgs::DiagnosticStatus::ERROR : diagnostic_msgs::DiagnosticStatus::OK;
  status.message = h.message;
  for (const auto& [key, value] : h.values) status.values.push_back(keyValue(key, value));
  return status;
}

}  // namespace surgnav::ros_conv
