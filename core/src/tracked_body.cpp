#include "surgnav/core/tracked_body.h"

#include <algorithm>
#include <cmath>
#include <vector>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

namespace {

/// Quaternion norm tolerance of tracker input: near-unit quaternions are normalised, others refused.
constexpr double kQuaternionTolerance = 1e-2;

}  // namespace

const char* toString(SampleOutcome outcome) {
  switch (outcome) {
    case SampleOutcome::Accepted: return "accepted";
    case SampleOutcome::Lost: return "lost";
    case SampleOutcome::RejectedFrameId: return "rejected frame_id";
    case SampleOutcome::RejectedQuaternion: return "rejected quaternion";
    case SampleOutcome::RejectedDistance: return "rejected distance";
    case SampleOutcome::RejectedCovariance: return "rejected covariance";
    case SampleOutcome::RejectedOutOfOrder: return "rejected out of order";
    case SampleOutcome::RejectedFuture: return "rejected future stamp";
    case SampleOutcome::RejectedOther: return "rejected other";
  }
  return "?";
}

TrackedBody::TrackedBody(const TrackedBodyConfig& config) : config_(config) {
  const BodyErrorModelConfig& m = config_.error_model;
  if (m.type == BodyErrorModelType::Markers) {
    isotropic_ = isIsotropicFle(m.marker_covariances);
    if (isotropic_) {
      marker_model_ = markerBodyErrorModel(m.markers, m.marker_covariances, Mat3::Identity(), m.fit);
      // Checked once here instead of once per sample (the graph checks a covariance it is not told is valid).
      try {
        checkCovariance(marker_model_.covariance, "marker model covariance");
        marker_model_validated_ = true;
        marker_model_max_abs_ = marker_model_.covariance.cwiseAbs().maxCoeff();
      } catch (const InvalidInputError&) {
        marker_model_validated_ = false;  // every sample is checked (and refused) by the graph, as before
      }
    }
  }
}

void TrackedBody::setFitError(double rms) {
  if (std::isfinite(rms) && rms >= 0.0) fit_error_.store(rms, std::memory_order_relaxed);
}

double TrackedBody::fleScale() const {
  const double fit = fit_error_.load(std::memory_order_relaxed);
  const BodyErrorModelConfig& m = config_.error_model;
  const double n = static_cast<double>(m.markers.size());
  if (!(fit > 0.0) || n <= 2.0 || !(m.fle_rms > 0.0)) return 1.0;
  // The fit residual underestimates the FLE by sqrt((N-2)/N) (FWM 1998, <FRE^2> = (1 - 2/N) FLE^2).
  const double fle = std::max(m.fle_rms, std::sqrt(n / (n - 2.0)) * fit);
  return (fle / m.fle_rms) * (fle / m.fle_rms);
}

std::optional<Mat6> TrackedBody::modelCovariance(const Mat3& R) const {
  bool validated = false;
  return modelCovariance(R, validated);
}

std::optional<Mat6> TrackedBody::modelCovariance(const Mat3& R, bool& validated) const {
  validated = false;
  const BodyErrorModelConfig& m = config_.error_model;
  if (m.type != BodyErrorModelType::Markers) return std::nullopt;
  // Both fits' covariances are linear in the marker covariances, so a larger FLE scales them.
  const double scale = fleScale();
  if (isotropic_) {
    // A rotation preserves symmetry and eigenvalues and a positive factor their signs: valid unless it overflows.
    validated = marker_model_validated_ && std::isfinite(scale) && scale * marker_model_max_abs_ < 1e300;
    return toMessageCovariance(R, scale * marker_model_.covariance);
  }
  return toMessageCovariance(R, scale * markerBodyErrorModel(m.markers, m.marker_covariances, R, m.fit).covariance);
}

SampleOutcome TrackedBody::reject(SampleOutcome outcome, std::atomic<std::uint64_t>& counter,
                                  const std::string& reason) {
  counter.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  last_rejection_ = reason;  // reported by /diagnostics; never logged per message
  return outcome;
}

