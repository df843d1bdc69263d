// The node's services. Every handler catches at its boundary: a failure answers success = false with a
// message naming the frame, field or value; no call can crash the node.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"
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

void requireFrameName(const std::string& name, const std::string& field) {
  if (name.empty()) throw InvalidInputError("field '" + field + "' is empty (a frame name is required)");
}

std::vector<Vec3> toPoints(const std::vector<geometry_msgs::Point>& points, const std::string& field) {
  std::vector<Vec3> out;
  out.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 p = ros_conv::toEigen(points[i]);
    if (!p.allFinite()) throw InvalidInputError(field + "[" + std::to_string(i) + "] contains NaN or Inf");
    out.push_back(p);
  }
  return out;
}

}  // namespace

bool NavigationNode::onLookup(LookupPose::Request& req, LookupPose::Response& res) {
  return guarded("lookup", res, [&] {
    const double confidence = req.confidence == 0.0 ? kDefaultConfidence : req.confidence;
    const Vec3 point = ros_conv::toEigen(req.point);
    const LookupResult r = graph_->tryLookup(req.target_frame, req.source_frame, req.stamp.toSec(), point, confidence);
    ros_conv::fillLookupResponse(*graph_, r, req.target_frame, req.source_frame, res);
  });
}

bool NavigationNode::onRegisterPoints(RegisterPoints::Request& req, RegisterPoints::Response& res) {
  return guarded("register_points", res, [&] {
    requireFrameName(req.fixed_frame, "fixed_frame");
    requireFrameName(req.moving_frame, "moving_frame");
    if (req.fixed_frame == req.moving_frame) throw InvalidInputError("fixed_frame and moving_frame are both '" + req.fixed_frame + "'");
    if (!(req.fle_rms >= 0.0) || !std::isfinite(req.fle_rms)) {
      throw InvalidInputError("fle_rms must be >= 0 m (0 = estimate from FRE), got " + std::to_string(req.fle_rms));
    }
    RegistrationProblem problem;
    problem.fixed_points = toPoints(req.fixed_points, "fixed_points");
    problem.moving_points = toPoints(req.moving_points, "moving_points");
    problem.weights = req.weights;
    if (req.fle_rms > 0.0) problem.fle_rms = req.fle_rms;
    problem.targets = toPoints(req.targets, "targets");
    const RegistrationResult r = registerPoints(problem);
    ros_conv::fillRegisterResponse(r, res);
    res.success = true;
    std::ostringstream msg;
    msg << "registered '" << req.moving_frame << "' to '" << req.fixed_frame << "': FRE " << r.fre_rms * 1e3
        << " mm RMS over " << problem.fixed_points.size() << " fiducials, FLE " << r.fle_rms_used * 1e3 << " mm ("
        << toString(r.fle_source) << ")";
    for (const std::string& w : r.warnings) msg << "; warning: " << w;
    if (req.store) {
      CalibrationProvenance provenance;
      provenance.date = isoTimestampUtc();
      provenance.method = "paired_point";
      provenance.samples = static_cast<int64_t>(problem.fixed_points.size());
      provenance.residual = r.fre_rms;
      msg << "; " << storeStaticEdge(req.fixed_frame, req.moving_frame, r.T_fixed_moving, std::nullopt, provenance, true);
      res.stored = true;
    }
    res.message = msg.str();
  });
}

