// rostest node_live.test: live collections from a tracker stream published by the test.
// - calibrate_pivot START / STOP_AND_SOLVE over a pivoting pointer (tip fixed, +-30 deg, seeded noise): the
//   tip offset matches the truth; with store the new tip edge is used by lookup.
// - collect_point with a still pointer: the averaged tip in patient_ref equals the core's answer; with a moving
//   pointer it fails naming the motion.
#include <cstdio>
#include <future>
#include <random>

#include "rostest_helpers.h"
#include "surgnav/CalibratePivot.h"
#include "surgnav/CollectPoint.h"

using namespace surgnav_test;

namespace {

class NodeLive : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = loadTestScene();
    pr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/test_tracker/patient_ref/pose", 100);
    ptr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/test_tracker/pointer/pose", 100);
    for (const char* s : {"lookup", "calibrate_pivot", "collect_point"}) {
      ASSERT_TRUE(ros::service::waitForService(std::string("/surgnav/") + s, ros::Duration(30.0)));
    }
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(10.0);
    while ((pr_pub_.getNumSubscribers() == 0 || ptr_pub_.getNumSubscribers() == 0) && ros::WallTime::now() < end) {
      ros::WallDuration(0.01).sleep();
    }
    ASSERT_GT(pr_pub_.getNumSubscribers(), 0u);
    ASSERT_GT(ptr_pub_.getNumSubscribers(), 0u);
  }

  /// Publishes patient_ref (fixed pose) and the pointer pose given by `pointer(s)` at 50 Hz until `done()` or
  /// `max_duration` s.
  void publishUntil(const std::function<void(double, Mat3&, Vec3&)>& pointer, const std::function<bool()>& done,
                    double max_duration) {
    ros::WallRate rate(50.0);
    const ros::WallTime start = ros::WallTime::now();
    while (!done() && (ros::WallTime::now() - start).toSec() < max_duration) {
      const ros::Time stamp = ros::Time::now();
      Mat3 R;
      Vec3 t;
      pointer((ros::WallTime::now() - start).toSec(), R, t);
      ptr_pub_.publish(poseStamped("tracker", stamp, R, t));
      pr_pub_.publish(poseStamped("tracker", stamp, R_pr_, t_pr_));
      rate.sleep();
    }
  }

  ros::NodeHandle nh_;
  surgnav::SceneConfig scene_;
  ros::Publisher pr_pub_, ptr_pub_;
  const Mat3 R_pr_ = rot(Vec3(0.2, 0.1, 1.0), 0.4);
  const Vec3 t_pr_ = Vec3(0.1, -0.05, -1.1);
};

TEST_F(NodeLive, LivePivotCollection) {
  const Vec3 tip(0.004, -0.003, -0.155), pivot(0.02, 0.03, -0.95);
  surgnav::CalibratePivot srv;
  srv.request.tool_frame = "pointer";
  srv.request.tip_frame = "pointer_tip_cal";
  srv.request.action = surgnav::CalibratePivot::Request::START;
  ASSERT_TRUE(ros::service::call("/surgnav/calibrate_pivot", srv));
  ASSERT_TRUE(srv.response.success) << srv.response.message;
  EXPECT_EQ(srv.response.poses_used, 0u);

  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 0.05e-3);
  const double deg30 = 30.0 * M_PI / 180.0;
  int published = 0;
  publishUntil([&](double s, Mat3& R, Vec3& t) {
    // The tool sweeps a cone about its tip: +-30 deg about x and y, and spins about its axis.
    R = rot(Vec3::UnitX(), deg30 * std::sin(2.0 * M_PI * 0.7 * s)) * rot(Vec3::UnitY(), deg30 * std::cos(2.0 * M_PI * 0.5 * s)) *
        rot(Vec3::UnitZ(), 0.8 * s);
    t = pivot - R * tip + Vec3(noise(rng), noise(rng), noise(rng));
    ++published;
  }, [] { return false; }, 2.0);

  srv.request.action = surgnav::CalibratePivot::Request::STOP_AND_SOLVE;
  srv.request.reject_outliers = true;
  srv.request.store = true;
  ASSERT_TRUE(ros::service::call("/surgnav/calibrate_pivot", srv));
  const surgnav::CalibratePivot::Response& res = srv.response;
  ASSERT_TRUE(res.success) << res.message;
  const Vec3 tip_est(res.tip_offset.x, res.tip_offset.y, res.tip_offset.z);
  const Vec3 pivot_est(res.pivot_point.x, res.pivot_point.y, res.pivot_point.z);
  EXPECT_LT((tip_est - tip).norm(), 0.3e-3) << "tip offset " << tip_est.transpose() << " vs truth " << tip.transpose();
  EXPECT_LT((pivot_est - pivot).norm(), 0.3e-3);
  EXPECT_GE(int(res.poses_used + res.poses_rejected), published - 5) << "live collection lost poses";
  EXPECT_LE(int(res.poses_used + res.poses_rejected), published);
  EXPECT_LT(res.residual_rms, 0.3e-3);
  EXPECT_GT(res.angular_spread, 15.0 * M_PI / 180.0);
  EXPECT_TRUE(res.stored) << res.message;

  // The stored tip edge is used by lookup.
  surgnav::LookupPose lk;
  lk.request.target_frame = "pointer";
  lk.request.source_frame = "pointer_tip_cal";
  ASSERT_TRUE(ros::service::call("/surgnav/lookup", lk));
  ASSERT_TRUE(lk.response.success) << lk.response.message;
  expectTransformNear(lk.response.transform.transform, Mat3::Identity(), tip_est, 1e-12, "stored tip");

  // The collection ended: a second STOP_AND_SOLVE is refused.
  ASSERT_TRUE(ros::service::call("/surgnav/calibrate_pivot", srv));
  EXPECT_FALSE(srv.response.success);
  EXPECT_TRUE(contains(srv.response.message, "START")) << srv.response.message;
}