std::optional<Mat6> TrackedBody::messageCovariance(const TrackerMessage& msg, std::string& why) const {
  if (!msg.covariance) {
    why = "the message carries no covariance";
    return std::nullopt;
  }
  Mat6 C;
  bool all_zero = true;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) {
      C(r, c) = msg.covariance[6 * r + c];
      all_zero = all_zero && C(r, c) == 0.0;
    }
  }
  if (!C.allFinite()) {
    why = "covariance has a non-finite entry";
    return std::nullopt;
  }
  if (all_zero || C(0, 0) == -1.0) {
    why = "covariance is " + std::string(all_zero ? "all zero" : "marked unknown (-1)") +
          ": the driver gives no uncertainty (use error_model fixed or markers)";
    return std::nullopt;
  }
  // Translation rows and columns carry the driver's length unit.
  Vec6 s;
  s << config_.unit_scale, config_.unit_scale, config_.unit_scale, 1.0, 1.0, 1.0;
  return Mat6(s.asDiagonal() * C * s.asDiagonal());
}

SampleOutcome TrackedBody::refuse(SampleOutcome outcome, const std::string& reason) {
  received_.fetch_add(1, std::memory_order_relaxed);
  switch (outcome) {
    case SampleOutcome::RejectedFrameId: return reject(outcome, rejected_frame_id_, reason);
    case SampleOutcome::RejectedQuaternion: return reject(outcome, rejected_quaternion_, reason);
    case SampleOutcome::RejectedDistance: return reject(outcome, rejected_distance_, reason);
    case SampleOutcome::RejectedCovariance: return reject(outcome, rejected_covariance_, reason);
    case SampleOutcome::RejectedOutOfOrder: return reject(outcome, rejected_out_of_order_, reason);
    case SampleOutcome::RejectedFuture: return reject(outcome, rejected_future_, reason);
    default: return reject(SampleOutcome::RejectedOther, rejected_other_, reason);
  }
}

SampleOutcome TrackedBody::ingest(FrameGraph& graph, const TrackerMessage& msg, RigidPose* pose, double time_sigma) {
  received_.fetch_add(1, std::memory_order_relaxed);
  const std::string& frame_id = msg.frame_id ? *msg.frame_id : std::string();
  if (frame_id != config_.frame_id) {
    if (frame_id.empty() || (frame_id.size() == config_.frame_id.size() + 1 && frame_id.front() == '/' &&
                             frame_id.compare(1, std::string::npos, config_.frame_id) == 0)) {
      frame_id_substituted_.fetch_add(1, std::memory_order_relaxed);
    } else {
      return reject(SampleOutcome::RejectedFrameId, rejected_frame_id_,
                    "frame_id '" + frame_id + "' (expected '" + config_.frame_id + "')");
    }
  }
  try {
    if (msg.stamp.isZero()) {
      // cisst/CRTK: stamp 0 = the tool is not visible. Lost from the receive time (the graph's clock if unknown).
      const Stamp at = msg.receive_time > Stamp() ? msg.receive_time : graph.now();
      lost_.fetch_add(1, std::memory_order_relaxed);
      graph.markMissing(config_.frame, at);
      return SampleOutcome::Lost;
    }
    if (!msg.position.allFinite() || !msg.q_xyzw.allFinite()) {
      lost_.fetch_add(1, std::memory_order_relaxed);
      graph.markMissing(config_.frame, msg.stamp);
      return SampleOutcome::Lost;
    }
    const double qn = msg.q_xyzw.norm();
    if (!(std::abs(qn - 1.0) <= kQuaternionTolerance)) {
      return reject(SampleOutcome::RejectedQuaternion, rejected_quaternion_,
                    "quaternion norm " + fmt(qn) + " differs from 1 by more than " + fmt(kQuaternionTolerance));
    }
    const Vec3 t = config_.unit_scale * msg.position;
    if (t.norm() > config_.max_distance) {
      return reject(SampleOutcome::RejectedDistance, rejected_distance_,
                    "position " + fmt(t.norm()) + " m from the tracker exceeds max_distance " +
                        fmt(config_.max_distance) + " m: is the driver publishing millimetres? (then set unit_scale: " +
                        "0.001)");
    }
    // The one check of the driver's quaternion on this path (the graph does not check it again).
    TrackedSample sample;
    sample.stamp = msg.stamp;
    sample.q = quaternionFromXyzw(msg.q_xyzw[0], msg.q_xyzw[1], msg.q_xyzw[2], msg.q_xyzw[3]).normalized();
    sample.pose = RigidPose{sample.q.toRotationMatrix(), t};
    const Mat3& R = sample.pose.R;
    std::optional<Mat6> cov;
    bool cov_validated = false;
    if (config_.error_model.type == BodyErrorModelType::Message) {
      std::string why;
      cov = messageCovariance(msg, why);
      if (!cov) return reject(SampleOutcome::RejectedCovariance, rejected_covariance_, why);
    } else {
      cov = modelCovariance(R, cov_validated);
    }
    InsertResult result;
    try {
      if (cov) sample.covariance = *cov;
      result = graph.addCheckedSample(config_.frame, sample, cov.has_value(), cov_validated, time_sigma);
    } catch (const InvalidInputError& e) {
      const std::string what = e.what();
      if (what.find("covariance") != std::string::npos) {
        return reject(SampleOutcome::RejectedCovariance, rejected_covariance_, what);
      }
      return reject(SampleOutcome::RejectedOther, rejected_other_, what);
    }
    if (result == InsertResult::DroppedOutOfOrder) {
      return reject(SampleOutcome::RejectedOutOfOrder, rejected_out_of_order_,
                    "stamp " + toString(msg.stamp) + " is older than the newest sample");
    }
    if (result == InsertResult::RejectedFuture) {
      return reject(SampleOutcome::RejectedFuture, rejected_future_,
                    "stamp " + toString(msg.stamp) + " s is " + fmt(msg.stamp - graph.now()) +
                        " s ahead of the clock (more than future_tolerance " +
                        fmt(graph.config().future_tolerance) + " s)");
    }
    accepted_.fetch_add(1, std::memory_order_relaxed);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      recent_[recent_head_] = msg.stamp;
      recent_head_ = (recent_head_ + 1) % recent_.size();
      if (recent_count_ < recent_.size()) ++recent_count_;
      if (msg.receive_time > Stamp()) {
        latency_[latency_head_] = static_cast<float>(msg.receive_time - msg.stamp);
        latency_head_ = (latency_head_ + 1) % latency_.size();
        if (latency_count_ < latency_.size()) ++latency_count_;
      }
    }
    if (pose) *pose = sample.pose;
    return SampleOutcome::Accepted;
  } catch (const std::exception& e) {
    return reject(SampleOutcome::RejectedOther, rejected_other_, std::string("unexpected: ") + e.what());
  }
}