bool NavigationNode::onCalibratePivot(CalibratePivot::Request& req, CalibratePivot::Response& res) {
  return guarded("calibrate_pivot", res, [&] {
    requireFrameName(req.tool_frame, "tool_frame");
    std::vector<ToolPose> poses;
    switch (req.action) {
      case CalibratePivot::Request::SOLVE_GIVEN:
        if (req.poses.empty()) {
          // Empty poses = the live collection so far (it keeps running).
          std::lock_guard<std::mutex> lock(pivot_mutex_);
          if (!pivot_collection_ || pivot_collection_->tool != req.tool_frame) {
            throw InvalidInputError("action SOLVE_GIVEN with no poses and no live collection of '" + req.tool_frame +
                                    "' running (call START first, or pass poses)");
          }
          poses = pivot_collection_->poses;
        }
        for (std::size_t i = 0; i < req.poses.size(); ++i) {
          const ros_conv::RigidPose T = ros_conv::toRigid(req.poses[i], "poses[" + std::to_string(i) + "]");
          poses.push_back(ToolPose{T.R, T.t});
        }
        break;
      case CalibratePivot::Request::START: {
        if (graph_->edgeKind(req.tool_frame) != EdgeKind::Tracked) {
          throw InvalidInputError("tool_frame '" + req.tool_frame + "' is not a tracked body");
        }
        std::lock_guard<std::mutex> lock(pivot_mutex_);
        if (pivot_collection_) throw InvalidInputError("a pivot collection of '" + pivot_collection_->tool + "' is already running (STOP_AND_SOLVE or CANCEL it)");
        pivot_collection_ = PivotCollection{req.tool_frame, {}, 0.0};
        res.success = true;
        res.message = "collecting poses of '" + req.tool_frame + "': pivot the tool, then call STOP_AND_SOLVE";
        return;
      }
      case CalibratePivot::Request::STOP_AND_SOLVE:
      case CalibratePivot::Request::CANCEL: {
        std::lock_guard<std::mutex> lock(pivot_mutex_);
        if (!pivot_collection_) throw InvalidInputError("no pivot collection is running (call START first)");
        if (pivot_collection_->tool != req.tool_frame) {
          throw InvalidInputError("the running collection is of '" + pivot_collection_->tool + "', not '" + req.tool_frame + "'");
        }
        poses = std::move(pivot_collection_->poses);
        pivot_collection_.reset();
        if (req.action == CalibratePivot::Request::CANCEL) {
          res.success = true;
          res.message = "pivot collection cancelled (" + std::to_string(poses.size()) + " poses discarded)";
          return;
        }
        break;
      }
      default:
        throw InvalidInputError("unknown action " + std::to_string(int(req.action)) + " (0 SOLVE_GIVEN, 1 START, 2 STOP_AND_SOLVE, 3 CANCEL)");
    }
    PivotCalibrationOptions options;
    options.reject_outliers = req.reject_outliers;
    const PivotCalibrationResult r = pivotCalibration(poses, options);
    ros_conv::fillPivotResponse(r, res);
    res.success = true;
    std::ostringstream msg;
    msg << "pivot calibration of '" << req.tool_frame << "': tip offset " << r.tip_offset.norm() * 1e3
        << " mm, residual " << r.residual_rms * 1e3 << " mm RMS, " << r.poses_used << " poses used, "
        << r.poses_rejected << " rejected, spread " << r.angular_spread * 180.0 / M_PI << " deg";
    for (const std::string& w : r.warnings) msg << "; warning: " << w;
    if (req.store) {
      requireFrameName(req.tip_frame, "tip_frame");
      CalibrationProvenance provenance;
      provenance.date = isoTimestampUtc();
      provenance.method = "pivot";
      provenance.samples = r.poses_used;
      provenance.residual = r.residual_rms;
      msg << "; " << storeStaticEdge(req.tool_frame, req.tip_frame, tipTransform(r), std::nullopt, provenance, true);
      res.stored = true;
    }
    res.message = msg.str();
  });
}

bool NavigationNode::onCollectPoint(CollectPoint::Request& req, CollectPoint::Response& res) {
  return guarded("collect_point", res, [&] {
    requireFrameName(req.tip_frame, "tip_frame");
    requireFrameName(req.reference_frame, "reference_frame");
    const double duration = req.duration == 0.0 ? 1.0 : req.duration;
    const double max_motion = req.max_motion == 0.0 ? 0.5e-3 : req.max_motion;
    const double timeout = req.timeout == 0.0 ? 3.0 * duration : req.timeout;
    if (!(duration > 0.0) || !(max_motion > 0.0) || !(timeout >= duration)) {
      throw InvalidInputError("collect_point needs duration > 0 s, max_motion > 0 m and timeout >= duration");
    }
    const Vec3 point = ros_conv::toEigen(req.point);
    // Collects the tip position at every new common stamp and keeps the trailing window that lasts
    // `duration` while staying within max_motion of its mean (a still pointer).
    struct Sample {
      double stamp;
      Vec3 x;
      Mat3 C;
    };
    std::vector<Sample> window;
    const ros::Time start = ros::Time::now();
    // Under sim time the clock can stop (a bag that ended): the wall clock bounds the wait as well.
    const ros::WallTime wall_start = ros::WallTime::now();
    double last_stamp = -1.0;
    std::string last_problem = "no data";
    double motion_rms = 0.0;
    while (ros::ok()) {
      if ((ros::WallTime::now() - wall_start).toSec() > timeout + 2.0 && (ros::Time::now() - start).toSec() < timeout) {
        throw InvalidInputError("collect_point: ROS time stopped advancing (no /clock?) while waiting for '" +
                                req.tip_frame + "' in '" + req.reference_frame + "'");
      }
      if ((ros::Time::now() - start).toSec() > timeout) {
        throw InvalidInputError("collect_point: no still window of " + std::to_string(duration) + " s within " +
                                std::to_string(timeout) + " s for '" + req.tip_frame + "' in '" + req.reference_frame +
                                "' (last problem: " + last_problem + ")");
      }
      const LookupResult r = graph_->tryLookup(req.reference_frame, req.tip_frame, 0.0, point, kDefaultConfidence);
      if (!r.ok()) {
        if (r.status == LookupStatus::UnknownFrame || r.status == LookupStatus::NotConnected ||
            r.status == LookupStatus::InvalidArgument) {
          throw InvalidInputError(r.message);
        }
        last_problem = r.message;
        window.clear();  // a gap in tracking breaks the still window
      } else if (r.stamp != last_stamp) {
        last_stamp = r.stamp;
        window.push_back(Sample{r.stamp, r.point.point.position, r.point.point.covariance});
        // Drop from the front while the window is still or longer than needed.
        auto spread = [&window](Vec3* mean) {
          *mean = Vec3::Zero();
          for (const Sample& s : window) *mean += s.x;
          *mean /= double(window.size());
          double ss = 0.0;
          for (const Sample& s : window) ss += (s.x - *mean).squaredNorm();
          return std::sqrt(ss / window.size());
        };
        Vec3 mean;
        while (window.size() > 1 && spread(&mean) > max_motion) window.erase(window.begin());
        while (window.size() > 2 && window.back().stamp - window[1].stamp >= duration) window.erase(window.begin());
        motion_rms = spread(&mean);
        last_problem = "moving (" + std::to_string(motion_rms * 1e3) + " mm RMS)";
        if (window.size() >= 3 && window.back().stamp - window.front().stamp >= duration) break;
      }
      ros::WallDuration(0.002).sleep();
    }
    if (!ros::ok()) throw InvalidInputError("collect_point: node shutting down");
    Vec3 mean = Vec3::Zero();
    Mat3 C = Mat3::Zero(), scatter = Mat3::Zero();
    for (const Sample& s : window) {
      mean += s.x;
      C += s.C;
    }
    const double n = double(window.size());
    mean /= n;
    C /= n;
    for (const Sample& s : window) scatter += (s.x - mean) * (s.x - mean).transpose();
    scatter /= (n - 1.0);
    // The per-sample covariance is dominated by errors that do not average out over a still window (tip
    // calibration, registration, slowly varying tracker bias), so it is kept whole; the scatter of the mean
    // adds the part that does.
    const Mat3 C_mean = C + scatter / n;
    res.point.header.frame_id = req.reference_frame;
    res.point.header.stamp = ros_conv::toRosTime(window.back().stamp);
    res.point.point = ros_conv::toPointMsg(mean);
    res.point_covariance = ros_conv::toArray9(C_mean);
    res.rms = rmsError(C_mean);
    res.motion_rms = motion_rms;
    res.samples = static_cast<uint32_t>(window.size());
    res.success = true;
    std::ostringstream msg;
    msg << "collected '" << req.tip_frame << "' in '" << req.reference_frame << "' over " << window.size()
        << " samples (" << (window.back().stamp - window.front().stamp) << " s), motion " << motion_rms * 1e3
        << " mm RMS, rms " << res.rms * 1e3 << " mm";
    res.message = msg.str();
  });
}

