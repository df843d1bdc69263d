// The node's services: convert the request, call the session, fill the response. Every handler catches at its
// boundary: a failure answers success = false with the session's message (naming the frame, field or value); no call
// can crash the node. Writes carry the caller's id from the connection header (the audit names it).
#include <std_srvs/SetBool.h>
#include <std_srvs/Trigger.h>

#include "surgnav/CalibratePivot.h"
#include "surgnav/CalibrateHandEye.h"
#include "surgnav/CalibrateTimeOffset.h"
#include "surgnav/CalibrateUsProbe.h"
#include "surgnav/CaptureRelation.h"
#include "surgnav/CollectPoint.h"
#include "surgnav/ListFrames.h"
#include "surgnav/LookupPose.h"
#include "surgnav/RegisterPoints.h"
#include "surgnav/SetTransform.h"
#include "surgnav/VerifyPoint.h"
#include "surgnav/ros/conversions.h"
#include "surgnav/ros/navigation_node.h"

namespace surgnav {

namespace {

template <class Srv>
using Event = ros::ServiceEvent<typename Srv::Request, typename Srv::Response>;

/// The session's clock for its waits: ROS time (sim time under playback) and the wall clock.
class RosClock : public Clock {
 public:
  Stamp now() override { return ros_conv::toStamp(ros::Time::now()); }
  double wallSeconds() override { return ros::WallTime::now().toSec(); }
  bool sleep(double seconds) override {
    ros::WallDuration(seconds).sleep();
    return ros::ok();
  }
};

/// A service callback that runs `body(request, response, caller)`; any exception becomes success = false and its
/// message.
template <class Srv, class F>
boost::function<bool(Event<Srv>&)> guarded(const char* service, F body) {
  return [service, body](Event<Srv>& event) {
    auto& res = event.getResponse();
    try {
      body(event.getRequest(), res, event.getCallerName());
    } catch (const std::exception& e) {
      res.success = false;
      res.message = e.what();
      ROS_WARN_STREAM("surgnav: " << service << " refused: " << e.what());
    }
    return true;  // the service call itself succeeded; the answer says whether the request did
  };
}

}  // namespace

void NavigationNode::advertiseServices() {
  NavigationSession& s = *session_;
  auto add = [this](ros::NodeHandle& nh, const char* name, auto callback) {
    services_.push_back(nh.advertiseService(name, callback));
  };
  add(pnh_, "lookup", guarded<LookupPose>("lookup", [&s](const auto& req, auto& res, const std::string&) {
        ros_conv::fillLookupResponse(s.lookup(ros_conv::toRequest(req)), req.target_frame, req.source_frame, res);
      }));
  add(pnh_, "register_points", guarded<RegisterPoints>("register_points", [&s](const auto& req, auto& res, const std::string& caller) {
        ros_conv::fillResponse(s.registerPoints(ros_conv::toRequest(req), caller), res);
      }));
  add(pnh_, "calibrate_pivot", guarded<CalibratePivot>("calibrate_pivot", [&s](const auto& req, auto& res, const std::string& caller) {
        ros_conv::fillResponse(s.calibratePivot(ros_conv::toRequest(req), caller), res);
      }));
  add(pnh_, "calibrate_us_probe", guarded<CalibrateUsProbe>("calibrate_us_probe", [&s](const auto& req, auto& res, const std::string& caller) {
        ros_conv::fillResponse(s.calibrateUsProbe(ros_conv::toRequest(req), caller), res);
      }));
  add(pnh_, "calibrate_hand_eye", guarded<CalibrateHandEye>("calibrate_hand_eye", [&s](const auto& req, auto& res, const std::string& caller) {
        ros_conv::fillResponse(s.calibrateHandEye(ros_conv::toRequest(req), caller), res);
      }));
  add(pnh_, "set_transform", guarded<SetTransform>("set_transform", [&s](const auto& req, auto& res, const std::string& caller) {
        const std::string what = "set_transform '" + req.parent_frame + "' -> '" + req.child_frame + "'";
        // SetTransform.srv: a quaternion off unit by more than 1e-3 is refused.
        res.message = s.setTransform(ros_conv::toStaticEdge(req.parent_frame, req.child_frame, req.transform,
                                                            req.covariance, req.bounds, what, 1e-3),
                                     req.store, caller);
        res.success = true;
      }));
  add(pnh_, "list_frames", guarded<ListFrames>("list_frames", [&s](const auto&, auto& res, const std::string&) {
        ros_conv::fillResponse(s.listFrames(), res);
      }));
  add(pnh_, "save_calibration", guarded<std_srvs::Trigger>("save_calibration", [&s](const auto&, auto& res, const std::string& caller) {
        res.message = s.saveCalibration(caller);
        res.success = true;
      }));
  add(pnh_, "lock", guarded<std_srvs::SetBool>("lock", [&s](const auto& req, auto& res, const std::string& caller) {
        res.message = s.setLocked(req.data, caller);
        res.success = true;
      }));
  // The waits, on their own queue.
  add(long_pnh_, "collect_point", guarded<CollectPoint>("collect_point", [&s](const auto& req, auto& res, const std::string&) {
        RosClock clock;
        ros_conv::fillResponse(s.collectPoint(ros_conv::toRequest(req), clock), req.reference_frame, res);
      }));
  add(long_pnh_, "verify_point", guarded<VerifyPoint>("verify_point", [&s](const auto& req, auto& res, const std::string&) {
        RosClock clock;
        ros_conv::fillResponse(s.verifyPoint(ros_conv::toRequest(req), clock), req.image_frame, res);
      }));
  add(long_pnh_, "calibrate_time_offset", guarded<CalibrateTimeOffset>("calibrate_time_offset", [&s](const auto& req, auto& res, const std::string& caller) {
        RosClock clock;
        ros_conv::fillResponse(s.calibrateTimeOffset(ros_conv::toRequest(req), caller, clock), res);
      }));
  add(long_pnh_, "capture_relation", guarded<CaptureRelation>("capture_relation", [&s](const auto& req, auto& res, const std::string& caller) {
        RosClock clock;
        ros_conv::fillResponse(s.captureRelation(ros_conv::toRequest(req), caller, clock), res);
      }));
}

}  // namespace surgnav