TEST_F(NodeLive, LivePivotCancel) {
  surgnav::CalibratePivot srv;
  srv.request.tool_frame = "pointer";
  srv.request.action = surgnav::CalibratePivot::Request::START;
  ASSERT_TRUE(ros::service::call("/surgnav/calibrate_pivot", srv));
  ASSERT_TRUE(srv.response.success) << srv.response.message;
  publishUntil([](double, Mat3& R, Vec3& t) { R = Mat3::Identity(); t = Vec3(0.0, 0.0, -1.0); },
               [] { return false; }, 0.2);
  srv.request.action = surgnav::CalibratePivot::Request::CANCEL;
  ASSERT_TRUE(ros::service::call("/surgnav/calibrate_pivot", srv));
  EXPECT_TRUE(srv.response.success) << srv.response.message;
  EXPECT_TRUE(contains(srv.response.message, "cancelled")) << srv.response.message;
}

TEST_F(NodeLive, CollectPointStillPointerEqualsCore) {
  const Mat3 R_ptr = rot(Vec3(1.0, -0.5, 0.2), 0.6);
  const Vec3 t_ptr(0.05, 0.02, -1.0);
  surgnav::CollectPoint srv;
  srv.request.tip_frame = "pointer_tip";
  srv.request.reference_frame = "patient_ref";
  srv.request.duration = 0.5;
  srv.request.timeout = 3.0;
  std::future<bool> call = std::async(std::launch::async, [&] { return ros::service::call("/surgnav/collect_point", srv); });
  publishUntil([&](double, Mat3& R, Vec3& t) { R = R_ptr; t = t_ptr; },
               [&] { return call.wait_for(std::chrono::seconds(0)) == std::future_status::ready; }, 5.0);
  ASSERT_TRUE(call.get());
  const surgnav::CollectPoint::Response& res = srv.response;
  ASSERT_TRUE(res.success) << res.message;

  // The core's answer: the tip in patient_ref through the same chain (still pointer: every sample equal).
  auto graph = referenceGraph(scene_);
  const auto pr = asNodeReadsIt(surgnav::ros_conv::toPoseMsg(R_pr_, t_pr_));
  const auto ptr = asNodeReadsIt(surgnav::ros_conv::toPoseMsg(R_ptr, t_ptr));
  graph->addTrackedSample("patient_ref", 1.0, pr.R, pr.t);
  graph->addTrackedSample("pointer", 1.0, ptr.R, ptr.t);
  const surgnav::LookupResult r = graph->tryLookup("patient_ref", "pointer_tip", 1.0);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_EQ(res.point.header.frame_id, "patient_ref");
  expectVecNear(res.point.point.x, res.point.point.y, res.point.point.z, r.point.point.position, 1e-9, "collected point");
  expectArrayNear(res.point_covariance, r.point.point.covariance, 1e-13, "collected covariance");
  EXPECT_NEAR(res.rms, r.point.position.rms, 1e-9);
  EXPECT_NEAR(res.motion_rms, 0.0, 1e-9);
  EXPECT_GE(res.samples, 20u);  // 0.5 s at 50 Hz
  // The truth, independently: T_pr^-1 T_ptr tip.
  const Vec3 tip = scene_.findStaticEdge("pointer_tip")->translation();
  expectVecNear(res.point.point.x, res.point.point.y, res.point.point.z,
                R_pr_.transpose() * (R_ptr * tip + t_ptr - t_pr_), 1e-9, "collected point vs truth");
}

TEST_F(NodeLive, CollectPointMovingPointerFails) {
  surgnav::CollectPoint srv;
  srv.request.tip_frame = "pointer_tip";
  srv.request.reference_frame = "patient_ref";
  srv.request.duration = 0.3;
  srv.request.timeout = 1.0;
  std::future<bool> call = std::async(std::launch::async, [&] { return ros::service::call("/surgnav/collect_point", srv); });
  publishUntil([](double s, Mat3& R, Vec3& t) { R = rot(Vec3::UnitZ(), 0.5 * s); t = Vec3(0.05 * s, 0.0, -1.0); },  // 5 cm/s
               [&] { return call.wait_for(std::chrono::seconds(0)) == std::future_status::ready; }, 5.0);
  ASSERT_TRUE(call.get());
  EXPECT_FALSE(srv.response.success);
  EXPECT_TRUE(contains(srv.response.message, "moving") || contains(srv.response.message, "still"))
      << srv.response.message;
  EXPECT_TRUE(contains(srv.response.message, "pointer_tip")) << srv.response.message;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "node_live_test");
  testing::InitGoogleTest(&argc, argv);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int rc = RUN_ALL_TESTS();
  std::string path;  // the node's private calibration file (the pivot test stores into it)
  if (ros::param::get("/surgnav/calibration_file", path) && !path.empty()) {
    std::remove(path.c_str());
    std::remove((path + ".bak").c_str());
  }
  return rc;
}
