// The node's services: ROS glue over the core. Every handler catches at its boundary: a failure answers
// success = false with a message naming the frame, field or value; no call can crash the node. Writes go through
// the core's write path (calibration_store.h) with the caller's id from the connection header.
#include <cmath>
#include <sstream>

#include "surgnav/core/consistency.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/still_window.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

namespace {

// Runs `body`; any exception becomes success = false and its message.
template <class Response, class F>
bool guarded(const char* service, Response& res, F&& body) {
  try {
    body();
  } catch (const std::exception& e) {
    res.success = false;
    res.message = e.what();
    ROS_WARN_STREAM("surgnav: " << service << " refused: " << e.what());
  }
  return true;  // the service call itself succeeded; the answer says whether the request did
}

void requireSize(std::size_t size, const std::string& field) {
  if (size > NavigationNode::kMaxRequestItems) {
    throw InvalidInputError("field '" + field + "' has " + std::to_string(size) + " entries, more than the cap of " +
                            std::to_string(NavigationNode::kMaxRequestItems));
  }
}

std::vector<Vec3> toPoints(const std::vector<geometry_msgs::Point>& points, const std::string& field) {
  requireSize(points.size(), field);
  std::vector<Vec3> out;
  out.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 p = ros_conv::toEigen(points[i]);
    if (!p.allFinite()) throw InvalidInputError(field + "[" + std::to_string(i) + "] contains NaN or Inf");
    out.push_back(p);
  }
  return out;
}

/// A duration field in (0, kMaxDuration] s; 0 = `fallback`.
double durationField(double value, double fallback, const std::string& field) {
  const double v = value == 0.0 ? fallback : value;
  if (!(std::isfinite(v) && v > 0.0 && v <= NavigationNode::kMaxDuration)) {
    throw InvalidInputError("field '" + field + "' must be in (0, " + std::to_string(int(NavigationNode::kMaxDuration)) +
                            "] s (0 = default), got " + std::to_string(value));
  }
  return v;
}

Provenance provenanceNow(const std::string& method, int64_t samples, double residual) {
  Provenance p;
  p.date = isoTimestampUtc();
  p.method = method;
  p.samples = samples;
  p.residual = residual;
  return p;
}

}  // namespace

std::string NavigationNode::write(const std::string& service, const std::string& caller, const StaticEdge& edge,
                                  bool store) {
  const WriteResult r = store_->write(WriteRequest{service, caller, edge, store});
  if (!r.accepted) throw Error(r.message);
  ROS_INFO_STREAM("surgnav: " << service << " by " << (caller.empty() ? "?" : caller) << ": " << r.message);
  return r.message;
}

bool NavigationNode::onLookup(LookupPose::Request& req, LookupPose::Response& res) {
  return guarded("lookup", res, [&] {
    const LookupResult r = graph_->tryLookup(req.target_frame, req.source_frame, req.stamp.toSec(),
                                             ros_conv::toEigen(req.point), req.confidence);
    ros_conv::fillLookupResponse(r, req.target_frame, req.source_frame, res);
  });
}