BodyHealth TrackedBody::health() const {
  BodyHealth h;
  h.frame = config_.frame;
  h.topic = config_.topic;
  h.received = received_.load();
  h.accepted = accepted_.load();
  h.lost = lost_.load();
  h.frame_id_substituted = frame_id_substituted_.load();
  h.rejected_frame_id = rejected_frame_id_.load();
  h.rejected_quaternion = rejected_quaternion_.load();
  h.rejected_distance = rejected_distance_.load();
  h.rejected_covariance = rejected_covariance_.load();
  h.rejected_out_of_order = rejected_out_of_order_.load();
  h.rejected_future = rejected_future_.load();
  h.rejected_other = rejected_other_.load();
  h.fit_error = fit_error_.load();
  if (config_.error_model.type == BodyErrorModelType::Markers) h.fle_used = config_.error_model.fle_rms * std::sqrt(fleScale());
  std::lock_guard<std::mutex> lock(mutex_);
  h.last_rejection = last_rejection_;
  if (latency_count_ > 0) {
    std::vector<float> l(latency_.begin(), latency_.begin() + static_cast<std::ptrdiff_t>(latency_count_));
    auto at = [&](double q) {
      const auto k = static_cast<std::size_t>(q * static_cast<double>(l.size() - 1) + 0.5);
      std::nth_element(l.begin(), l.begin() + static_cast<std::ptrdiff_t>(k), l.end());
      return static_cast<double>(l[k]);
    };
    h.latency_p50 = at(0.5);
    h.latency_p99 = at(0.99);
  }
  if (recent_count_ >= 2) {
    const std::size_t newest = (recent_head_ + recent_.size() - 1) % recent_.size();
    const std::size_t oldest = (recent_head_ + recent_.size() - recent_count_) % recent_.size();
    const double span = recent_[newest] - recent_[oldest];
    if (span > 0.0) h.rate = static_cast<double>(recent_count_ - 1) / span;
  }
  return h;
}

}  // namespace surgnav
