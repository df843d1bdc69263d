// Tracker input rules for one tracked body (doc/conventions.md sections 5, 6 and 8), ROS-free: what the node
// does with a driver's message before the frame graph sees it, and the body's health counters.
//
// In order, for one message (TrackerMessage, in the driver's units):
//   frame_id    must be the configured frame_id; an empty or slash-prefixed one ("" or "/tracker", as older
//               drivers and polaris-style drivers send) is taken as it and counted (frame_id_substituted);
//               anything else is REJECTED (frame_id).
//   stamp 0     the cisst/CRTK bridges' "tool not visible": the body is LOST (MISSING) from the receive time.
//   NaN / Inf   in the pose: LOST at the message stamp (polaris-style drivers, most bridges).
//   quaternion  norm off 1 by more than 1e-2 (or zero): REJECTED (quaternion).
//   position    farther than max_distance from the tracker (after unit_scale): REJECTED (distance), with a message
//               that names millimetres, the usual cause.
//   covariance  (error model `message`) non-finite, all zero or the ROS "unknown" marker (-1 first): REJECTED
//               (covariance); not symmetric PSD: REJECTED (covariance) by the graph.
//   the graph   a stamp older than the body's newest sample: REJECTED (out_of_order); more than future_tolerance
//               ahead of the clock: REJECTED (future).
// Accepted samples carry the error model's covariance: fixed (the edge's default), message (scaled to metres), or
// markers (body_error_model.h, fitted as the scene's `fit` says; with fit_error_topic the FLE is
// max(fle_rms, sqrt(N/(N-2)) * fit_error), N markers).
//
// Counters are atomics (any thread); the last rejection text is kept under a small mutex and formatted only
// when a message is refused, so the happy path neither allocates nor formats.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/types.h"

namespace surgnav {

/// A driver's message, reduced to what the rules need (the driver's units; the ROS layer fills it).
struct TrackerMessage {
  const std::string* frame_id = nullptr;  ///< header.frame_id (not copied)
  Stamp stamp;                            ///< header stamp (graph time); exactly 0 = "not visible"
  Stamp receive_time;                     ///< the node's clock at receipt
  Vec3 position = Vec3::Zero();           ///< driver units
  Eigen::Vector4d q_xyzw = Eigen::Vector4d(0, 0, 0, 1);
  const double* covariance = nullptr;     ///< 36 row-major values (PoseWithCovarianceStamped), driver units
};

enum class SampleOutcome {
  Accepted,
  Lost,                ///< stamp 0 or NaN: the edge is MISSING until a valid sample
  RejectedFrameId,
  RejectedQuaternion,
  RejectedDistance,
  RejectedCovariance,
  RejectedOutOfOrder,
  RejectedFuture,
  RejectedOther,
};
const char* toString(SampleOutcome outcome);

/// A snapshot of one body's health (for /diagnostics).
struct BodyHealth {
  std::string frame, topic;
  LookupStatus status = LookupStatus::NoData;  ///< the edge's own state (filled by the caller from listFrames)
  double age = -1.0;                           ///< s since the newest sample (-1: none)
  double rate = 0.0;                           ///< Hz over the recent accepted stamps
  std::uint64_t received = 0, accepted = 0, lost = 0, frame_id_substituted = 0;
  std::uint64_t rejected_frame_id = 0, rejected_quaternion = 0, rejected_distance = 0, rejected_covariance = 0,
                rejected_out_of_order = 0, rejected_future = 0, rejected_other = 0;
  double fit_error = -1.0;                     ///< latest marker-fit residual (m; -1: none)
  double fle_used = 0.0;                       ///< FLE behind the covariance (m; markers model)
  std::string last_rejection;
  std::string device;                          ///< its clock (scene `devices:`)
  /// Receive time minus corrected stamp of the recent accepted samples (s; -1: none): the latency the tracker's
  /// clock model leaves (transport plus an offset not calibrated yet).
  double latency_p50 = -1.0, latency_p99 = -1.0;
  double speed = 0.0;                          ///< m/s, the body's velocity estimate (motion.h; filled by the caller)
  double angular_speed = 0.0;                  ///< rad/s, likewise
};

class TrackedBody {
 public:
  /// The body's rules and error model (marker models are prepared once; throws DegenerateInputError for a bad
  /// layout, which a validated scene never has).
  explicit TrackedBody(const TrackedBodyConfig& config);

  const TrackedBodyConfig& config() const { return config_; }

  /// Applies the rules and inserts the sample (or the lost report) into the graph. On Accepted, `pose` (if given)
  /// receives T_tracker_body in metres. time_sigma (s): the sample's time uncertainty (its device's clock model),
  /// whose motion term its covariance gets (motion.h). The message's stamp is already graph time.
  SampleOutcome ingest(FrameGraph& graph, const TrackerMessage& message, RigidPose* pose = nullptr,
                       double time_sigma = 0.0);

  /// A message the ROS layer refused before the rules (a TransformStamped for another child_frame_id, a PoseArray
  /// without the body's index): counted as received and rejected with the reason.
  SampleOutcome refuse(SampleOutcome outcome, const std::string& reason);

  /// The driver's latest RMS marker-fit residual (m), from fit_error_topic. NaN/negative values are ignored.
  void setFitError(double rms);

  /// The covariance of a sample at pose R (message convention), as ingest() attaches it; none for the fixed model
  /// (the edge's default) and the message model (the message's own).
  std::optional<Mat6> modelCovariance(const Mat3& R_tracker_body) const;

  BodyHealth health() const;

 private:
  SampleOutcome reject(SampleOutcome outcome, std::atomic<std::uint64_t>& counter, const std::string& reason);
  double fleScale() const;  ///< (FLE used / configured FLE)^2 >= 1
  /// modelCovariance(R); `validated` is true when the result needs no check (a rotation of the validated,
  /// pose-independent model scaled by a finite factor is symmetric PSD), so the graph does not check it per sample.
  std::optional<Mat6> modelCovariance(const Mat3& R_tracker_body, bool& validated) const;
  /// The message model's covariance in metres, or none with `why` (no, non-finite, zero or "unknown" covariance).
  std::optional<Mat6> messageCovariance(const TrackerMessage& msg, std::string& why) const;

  TrackedBodyConfig config_;
  bool isotropic_ = true;
  BodyErrorModel marker_model_;  // markers model for an isotropic FLE (pose independent)
  bool marker_model_validated_ = false;  // marker_model_.covariance passed checkCovariance (once, at construction)
  double marker_model_max_abs_ = 0.0;    // its largest |entry|
  std::atomic<double> fit_error_{-1.0};
  std::atomic<std::uint64_t> received_{0}, accepted_{0}, lost_{0}, frame_id_substituted_{0}, rejected_frame_id_{0},
      rejected_quaternion_{0}, rejected_distance_{0}, rejected_covariance_{0}, rejected_out_of_order_{0},
      rejected_future_{0}, rejected_other_{0};
  mutable std::mutex mutex_;  // guards the two fields below
  std::string last_rejection_;
  std::array<Stamp, 64> recent_{};  // ring of accepted stamps for the rate
  std::size_t recent_count_ = 0, recent_head_ = 0;
  std::array<float, 1024> latency_{};  // ring of receive - stamp of accepted samples (s)
  std::size_t latency_count_ = 0, latency_head_ = 0;
};

}  // namespace surgnav