bool NavigationNode::onRegisterPoints(Event<RegisterPoints>& event) {
  const RegisterPoints::Request& req = event.getRequest();
  RegisterPoints::Response& res = event.getResponse();
  return guarded("register_points", res, [&] {
    checkFrameName(req.fixed_frame, "field 'fixed_frame'");
    checkFrameName(req.moving_frame, "field 'moving_frame'");
    if (req.fixed_frame == req.moving_frame) {
      throw InvalidInputError("fixed_frame and moving_frame are both '" + req.fixed_frame + "'");
    }
    if (!(req.fle_rms >= 0.0) || !std::isfinite(req.fle_rms)) {
      throw InvalidInputError("fle_rms must be >= 0 m (0 = estimate from FRE), got " + std::to_string(req.fle_rms));
    }
    requireSize(req.weights.size(), "weights");
    RegistrationProblem problem;
    problem.fixed_points = toPoints(req.fixed_points, "fixed_points");
    problem.moving_points = toPoints(req.moving_points, "moving_points");
    problem.weights = req.weights;
    if (req.fle_rms > 0.0) problem.fle_rms = req.fle_rms;
    problem.targets = toPoints(req.targets, "targets");
    const RegistrationResult r = registerPoints(problem);
    ros_conv::fillRegisterResponse(r, res);
    std::ostringstream msg;
    msg << "registered '" << req.moving_frame << "' to '" << req.fixed_frame << "': FRE " << r.fre_rms * 1e3
        << " mm RMS over " << problem.fixed_points.size() << " fiducials, FLE " << r.fle_rms_used * 1e3 << " mm ("
        << toString(r.fle_source) << ")";
    for (const std::string& w : r.warnings) msg << "; warning: " << w;
    if (req.fuse && !req.store) throw InvalidInputError("fuse needs store (it fuses with the stored registration)");
    if (req.store) {
      UncertainTransform T_fixed_moving = r.T_fixed_moving;
      Provenance provenance = provenanceNow("paired_point", static_cast<int64_t>(problem.fixed_points.size()), r.fre_rms);
      if (req.fuse) {
        // The existing registration of this edge, as the graph holds it (a placeholder is nothing to fuse with).
        const LookupResult previous = graph_->tryLookup(req.fixed_frame, req.moving_frame);
        if (!graph_->hasFrame(req.moving_frame) || graph_->edgeKind(req.moving_frame) != EdgeKind::Static ||
            graph_->parentOf(req.moving_frame) != req.fixed_frame || !previous.ok()) {
          throw InvalidInputError("fuse: there is no registration '" + req.fixed_frame + "' -> '" + req.moving_frame +
                                  "' to fuse with (store without fuse creates it)");
        }
        const TransformDiscrepancy d = transformDiscrepancy(T_fixed_moving, previous.T_target_source, kDefaultConfidence);
        res.d2 = d.d2;
        res.d2_threshold = d.threshold;
        if (!d.consistent) {
          std::ostringstream e;
          e << "fuse refused: the new registration differs from the stored one by d2 = " << d.d2 << " > "
            << d.threshold << " (" << d.translation_error * 1e3 << " mm, " << d.rotation_error * 180.0 / M_PI
            << " deg): they are not two estimates of one transform (a moved reference, a wrong fiducial?)";
          throw InvalidInputError(e.str());
        }
        T_fixed_moving = fuseEstimates(T_fixed_moving, previous.T_target_source);
        provenance.note = "fused with the previous registration (d2 " + std::to_string(d.d2) + ")";
        res.fused = true;
        msg << "; fused with the stored registration (d2 " << d.d2 << " <= " << d.threshold << ")";
        res.transform = ros_conv::toTransformMsg(T_fixed_moving.rotation(), T_fixed_moving.translation());
        res.covariance = ros_conv::toArray36(T_fixed_moving.messageCovariance());
      }
      msg << "; " << write("register_points", event.getCallerName(),
                           makeStaticEdge(req.fixed_frame, req.moving_frame, T_fixed_moving, provenance), true);
      res.stored = true;
    }
    res.success = true;
    res.message = msg.str();
  });
}