bool NavigationNode::onSetTransform(SetTransform::Request& req, SetTransform::Response& res) {
  return guarded("set_transform", res, [&] {
    requireFrameName(req.parent_frame, "parent_frame");
    requireFrameName(req.child_frame, "child_frame");
    const std::string what = "set_transform '" + req.parent_frame + "' -> '" + req.child_frame + "'";
    const ros_conv::RigidPose T = ros_conv::toRigid(req.transform, what, 1.0, 1e-3);  // SetTransform.srv: refused beyond 1e-3
    const Mat6 cov = ros_conv::toMat6(req.covariance);
    std::optional<Vec6> bounds;
    Vec6 b;
    for (int i = 0; i < 6; ++i) b[i] = req.bounds[i];
    if (!b.isZero(0.0)) bounds = b;
    const UncertainTransform Tpc = UncertainTransform::fromMessage(T.R, T.t, cov, bounds, scene_.bound_sigmas);
    CalibrationProvenance provenance;
    provenance.date = isoTimestampUtc();
    provenance.method = "set_transform";
    res.message = storeStaticEdge(req.parent_frame, req.child_frame, Tpc, bounds, provenance, req.store);
    res.success = true;
  });
}

bool NavigationNode::onListFrames(ListFrames::Request&, ListFrames::Response& res) {
  return guarded("list_frames", res, [&] {
    for (const FrameInfo& f : graph_->listFrames()) {
      surgnav::FrameStatus m;
      m.name = f.name;
      m.parent = f.parent;
      m.kind = f.kind == EdgeKind::Tracked ? m.KIND_TRACKED : f.kind == EdgeKind::Static ? m.KIND_STATIC : m.KIND_ROOT;
      if (const TrackedBodyConfig* body = scene_.findTrackedBody(f.name)) m.topic = body->topic;
      if (f.newest_stamp > 0.0) m.stamp = ros_conv::toRosTime(f.newest_stamp);
      m.age = f.kind == EdgeKind::Tracked ? (f.sample_count > 0 ? f.age : -1.0) : 0.0;
      m.valid = f.valid;
      m.status = f.kind != EdgeKind::Tracked ? "OK" : f.sample_count == 0 ? "NO_DATA" : f.valid ? "OK" : "STALE_OR_MISSING";
      {
        std::lock_guard<std::mutex> lock(calibration_mutex_);
        if (const CalibrationEntry* e = calibration_data_.find(f.name)) {
          m.persisted = true;
          m.source = e->provenance.method + " " + e->provenance.date;
        }
      }
      if (m.source.empty() && f.kind == EdgeKind::Static) m.source = "scene";
      res.frames.push_back(m);
    }
    res.success = true;
    res.message = std::to_string(res.frames.size()) + " frames";
  });
}

bool NavigationNode::onSaveCalibration(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  return guarded("save_calibration", res, [&] {
    res.message = saveCalibration();
    res.success = true;
  });
}

}  // namespace surgnav
