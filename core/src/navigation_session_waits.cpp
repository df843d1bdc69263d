// The navigation session's waits (navigation_session.h): collect_point, verify_point and capture_relation, each a
// still window of latest lookups through a Clock, at most kMaxLongCalls at once.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/navigation_session.h"
#include "session_checks.h"

namespace surgnav {


namespace {

/// Failures that waiting cannot cure: the wait ends at once.
bool fatal(LookupStatus s) {
  return s == LookupStatus::UnknownFrame || s == LookupStatus::NotConnected || s == LookupStatus::InvalidArgument ||
         s == LookupStatus::Uncalibrated;
}

}  // namespace

template <class OnSample, class OnBreak>
void NavigationSession::acquireWindow(const std::string& what, const std::string& target, const std::string& source,
                                      const Vec3& point, double confidence, double timeout, Clock& clock,
                                      OnSample&& on_sample, OnBreak&& on_break) {
  const Stamp start = clock.now();
  const double wall_start = clock.wallSeconds();
  Stamp last_stamp = -1.0;
  std::string last_problem = "no data";
  LookupResult r;
  while (true) {
    const double wall = clock.wallSeconds() - wall_start;
    const double elapsed = clock.now() - start;
    // Under sim time the clock can stop (a bag that ended): the wall clock bounds the wait as well.
    if (elapsed > timeout || wall > timeout + 2.0) {
      throw InvalidInputError(what + ": no still window within " + fmt(timeout) + " s for '" + source + "' in '" +
                              target + "' (last problem: " +
                              (wall > timeout + 2.0 && elapsed < timeout ? "the clock stopped advancing (no /clock?)"
                                                                         : last_problem) +
                              ")");
    }
    graph_->tryLookup(target, source, Stamp(), point, confidence, r);
    if (!r.ok()) {
      if (fatal(r.status)) throw InvalidInputError(what + ": " + r.message);
      last_problem = r.message;
      on_break();  // a gap in tracking breaks the still window
    } else if (r.stamp != last_stamp) {
      last_stamp = r.stamp;
      std::string problem;
      if (on_sample(r, problem)) return;
      if (!problem.empty()) last_problem = problem;
    }
    if (!clock.sleep(0.002)) throw InvalidInputError(what + ": shutting down");
  }
}

StillWindow::Average NavigationSession::collectStill(const std::string& what, const std::string& tip,
                                                     const std::string& reference, const Vec3& point, double duration,
                                                     double max_motion, double timeout, Clock& clock) {
  StillWindow window(duration, max_motion);
  acquireWindow(
      what, reference, tip, point, kDefaultConfidence, timeout, clock,
      [&](const LookupResult& r, std::string& problem) {
        if (window.add(r.stamp, r.point.point.position, r.point.point.covariance)) return true;
        problem = "moving (" + fmt(window.motionRms() * 1e3) + " mm RMS)";
        return false;
      },
      [&] { window.reset(); });
  return window.average();
}

CollectReply NavigationSession::collectPoint(const CollectRequest& req, Clock& clock) {
  LongCall slot(long_calls_, "collect_point");
  checkFrameName(req.tip_frame, "field 'tip_frame'");
  checkFrameName(req.reference_frame, "field 'reference_frame'");
  const double duration = session_checks::durationField(req.duration, 1.0, "duration");
  const double timeout =
      session_checks::durationField(req.timeout, std::min(3.0 * duration, kMaxDuration), "timeout");
  const double max_motion = req.max_motion == 0.0 ? 0.5e-3 : req.max_motion;
  if (!(std::isfinite(max_motion) && max_motion > 0.0)) {
    throw InvalidInputError("field 'max_motion' must be > 0 m, got " + fmt(req.max_motion));
  }
  if (timeout < duration) throw InvalidInputError("field 'timeout' must be >= duration");
  if (!req.point.allFinite()) throw InvalidInputError("field 'point' is not finite");
  CollectReply reply;
  reply.average =
      collectStill("collect_point", req.tip_frame, req.reference_frame, req.point, duration, max_motion, timeout, clock);
  const StillWindow::Average& a = reply.average;
  reply.rms = rmsError(a.covariance);
  std::ostringstream msg;
  msg << "collected '" << req.tip_frame << "' in '" << req.reference_frame << "' over " << a.samples << " samples ("
      << (a.last_stamp - a.first_stamp) << " s), motion " << a.motion_rms * 1e3 << " mm RMS, rms " << reply.rms * 1e3
      << " mm";
  reply.message = msg.str();
  return reply;
}

VerifyReply NavigationSession::verifyPoint(const VerifyRequest& req, Clock& clock) {
  LongCall slot(long_calls_, "verify_point");
  checkFrameName(req.tip_frame, "field 'tip_frame'");
  checkFrameName(req.image_frame, "field 'image_frame'");
  if (!req.landmark.allFinite()) throw InvalidInputError("field 'landmark' is not finite");
  VerifyReply reply;
  reply.confidence = req.confidence == 0.0 ? kDefaultConfidence : req.confidence;
  checkLandmarkRequest(req.landmark_rms, reply.confidence);  // before the collection, not after it
  const double duration = session_checks::durationField(req.duration, 1.0, "duration");
  // Refused at once while the chain is not valid: a verification needs a chain the surgeon could use.
  const LookupResult now = graph_->tryLookup(req.image_frame, req.tip_frame);
  if (!now.ok()) {
    throw InvalidInputError("verify_point refused: the chain '" + req.image_frame + "' <- '" + req.tip_frame + "' is " +
                            toString(now.status) + ": " + now.message);
  }
  // Still = no motion beyond the tracker's own jitter at the tip.
  const double max_motion = std::max(kVerifyMinMotion, kVerifyMotionFactor * now.point.position.rms);
  reply.average = collectStill("verify_point", req.tip_frame, req.image_frame, Vec3::Zero(), duration, max_motion,
                               std::min(3.0 * duration, kMaxDuration), clock);
  const StillWindow::Average& a = reply.average;
  reply.verification = verifyLandmark(a.mean, a.covariance, req.landmark, req.landmark_rms, reply.confidence);
  const LandmarkVerification& v = reply.verification;
  std::ostringstream msg;
  msg << "landmark in '" << req.image_frame << "': distance " << v.distance * 1e3 << " mm, predicted RMS "
      << v.predicted_rms * 1e3 << " mm, " << reply.confidence * 100 << " % bound " << v.bound * 1e3 << " mm: "
      << (v.consistent ? "consistent" : "NOT consistent (check the registration, the tip calibration, the reference)");
  reply.message = msg.str();
  if (!v.consistent) listener_.log(LogLevel::Warn, "verify_point: " + reply.message);
  return reply;
}

CaptureReply NavigationSession::captureRelation(const CaptureRequest& req, const std::string& caller, Clock& clock) {
  LongCall slot(long_calls_, "capture_relation");
  const std::size_t index = monitor_->find(req.name);
  if (index == monitor_->size()) throw InvalidInputError("no consistency check named '" + req.name + "' in the scene");
  const ConsistencyCheckConfig& check = monitor_->state(index).config;
  const double duration = session_checks::durationField(req.duration, 2.0, "duration");
  // The relation over a window of new stamps; a gap restarts it (the relation must be seen still and whole).
  std::vector<UncertainTransform> samples;
  Stamp first;
  acquireWindow(
      "capture_relation '" + req.name + "'", check.frame_a, check.frame_b, Vec3::Zero(), check.confidence,
      std::min(3.0 * duration, kMaxDuration), clock,
      [&](const LookupResult& r, std::string&) {
        if (samples.empty()) first = r.stamp;
        samples.push_back(r.T_target_source);
        return samples.size() >= 3 && r.stamp - first >= duration;
      },
      [&] { samples.clear(); });
  CaptureReply reply;
  reply.average = averageTransforms(samples);
  const TransformAverage& a = reply.average;
  if (a.translation_spread > kCaptureMaxTranslationSpread || a.rotation_spread > kCaptureMaxRotationSpread) {
    throw InvalidInputError("capture_relation '" + req.name + "': the relation moved during the window (" +
                            fmt(a.translation_spread * 1e3) + " mm, " + fmt(a.rotation_spread * 180.0 / M_PI) +
                            " deg RMS): hold still and retry");
  }
  StoredRelation stored;
  stored.name = req.name;
  stored.relation = StaticEdge(check.frame_a, check.frame_b, a.mean,
                               session_checks::provenanceNow("capture_relation", static_cast<int64_t>(a.samples), 0.0));
  std::vector<std::string> names;
  for (std::size_t i = 0; i < monitor_->size(); ++i) names.push_back(monitor_->state(i).config.name);
  const WriteResult w = store_->writeRelation(caller, stored, names);
  if (!w.accepted) throw Error(w.message);
  monitor_->setExpected(req.name, stored.relation);
  reply.message = w.message + " (" + std::to_string(a.samples) + " samples)";
  listener_.log(LogLevel::Info, "capture_relation by " + caller + ": " + reply.message);
  return reply;
}

}  // namespace surgnav