bool NavigationNode::onCalibratePivot(Event<CalibratePivot>& event) {
  const CalibratePivot::Request& req = event.getRequest();
  CalibratePivot::Response& res = event.getResponse();
  return guarded("calibrate_pivot", res, [&] {
    checkFrameName(req.tool_frame, "field 'tool_frame'");
    requireSize(req.poses.size(), "poses");
    std::vector<RigidPose> poses;
    switch (req.action) {
      case CalibratePivot::Request::SOLVE_GIVEN:
        if (req.poses.empty()) poses = pivot_.snapshot(req.tool_frame);  // the live collection so far
        for (std::size_t i = 0; i < req.poses.size(); ++i) {
          poses.push_back(ros_conv::toRigid(req.poses[i], "poses[" + std::to_string(i) + "]"));
        }
        break;
      case CalibratePivot::Request::START:
        if (graph_->edgeKind(req.tool_frame) != EdgeKind::Tracked) {
          throw InvalidInputError("tool_frame '" + req.tool_frame + "' is not a tracked body");
        }
        pivot_.start(req.tool_frame);
        res.success = true;
        res.message = "collecting poses of '" + req.tool_frame + "': pivot the tool, then call STOP_AND_SOLVE";
        return;
      case CalibratePivot::Request::STOP_AND_SOLVE:
        poses = pivot_.stop(req.tool_frame);
        break;
      case CalibratePivot::Request::CANCEL:
        res.success = true;
        res.message = "pivot collection cancelled (" + std::to_string(pivot_.stop(req.tool_frame).size()) +
                      " poses discarded)";
        return;
      default:
        throw InvalidInputError("unknown action " + std::to_string(int(req.action)) +
                                " (0 SOLVE_GIVEN, 1 START, 2 STOP_AND_SOLVE, 3 CANCEL)");
    }
    if (req.store) {
      checkFrameName(req.tip_frame, "field 'tip_frame'");
      // As the .srv says: the tip edge hangs off a tracked tool (its poses are the tracker's).
      if (!graph_->hasFrame(req.tool_frame) || graph_->edgeKind(req.tool_frame) != EdgeKind::Tracked) {
        throw InvalidInputError("tool_frame '" + req.tool_frame + "' is not a tracked body: store refused");
      }
    }
    PivotCalibrationOptions options;
    options.reject_outliers = req.reject_outliers;
    const PivotCalibrationResult r = pivotCalibration(poses, options);
    ros_conv::fillPivotResponse(r, res);
    std::ostringstream msg;
    msg << "pivot calibration of '" << req.tool_frame << "': tip offset " << r.tip_offset.norm() * 1e3
        << " mm, residual " << r.residual_rms * 1e3 << " mm RMS, " << r.poses_used << " poses used, "
        << r.poses_rejected << " rejected, spread " << r.angular_spread * 180.0 / M_PI << " deg";
    for (const std::string& w : r.warnings) msg << "; warning: " << w;
    if (req.store) {
      const Provenance provenance = provenanceNow("pivot", r.poses_used, r.residual_rms);
      msg << "; " << write("calibrate_pivot", event.getCallerName(),
                           makeStaticEdge(req.tool_frame, req.tip_frame, tipTransform(r), provenance), true);
      res.stored = true;
    }
    res.success = true;
    res.message = msg.str();
  });
}

bool NavigationNode::admitLongCall(std::string& message) {
  if (++long_calls_ > kMaxLongCalls) {
    --long_calls_;
    message = std::to_string(kMaxLongCalls) + " long calls are already running: try again when one ends";
    return false;
  }
  return true;
}

namespace {
// Releases a long-call slot (admitLongCall) on every way out of a handler.
struct LongCallSlot {
  std::atomic<int>& n;
  ~LongCallSlot() { --n; }
};
}  // namespace

