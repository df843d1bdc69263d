// The navigation session's queries and writes (navigation_session.h): lookup, registration and fusion, pivot
// calibration, set_transform, listings, save and lock. Every refusal is a typed surgnav::Error naming the field.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/navigation_session.h"
#include "session_checks.h"

namespace surgnav {

std::string NavigationSession::write(const std::string& service, const std::string& caller, const StaticEdge& edge,
                                     bool store) {
  const WriteResult r = store_->write(WriteRequest{service, caller, edge, store});
  if (!r.accepted) throw Error(r.message);
  listener_.log(LogLevel::Info, service + " by " + (caller.empty() ? "?" : caller) + ": " + r.message);
  return r.message;
}

LookupResult NavigationSession::lookup(const LookupRequest& q) const {
  if (!q.pixel) return graph_->tryLookup(q.target, q.source, q.stamp, q.point, q.confidence);
  LookupResult r;
  Vec3 point;
  Mat3 covariance;
  std::string problem;
  if (!pixelPoint(q.source, q.point, point, covariance, problem)) {
    r.status = LookupStatus::InvalidArgument;
    r.message = "lookup '" + q.target + "' <- '" + q.source + "' with pixel: " + problem;
    r.stamp = graph_->now();
    return r;
  }
  graph_->tryLookup(q.target, q.source, q.stamp, point, q.confidence, r, &covariance);
  return r;
}

bool NavigationSession::pixelPoint(const std::string& image_frame, const Vec3& pixel, Vec3& point, Mat3& covariance,
                                   std::string& problem) const {
  const std::optional<ImageSpec> image = graph_->imageSpec(image_frame);
  if (!image) {
    problem = "'" + image_frame + "' is not an image frame (its static edge declares no image: pixel geometry)";
    return false;
  }
  if (!pixel.allFinite()) {
    problem = "the pixel is not finite";
    return false;
  }
  if (pixel.z() != 0.0) {
    problem = "a pixel is (u, v, 0): z must be 0, got " + fmt(pixel.z());
    return false;
  }
  point = image->point(pixel.x(), pixel.y());
  covariance = image->pointCovariance(pixel.x(), pixel.y());
  return true;
}

RegisterReply NavigationSession::registerPoints(const RegisterRequest& req, const std::string& caller) {
  checkFrameName(req.fixed_frame, "field 'fixed_frame'");
  checkFrameName(req.moving_frame, "field 'moving_frame'");
  if (req.fixed_frame == req.moving_frame) {
    throw InvalidInputError("fixed_frame and moving_frame are both '" + req.fixed_frame + "'");
  }
  if (!(req.fle_rms >= 0.0) || !std::isfinite(req.fle_rms)) {
    throw InvalidInputError("fle_rms must be >= 0 m (0 = estimate from FRE), got " + fmt(req.fle_rms));
  }
  session_checks::requireSize(req.weights.size(), "weights");
  RegistrationProblem problem;
  problem.fixed_points = session_checks::finitePoints(req.fixed_points, "fixed_points");
  problem.moving_points = session_checks::finitePoints(req.moving_points, "moving_points");
  problem.weights = req.weights;
  if (req.fle_rms > 0.0) problem.fle_rms = req.fle_rms;
  problem.targets = session_checks::finitePoints(req.targets, "targets");
  RegisterReply reply;
  reply.result = surgnav::registerPoints(problem);
  // Plausibility (CONVENTIONS.md section 9): the residuals against the stated FLE. Fiducials in mm against points in
  // m, a swapped pair or a moved marker give an FRE that no FLE of fle_rms explains.
  const std::size_t n_fid = problem.fixed_points.size();
  if (req.fle_rms > 0.0) {
    double ss = 0.0;
    for (const Vec3& e : reply.result.residuals) ss += e.squaredNorm();
    reply.plausibility = ss / (req.fle_rms * req.fle_rms / 3.0);
    reply.plausibility_limit = chi2invAnyDof(0.999, std::max(1, 3 * static_cast<int>(n_fid) - 6));
  }
  const bool implausible = reply.plausibility > reply.plausibility_limit;
  if (req.store && implausible && !req.force) {
    std::ostringstream e;
    e.precision(4);
    e << "register_points '" << req.moving_frame << "' to '" << req.fixed_frame << "': not stored: the FRE "
      << reply.result.fre_rms * 1e3 << " mm RMS contradicts fle_rms " << req.fle_rms * 1e3
      << " mm (sum of squared residuals / (fle_rms^2 / 3) = " << reply.plausibility << " > chi2inv(0.999, "
      << 3 * static_cast<int>(n_fid) - 6 << ") = " << reply.plausibility_limit
      << "); check the units (m), the pairing and the markers, or store with force";
    throw InvalidInputError(e.str());
  }
  // The stored covariance never assumes a smaller FLE than the residuals show.
  if (req.store && problem.fle_rms && reply.result.fle_rms_estimated > *problem.fle_rms) {
    problem.fle_rms = reply.result.fle_rms_estimated;
    reply.result = surgnav::registerPoints(problem);
  }
  const RegistrationResult& r = reply.result;
  reply.stored_transform = r.T_fixed_moving;
  std::ostringstream msg;
  msg << "registered '" << req.moving_frame << "' to '" << req.fixed_frame << "': FRE " << r.fre_rms * 1e3
      << " mm RMS over " << problem.fixed_points.size() << " fiducials, FLE " << r.fle_rms_used * 1e3 << " mm ("
      << toString(r.fle_source) << ")";
  if (reply.plausibility >= 0.0) {
    msg << ", residuals against fle_rms " << reply.plausibility << " (limit " << reply.plausibility_limit << ")";
    if (implausible) msg << ": the FRE contradicts fle_rms" << (req.store ? ", stored with force" : "");
  }
  for (const std::string& w : r.warnings) msg << "; warning: " << w;
  if (req.fuse && !req.store) throw InvalidInputError("fuse needs store (it fuses with the stored registration)");
  if (req.store) {
    Provenance provenance =
        session_checks::provenanceNow("paired_point", static_cast<int64_t>(problem.fixed_points.size()), r.fre_rms);
    if (implausible) provenance.note = "stored with force (the FRE contradicts fle_rms)";
    if (req.fuse) {
      // The existing registration of this edge, as the graph holds it (a placeholder is nothing to fuse with).
      const LookupResult previous = graph_->tryLookup(req.fixed_frame, req.moving_frame);
      if (!graph_->hasFrame(req.moving_frame) || graph_->edgeKind(req.moving_frame) != EdgeKind::Static ||
          graph_->parentOf(req.moving_frame) != req.fixed_frame || !previous.ok()) {
        throw InvalidInputError("fuse: there is no registration '" + req.fixed_frame + "' -> '" + req.moving_frame +
                                "' to fuse with (store without fuse creates it)");
      }
      const TransformDiscrepancy d = transformDiscrepancy(r.T_fixed_moving, previous.T_target_source, kDefaultConfidence);
      reply.d2 = d.d2;
      reply.d2_threshold = d.threshold;
      if (!d.consistent) {
        std::ostringstream e;
        e << "fuse refused: the new registration differs from the stored one by d2 = " << d.d2 << " > " << d.threshold
          << " (" << d.translation_error * 1e3 << " mm, " << d.rotation_error * 180.0 / M_PI
          << " deg): they are not two estimates of one transform (a moved reference, a wrong fiducial?)";
        throw InvalidInputError(e.str());
      }
      reply.stored_transform = fuseEstimates(r.T_fixed_moving, previous.T_target_source);
      provenance.note += std::string(provenance.note.empty() ? "" : "; ") + "fused with the previous registration (d2 " +
                         std::to_string(d.d2) + ")";
      reply.fused = true;
      msg << "; fused with the stored registration (d2 " << d.d2 << " <= " << d.threshold << ")";
    }
    msg << "; "
        << write("register_points", caller,
                 StaticEdge(req.fixed_frame, req.moving_frame, reply.stored_transform, provenance), true);
    reply.stored = true;
  }
  reply.message = msg.str();
  return reply;
}

PivotReply NavigationSession::calibratePivot(const PivotRequest& req, const std::string& caller) {
  checkFrameName(req.tool_frame, "field 'tool_frame'");
  session_checks::requireSize(req.poses.size(), "poses");
  PivotReply reply;
  std::vector<RigidPose> poses;
  switch (req.action) {
    case static_cast<int>(PivotAction::SolveGiven):
      poses = req.poses.empty() ? pivot_.snapshot(req.tool_frame) : req.poses;  // none given: the live collection
      break;
    case static_cast<int>(PivotAction::Start):
      if (!graph_->hasFrame(req.tool_frame) || graph_->edgeKind(req.tool_frame) != EdgeKind::Tracked) {
        throw InvalidInputError("tool_frame '" + req.tool_frame + "' is not a tracked body");
      }
      pivot_.start(req.tool_frame);
      reply.message = "collecting poses of '" + req.tool_frame + "': pivot the tool, then call STOP_AND_SOLVE";
      return reply;
    case static_cast<int>(PivotAction::StopAndSolve):
      if (pivot_.expired()) {
        reply.message = "the collection had stopped itself after " +
                        fmt(PivotCollector::kDefaultMaxDuration) + " s (nobody stopped it); ";
      }
      poses = pivot_.stop(req.tool_frame);
      break;
    case static_cast<int>(PivotAction::Cancel):
      reply.message = "pivot collection cancelled (" + std::to_string(pivot_.stop(req.tool_frame).size()) +
                      " poses discarded)";
      return reply;
    default:
      throw InvalidInputError("unknown action " + std::to_string(req.action) +
                              " (0 SOLVE_GIVEN, 1 START, 2 STOP_AND_SOLVE, 3 CANCEL)");
  }
  if (req.store) {
    checkFrameName(req.tip_frame, "field 'tip_frame'");
    // The tip edge hangs off a tracked tool (its poses are the tracker's).
    if (!graph_->hasFrame(req.tool_frame) || graph_->edgeKind(req.tool_frame) != EdgeKind::Tracked) {
      throw InvalidInputError("tool_frame '" + req.tool_frame + "' is not a tracked body: store refused");
    }
  }
  PivotCalibrationOptions options;
  options.reject_outliers = req.reject_outliers;
  reply.result = pivotCalibration(poses, options);
  const PivotCalibrationResult& r = *reply.result;
  std::ostringstream msg;
  msg << reply.message << "pivot calibration of '" << req.tool_frame << "': tip offset " << r.tip_offset.norm() * 1e3
      << " mm, residual " << r.residual_rms * 1e3 << " mm RMS, " << r.poses_used << " poses used, "
      << r.poses_rejected << " rejected, spread " << r.angular_spread * 180.0 / M_PI << " deg";
  for (const std::string& w : r.warnings) msg << "; warning: " << w;
  if (req.store) {
    const Provenance provenance = session_checks::provenanceNow("pivot", r.poses_used, r.residual_rms);
    msg << "; " << write("calibrate_pivot", caller, StaticEdge(req.tool_frame, req.tip_frame, tipTransform(r), provenance),
                         true);
    reply.stored = true;
  }
  reply.message = msg.str();
  return reply;
}

std::string NavigationSession::setTransform(StaticEdge edge, bool store, const std::string& caller) {
  checkFrameName(edge.parent, "field 'parent_frame'");
  checkFrameName(edge.child, "field 'child_frame'");
  // A static edge farther than any tracked body may be (max_distance) is a unit error, not a scene.
  const double distance = edge.transform().translation().norm();
  if (distance > kMaxStaticTranslation) {
    throw InvalidInputError("set_transform '" + edge.parent + "' -> '" + edge.child + "': translation " + fmt(distance) +
                            " m exceeds max_distance " + fmt(kMaxStaticTranslation) +
                            " m (millimetres in a metre scene?)");
  }
  // Every frame is republished on /tf_static and replayed to each new Slicer client: their number is capped.
  if (!graph_->hasFrame(edge.child) && graph_->frameCount() >= kMaxFrames) {
    throw InvalidInputError("set_transform '" + edge.parent + "' -> '" + edge.child + "': the graph holds " +
                            std::to_string(graph_->frameCount()) + " frames, the most it takes (" +
                            std::to_string(kMaxFrames) + "): replace an edge instead of adding frames");
  }
  edge.provenance = session_checks::provenanceNow("set_transform", 0, 0.0);
  return write("set_transform", caller, edge, store);
}

FrameListing NavigationSession::listFrames() const {
  FrameListing listing;
  for (FrameInfo& f : graph_->listFrames()) {
    FrameRow row;
    const TrackedBodyConfig* body = scene_.findTrackedBody(f.name);
    row.topic = body ? body->topic : "";
    row.record = store_->record(f.name);
    row.frame = std::move(f);
    listing.frames.push_back(std::move(row));
  }
  for (const SkippedEntry& s : store_->skipped()) {
    listing.problems.push_back("stored calibration " + s.edge.name() + " skipped at start: " + s.reason);
  }
  return listing;
}

std::string NavigationSession::saveCalibration(const std::string& caller) { return store_->saveNow(caller); }

std::string NavigationSession::setLocked(bool locked, const std::string& caller) {
  const std::string message = store_->setLocked(locked, caller);
  listener_.log(LogLevel::Warn, message + " (by " + caller + ")");
  return message;
}

}  // namespace surgnav