StillWindow::Average NavigationNode::collectStill(const std::string& tip_frame, const std::string& reference_frame,
                                                  const Vec3& point, double duration, double max_motion,
                                                  double timeout) {
  StillWindow window(duration, max_motion);
  const ros::Time start = ros::Time::now();
  // Under sim time the clock can stop (a bag that ended): the wall clock bounds the wait as well.
  const ros::WallTime wall_start = ros::WallTime::now();
  double last_stamp = -1.0;
  std::string last_problem = "no data";
  LookupResult r;
  while (ros::ok()) {
    const double wall = (ros::WallTime::now() - wall_start).toSec();
    const double elapsed = (ros::Time::now() - start).toSec();
    if (elapsed > timeout || wall > timeout + 2.0) {
      throw InvalidInputError("no still window of " + std::to_string(duration) + " s within " + std::to_string(timeout) +
                              " s for '" + tip_frame + "' in '" + reference_frame + "' (last problem: " +
                              (wall > timeout + 2.0 && elapsed < timeout ? "ROS time stopped advancing (no /clock?)"
                                                                         : last_problem) + ")");
    }
    graph_->tryLookup(reference_frame, tip_frame, 0.0, point, kDefaultConfidence, r);
    if (!r.ok()) {
      if (r.status == LookupStatus::UnknownFrame || r.status == LookupStatus::NotConnected ||
          r.status == LookupStatus::InvalidArgument || r.status == LookupStatus::Uncalibrated) {
        throw InvalidInputError(r.message);
      }
      last_problem = r.message;
      window.reset();  // a gap in tracking breaks the still window
    } else if (r.stamp != last_stamp) {
      last_stamp = r.stamp;
      if (window.add(r.stamp, r.point.point.position, r.point.point.covariance)) return window.average();
      last_problem = "moving (" + std::to_string(window.motionRms() * 1e3) + " mm RMS)";
    }
    ros::WallDuration(0.002).sleep();
  }
  throw InvalidInputError("node shutting down");
}

bool NavigationNode::onCollectPoint(CollectPoint::Request& req, CollectPoint::Response& res) {
  std::string busy;
  if (!admitLongCall(busy)) {
    res.success = false;
    res.message = "collect_point refused: " + busy;
    return true;
  }
  LongCallSlot slot{long_calls_};
  return guarded("collect_point", res, [&] {
    checkFrameName(req.tip_frame, "field 'tip_frame'");
    checkFrameName(req.reference_frame, "field 'reference_frame'");
    const double duration = durationField(req.duration, 1.0, "duration");
    const double timeout = durationField(req.timeout, std::min(3.0 * duration, kMaxDuration), "timeout");
    const double max_motion = req.max_motion == 0.0 ? 0.5e-3 : req.max_motion;
    if (!(std::isfinite(max_motion) && max_motion > 0.0)) {
      throw InvalidInputError("field 'max_motion' must be > 0 m, got " + std::to_string(req.max_motion));
    }
    if (timeout < duration) throw InvalidInputError("field 'timeout' must be >= duration");
    const Vec3 point = ros_conv::toEigen(req.point);
    if (!point.allFinite()) throw InvalidInputError("field 'point' is not finite");
    StillWindow::Average a;
    try {
      a = collectStill(req.tip_frame, req.reference_frame, point, duration, max_motion, timeout);
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(std::string("collect_point: ") + e.what());
    }
    res.point.header.frame_id = req.reference_frame;
    res.point.header.stamp = ros_conv::toRosTime(a.last_stamp);
    res.point.point = ros_conv::toPointMsg(a.mean);
    res.point_covariance = ros_conv::toArray9(a.covariance);
    res.rms = rmsError(a.covariance);
    res.motion_rms = a.motion_rms;
    res.samples = static_cast<uint32_t>(a.samples);
    res.success = true;
    std::ostringstream msg;
    msg << "collected '" << req.tip_frame << "' in '" << req.reference_frame << "' over " << a.samples
        << " samples (" << (a.last_stamp - a.first_stamp) << " s), motion " << a.motion_rms * 1e3 << " mm RMS, rms "
        << res.rms * 1e3 << " mm";
    res.message = msg.str();
  });
}

bool NavigationNode::onVerifyPoint(VerifyPoint::Request& req, VerifyPoint::Response& res) {
  std::string busy;
  if (!admitLongCall(busy)) {
    res.success = false;
    res.message = "verify_point refused: " + busy;
    return true;
  }
  LongCallSlot slot{long_calls_};
  return guarded("verify_point", res, [&] {
    checkFrameName(req.tip_frame, "field 'tip_frame'");
    checkFrameName(req.image_frame, "field 'image_frame'");
    const Vec3 landmark = ros_conv::toEigen(req.landmark);
    if (!landmark.allFinite()) throw InvalidInputError("field 'landmark' is not finite");
    const double confidence = req.confidence == 0.0 ? kDefaultConfidence : req.confidence;
    const double duration = durationField(req.duration, 1.0, "duration");
    // Refused at once while the chain is not valid: a verification needs a chain the surgeon could use.
    const LookupResult now = graph_->tryLookup(req.image_frame, req.tip_frame);
    if (!now.ok()) {
      throw InvalidInputError("verify_point refused: the chain '" + req.image_frame + "' <- '" + req.tip_frame +
                              "' is " + toString(now.status) + ": " + now.message);
    }
    const StillWindow::Average a =
        collectStill(req.tip_frame, req.image_frame, Vec3::Zero(), duration, 0.5e-3, std::min(3.0 * duration, kMaxDuration));
    const LandmarkVerification v = verifyLandmark(a.mean, a.covariance, landmark, req.landmark_rms, confidence);
    res.measured.header.frame_id = req.image_frame;
    res.measured.header.stamp = ros_conv::toRosTime(a.last_stamp);
    res.measured.point = ros_conv::toPointMsg(a.mean);
    res.distance = v.distance;
    res.predicted_rms = v.predicted_rms;
    res.bound = v.bound;
    res.consistent = v.consistent;
    res.success = true;
    std::ostringstream msg;
    msg << "landmark in '" << req.image_frame << "': distance " << v.distance * 1e3 << " mm, predicted RMS "
        << v.predicted_rms * 1e3 << " mm, " << confidence * 100 << " % bound " << v.bound * 1e3 << " mm: "
        << (v.consistent ? "consistent" : "NOT consistent (check the registration, the tip calibration, the reference)");
    res.message = msg.str();
    if (!v.consistent) ROS_WARN_STREAM("surgnav: verify_point: " << res.message);
  });
}

bool NavigationNode::onCaptureRelation(Event<CaptureRelation>& event) {
  const CaptureRelation::Request& req = event.getRequest();
  CaptureRelation::Response& res = event.getResponse();
  std::string busy;
  if (!admitLongCall(busy)) {
    res.success = false;
    res.message = "capture_relation refused: " + busy;
    return true;
  }
  LongCallSlot slot{long_calls_};
  return guarded("capture_relation", res, [&] {
    const std::size_t index = monitor_->find(req.name);
    if (index == monitor_->size()) throw InvalidInputError("no consistency check named '" + req.name + "' in the scene");
    const ConsistencyCheckConfig& check = monitor_->state(index).config;
    const double duration = durationField(req.duration, 2.0, "duration");
    const double timeout = std::min(3.0 * duration, kMaxDuration);
    // The relation over a window of new stamps; a gap restarts it (the relation must be seen still and whole).
    std::vector<UncertainTransform> samples;
    const ros::WallTime wall_start = ros::WallTime::now();
    double last_stamp = -1.0, first_stamp = -1.0;
    std::string last_problem = "no data";
    LookupResult r;
    while (ros::ok()) {
      if ((ros::WallTime::now() - wall_start).toSec() > timeout) {
        throw InvalidInputError("capture_relation '" + req.name + "': no " + std::to_string(duration) +
                                " s of valid '" + check.frame_a + "' <- '" + check.frame_b + "' within " +
                                std::to_string(timeout) + " s (last problem: " + last_problem + ")");
      }
      graph_->tryLookup(check.frame_a, check.frame_b, 0.0, Vec3::Zero(), check.confidence, r);
      if (!r.ok()) {
        if (r.status == LookupStatus::UnknownFrame || r.status == LookupStatus::NotConnected ||
            r.status == LookupStatus::Uncalibrated) {
          throw InvalidInputError("capture_relation '" + req.name + "': " + r.message);
        }
        last_problem = r.message;
        samples.clear();
      } else if (r.stamp != last_stamp) {
        last_stamp = r.stamp;
        if (samples.empty()) first_stamp = r.stamp;
        samples.push_back(r.T_target_source);
        if (samples.size() >= 3 && last_stamp - first_stamp >= duration) break;
      }
      ros::WallDuration(0.002).sleep();
    }
    const TransformAverage a = averageTransforms(samples);
    if (a.translation_spread > 1e-3 || a.rotation_spread > 0.01) {
      throw InvalidInputError("capture_relation '" + req.name + "': the relation moved during the window (" +
                              std::to_string(a.translation_spread * 1e3) + " mm, " +
                              std::to_string(a.rotation_spread * 180.0 / M_PI) + " deg RMS): hold still and retry");
    }
    StoredRelation stored;
    stored.name = req.name;
    stored.relation = makeStaticEdge(check.frame_a, check.frame_b, a.mean,
                                     provenanceNow("capture_relation", static_cast<int64_t>(a.samples), 0.0));
    std::vector<std::string> names;
    for (std::size_t i = 0; i < monitor_->size(); ++i) names.push_back(monitor_->state(i).config.name);
    const WriteResult w = store_->writeRelation(event.getCallerName(), stored, names);
    if (!w.accepted) throw Error(w.message);
    monitor_->setExpected(req.name, stored.relation);
    res.transform = ros_conv::toTransformMsg(a.mean.rotation(), a.mean.translation());
    res.covariance = ros_conv::toArray36(a.mean.messageCovariance());
    res.success = true;
    res.message = w.message + " (" + std::to_string(a.samples) + " samples)";
    ROS_INFO_STREAM("surgnav: capture_relation by " << event.getCallerName() << ": " << res.message);
  });
}

bool NavigationNode::onSetTransform(Event<SetTransform>& event) {
  const SetTransform::Request& req = event.getRequest();
  SetTransform::Response& res = event.getResponse();
  return guarded("set_transform", res, [&] {
    checkFrameName(req.parent_frame, "field 'parent_frame'");
    checkFrameName(req.child_frame, "field 'child_frame'");
    const std::string what = "set_transform '" + req.parent_frame + "' -> '" + req.child_frame + "'";
    StaticEdge edge = ros_conv::toStaticEdge(req.parent_frame, req.child_frame, req.transform, req.covariance,
                                             req.bounds, what, 1e-3);  // SetTransform.srv: refused beyond 1e-3
    edge.provenance = provenanceNow("set_transform", 0, 0.0);
    res.message = write("set_transform", event.getCallerName(), edge, req.store);
    res.success = true;
  });
}

bool NavigationNode::onListFrames(ListFrames::Request&, ListFrames::Response& res) {
  return guarded("list_frames", res, [&] {
    for (const FrameInfo& f : graph_->listFrames()) {
      const TrackedBodyConfig* body = scene_.findTrackedBody(f.name);
      res.frames.push_back(ros_conv::toFrameStatus(f, body ? body->topic : "", store_->record(f.name)));
    }
    for (const SkippedEntry& s : store_->skipped()) {
      res.problems.push_back("stored calibration " + s.edge.name() + " skipped at start: " + s.reason);
    }
    res.success = true;
    res.message = std::to_string(res.frames.size()) + " frames" +
                  (res.problems.empty() ? "" : ", " + std::to_string(res.problems.size()) + " problem(s)");
  });
}

bool NavigationNode::onSaveCalibration(Event<std_srvs::Trigger>& event) {
  return guarded("save_calibration", event.getResponse(), [&] {
    event.getResponse().message = store_->saveNow(event.getCallerName());
    event.getResponse().success = true;
  });
}

bool NavigationNode::onLock(Event<std_srvs::SetBool>& event) {
  return guarded("lock", event.getResponse(), [&] {
    event.getResponse().message = store_->setLocked(event.getRequest().data, event.getCallerName());
    event.getResponse().success = true;
    ROS_WARN_STREAM("surgnav: " << event.getResponse().message << " (by " << event.getCallerName() << ")");
  });
}

}  // namespace surgnav
