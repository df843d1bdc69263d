// rostest node_watch.test: the watch pointer_tip_in_ct follows tracker poses published by the test.
// Every valid ErrorBound equals the core's answer (a reference FrameGraph fed the same samples); the stream
// turns invalid (STALE) when the pointer stops, MISSING on a NaN pose, valid again when data returns;
// rejected inputs (wrong frame_id, zero quaternion) leave no trace; ~<watch>/pose and /tf agree with lookup.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <map>
#include <set>
#include <sstream>

#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include "rostest_helpers.h"
#include "surgnav/ErrorBound.h"

using namespace surgnav_test;

namespace {

struct Received {
  surgnav::ErrorBound msg;
  ros::WallTime at;
};

class NodeWatch : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = loadTestScene();
    graph_ = referenceGraph(scene_);
    const surgnav::WatchConfig* w = nullptr;
    for (const auto& c : scene_.watches) {
      if (c.name == "pointer_tip_in_ct") w = &c;
    }
    ASSERT_NE(w, nullptr);
    watch_ = *w;
    pr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/test_tracker/patient_ref/pose", 100);
    ptr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/test_tracker/pointer/pose", 100);
    eb_sub_ = nh_.subscribe<surgnav::ErrorBound>("/surgnav/error_bounds", 1000,
                                                 [this](const surgnav::ErrorBound::ConstPtr& m) {
                                                   std::lock_guard<std::mutex> lock(mutex_);
                                                   bounds_.push_back(Received{*m, ros::WallTime::now()});
                                                   cv_.notify_all();
                                                 });
    pose_sub_ = nh_.subscribe<geometry_msgs::PoseWithCovarianceStamped>(
        "/surgnav/pointer_tip_in_ct/pose", 1000, [this](const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex_);
          poses_.push_back(*m);
        });
    ASSERT_TRUE(ros::service::waitForService("/surgnav/lookup", ros::Duration(30.0)));
    ASSERT_TRUE(waitUntil([&] {
      return pr_pub_.getNumSubscribers() > 0 && ptr_pub_.getNumSubscribers() > 0 && eb_sub_.getNumPublishers() > 0 &&
             pose_sub_.getNumPublishers() > 0;
    }, 10.0)) << "the node did not connect to the test's topics";
  }

  // The spinner's threads may be inside a callback when a test ends: stop the subscriptions (shutdown waits for a
  // running callback) before the vectors and the mutex they touch are destroyed (members go in reverse order).
  void TearDown() override {
    eb_sub_.shutdown();
    pose_sub_.shutdown();
  }

  /// Waits (polling a predicate, bounded) for the node's answer; false on timeout.
  bool waitUntil(const std::function<bool()>& done, double timeout) {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout);
    std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
    while (ros::WallTime::now() < end) {
      if (done()) return true;
      lock.lock();
      cv_.wait_for(lock, std::chrono::milliseconds(5));
      lock.unlock();
    }
    return done();
  }

  std::vector<Received> boundsSince(std::size_t from) {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::vector<Received>(bounds_.begin() + std::min(from, bounds_.size()), bounds_.end());
  }
  std::size_t boundCount() {
    std::lock_guard<std::mutex> lock(mutex_);
    return bounds_.size();
  }

  // Ground-truth motion of the two bodies.
  static void truth(double s, Mat3& R_pr, Vec3& t_pr, Mat3& R_ptr, Vec3& t_ptr) {
    R_pr = rot(Vec3(0.0, 0.0, 1.0), 0.1 + 0.02 * std::sin(2.0 * s)) * rot(Vec3::UnitX(), 0.05);
    t_pr = Vec3(0.1, 0.02 * std::sin(1.5 * s), -1.0);
    R_ptr = rot(Vec3(1.0, 1.0, 0.0), 0.3 + 0.2 * std::sin(3.0 * s)) * rot(Vec3::UnitZ(), 0.5 * s);
    t_ptr = Vec3(0.05 + 0.03 * std::cos(2.0 * s), -0.05, -0.9 + 0.01 * s);
  }

  enum class PointerMode { Normal, Stopped, NaN, WrongFrame, ZeroQuaternion };

  /// One tracker cycle at stamp `stamp`: patient_ref always, the pointer according to `mode`. Accepted samples
  /// also go into the reference graph.
  void publishCycle(const ros::Time& stamp, PointerMode mode) {
    const double s = (stamp - t0_).toSec();
    Mat3 R_pr, R_ptr;
    Vec3 t_pr, t_ptr;
    truth(s, R_pr, t_pr, R_ptr, t_ptr);
    geometry_msgs::PoseStamped pr = poseStamped("tracker", stamp, R_pr, t_pr);
    geometry_msgs::PoseStamped ptr = poseStamped("tracker", stamp, R_ptr, t_ptr);
    auto feed = [&](const std::string& body, const geometry_msgs::PoseStamped& m) {
      const auto T = asNodeReadsIt(m.pose);
      graph_->addTrackedSample(body, ns(stamp), T.R, T.t);
    };
    feed("patient_ref", pr);
    switch (mode) {
      case PointerMode::Normal:
        feed("pointer", ptr);
        ptr_pub_.publish(ptr);
        break;
      case PointerMode::Stopped:
        break;
      case PointerMode::NaN:
        ptr.pose.position.x = std::nan("");
        ptr_pub_.publish(ptr);
        graph_->markMissing("pointer", ns(stamp));
        break;
      case PointerMode::WrongFrame:
        ptr.header.frame_id = "camera";
        ptr.pose.position.x += 0.5;  // would show in the stream if accepted
        ptr_pub_.publish(ptr);
        rejected_stamps_.insert(stamp.toNSec());
        break;
      case PointerMode::ZeroQuaternion:
        ptr.pose.orientation = geometry_msgs::Quaternion();
        ptr.pose.orientation.w = 0.0;
        ptr_pub_.publish(ptr);
        rejected_stamps_.insert(stamp.toNSec());
        break;
    }
    // patient_ref after the pointer: the watch is evaluated once both have this stamp.
    pr_pub_.publish(pr);
    published_stamps_.insert(stamp.toNSec());
  }

  /// Publishes cycles at 50 Hz for `duration` s; `mode_of(i)` gives the pointer's mode at cycle i.
  ros::Time publishFor(double duration, const std::function<PointerMode(int)>& mode_of) {
    ros::WallRate rate(50.0);
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(duration);
    ros::Time last;
    for (int i = 0; ros::WallTime::now() < end; ++i) {
      last = ros::Time::now();
      publishCycle(last, mode_of(i));
      rate.sleep();
    }
    return last;
  }

  // The node carries stamps as integer nanoseconds (surgnav::Stamp) from the tracker message to the ErrorBound:
  // stamps are compared for equality, and the reference graph is fed and queried at the same nanoseconds.
  static surgnav::Stamp ns(const ros::Time& t) { return surgnav::Stamp::fromNs(static_cast<std::int64_t>(t.toNSec())); }
  static bool same(const ros::Time& a, const ros::Time& b) { return a.toNSec() == b.toNSec(); }
  static bool published(const std::set<std::uint64_t>& stamps, const ros::Time& t) { return stamps.count(t.toNSec()) > 0; }

  static std::string describe(const std::vector<Received>& v) {
    std::ostringstream o;
    o << v.size() << " bounds";
    for (std::size_t i = v.size() > 5 ? v.size() - 5 : 0; i < v.size(); ++i) {
      o << "\n  " << v[i].msg.header.stamp << " valid " << int(v[i].msg.valid) << " " << v[i].msg.status << " "
        << v[i].msg.message;
    }
    return o.str();
  }

  /// A valid ErrorBound equals the core's answer at its stamp.
  void expectMatchesCore(const surgnav::ErrorBound& m) {
    ASSERT_TRUE(m.valid);
    EXPECT_EQ(m.status, "OK");
    EXPECT_EQ(m.name, "pointer_tip_in_ct");
    EXPECT_EQ(m.header.frame_id, "ct");
    EXPECT_EQ(m.target_frame, "ct");
    EXPECT_EQ(m.source_frame, "pointer_tip");
    const surgnav::LookupResult r =
        graph_->tryLookup("ct", "pointer_tip", ns(m.header.stamp), watch_.point, watch_.confidence);
    ASSERT_TRUE(r.ok()) << r.message;
    const surgnav::UncertainTransform& T = r.T_target_source;
    expectTransformNear(m.transform, T.rotation(), T.translation(), 1e-9, "ErrorBound transform");
    expectArrayNear(m.pose_covariance, T.messageCovariance(), 1e-12, "pose_covariance");
    expectVecNear(m.point.x, m.point.y, m.point.z, r.point.point.position, 1e-9, "point");
    expectArrayNear(m.point_covariance, r.point.point.covariance, 1e-12, "point_covariance");
    EXPECT_NEAR(m.rms, r.point.position.rms, 1e-9);
    EXPECT_NEAR(m.bound, r.point.position.bound, 1e-9);
    EXPECT_NEAR(m.worst_case, r.point.position.worst_case, 1e-9);
    EXPECT_NEAR(m.rotation_rms, r.point.orientation.rms, 1e-9);
    EXPECT_NEAR(m.rotation_bound, r.point.orientation.bound, 1e-9);
    EXPECT_NEAR(m.rotation_worst_case, r.point.orientation.worst_case, 1e-9);
    EXPECT_NEAR(m.confidence, watch_.confidence, 1e-12);
    EXPECT_EQ(m.path, (std::vector<std::string>{"ct", "patient_ref", "tracker", "pointer", "pointer_tip"}));
  }

  ros::NodeHandle nh_;
  surgnav::SceneConfig scene_;
  surgnav::WatchConfig watch_;
  std::unique_ptr<surgnav::FrameGraph> graph_;
  ros::Publisher pr_pub_, ptr_pub_;
  ros::Subscriber eb_sub_, pose_sub_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<Received> bounds_;
  std::vector<geometry_msgs::PoseWithCovarianceStamped> poses_;
  std::set<std::uint64_t> published_stamps_, rejected_stamps_;  // ns
  ros::Time t0_ = ros::Time::now();
};

TEST_F(NodeWatch, StreamFollowsTrackerAndReportsStaleMissing) {
  const double max_age = scene_.findTrackedBody("pointer")->max_age;
  tf2_ros::Buffer tf_buffer;
  tf2_ros::TransformListener tf_listener(tf_buffer);

  // 1. Both bodies at 50 Hz: a valid stream equal to the core's answers.
  std::size_t mark = boundCount();
  const ros::Time last1 = publishFor(1.0, [](int) { return PointerMode::Normal; });
  ASSERT_TRUE(waitUntil([&] {
    for (const auto& b : boundsSince(mark)) if (b.msg.valid && same(b.msg.header.stamp, last1)) return true;
    return false;
  }, 2.0)) << "no ErrorBound at the last published stamp; " << describe(boundsSince(mark));
  std::vector<Received> phase1 = boundsSince(mark);
  std::size_t valid1 = 0;
  for (const auto& b : phase1) {
    if (!b.msg.valid) continue;  // before the first pair arrived the chain may be NO_DATA
    ++valid1;
    EXPECT_TRUE(published(published_stamps_, b.msg.header.stamp))
        << "ErrorBound at " << b.msg.header.stamp << ", not the nanosecond stamp of a tracker message";
    expectMatchesCore(b.msg);
  }
  EXPECT_GE(valid1, 30u) << "the stream does not follow the 50 Hz tracker";  // ~50 published; slack for a loaded CI
  const ros::Time phase1_stamp = last1 - ros::Duration(0.5);  // a stamp in the middle of phase 1
  ros::Time probe;
  for (const auto& b : phase1) {
    if (b.msg.valid && b.msg.header.stamp <= phase1_stamp) probe = b.msg.header.stamp;
  }
  ASSERT_FALSE(probe.isZero());

  // 2. The pointer stops: within max_age + 0.2 s an invalid STALE bound naming the pointer.
  mark = boundCount();
  const ros::WallTime stop_at = ros::WallTime::now();
  publishFor(max_age + 0.4, [](int) { return PointerMode::Stopped; });
  {
    const std::vector<Received> phase2 = boundsSince(mark);
    const Received* stale = nullptr;
    for (const auto& b : phase2) {
      if (!b.msg.valid) {
        stale = &b;
        break;
      }
      expectMatchesCore(b.msg);  // before it goes stale
    }
    ASSERT_NE(stale, nullptr) << "no invalid ErrorBound after the pointer stopped";
    EXPECT_EQ(stale->msg.status, "STALE") << stale->msg.message;
    EXPECT_TRUE(contains(stale->msg.message, "pointer")) << stale->msg.message;
    EXPECT_LE((stale->at - stop_at).toSec(), max_age + 0.2);
    EXPECT_EQ(stale->msg.rms, 0.0);
    for (const auto& b : phase2) {
      if (&b > stale) {
        EXPECT_FALSE(b.msg.valid) << "valid while the pointer is stale";
      }
    }
  }

  // 3. It resumes: valid again, values equal to the core's.
  mark = boundCount();
  const ros::Time last3 = publishFor(0.4, [](int) { return PointerMode::Normal; });
  ASSERT_TRUE(waitUntil([&] {
    for (const auto& b : boundsSince(mark)) if (b.msg.valid && same(b.msg.header.stamp, last3)) return true;
    return false;
  }, 2.0)) << "the stream did not become valid again";
  for (const auto& b : boundsSince(mark)) if (b.msg.valid) expectMatchesCore(b.msg);

  // 4. A NaN pose (the tracker lost the pointer): MISSING, then valid when it returns.
  mark = boundCount();
  publishFor(0.1, [](int i) { return i == 0 ? PointerMode::NaN : PointerMode::Stopped; });
  const ros::Time last4 = publishFor(0.4, [](int) { return PointerMode::Normal; });
  ASSERT_TRUE(waitUntil([&] {
    for (const auto& b : boundsSince(mark)) if (b.msg.valid && same(b.msg.header.stamp, last4)) return true;
    return false;
  }, 2.0));
  {
    const std::vector<Received> phase4 = boundsSince(mark);
    const Received* missing = nullptr;
    for (const auto& b : phase4) {
      if (!b.msg.valid) {
        missing = &b;
        break;
      }
    }
    ASSERT_NE(missing, nullptr) << "no invalid ErrorBound after a NaN pose";
    EXPECT_EQ(missing->msg.status, "MISSING") << missing->msg.message;
    EXPECT_TRUE(contains(missing->msg.message, "pointer")) << missing->msg.message;
    for (const auto& b : phase4) if (b.msg.valid) expectMatchesCore(b.msg);
  }

  // 5. Rejected inputs (wrong frame_id, zero quaternion) do not change the stream.
  mark = boundCount();
  publishFor(0.6, [](int i) {
    return i % 4 == 1 ? PointerMode::WrongFrame : i % 4 == 3 ? PointerMode::ZeroQuaternion : PointerMode::Normal;
  });
  const ros::Time last5 = publishFor(0.1, [](int) { return PointerMode::Normal; });
  ASSERT_TRUE(waitUntil([&] {
    for (const auto& b : boundsSince(mark)) if (same(b.msg.header.stamp, last5)) return true;
    return false;
  }, 2.0));
  ASSERT_FALSE(rejected_stamps_.empty());
  for (const auto& b : boundsSince(mark)) {
    EXPECT_TRUE(b.msg.valid) << "rejected inputs made the stream invalid: " << b.msg.status << " " << b.msg.message;
    // A bound may carry a rejected cycle's stamp (patient_ref's sample there, the pointer interpolated between
    // its accepted neighbours when the next pointer sample arrives first); its values must then still be the
    // core's, which never saw the rejected sample (offset by 0.5 m: any use of it would show).
    if (b.msg.valid) expectMatchesCore(b.msg);
  }

  // 6. ~pointer_tip_in_ct/pose and /tf agree with lookup at the same stamp.
  geometry_msgs::PoseWithCovarianceStamped pose;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& p : poses_) {
      if (same(p.header.stamp, probe)) pose = p;
    }
  }
  ASSERT_TRUE(same(pose.header.stamp, probe)) << "no ~pointer_tip_in_ct/pose at a valid ErrorBound's stamp";
  EXPECT_EQ(pose.header.frame_id, "ct");
  surgnav::LookupPose srv;
  srv.request.target_frame = "ct";
  srv.request.source_frame = "pointer_tip";
  srv.request.stamp = probe;
  ASSERT_TRUE(ros::service::call("/surgnav/lookup", srv));
  ASSERT_TRUE(srv.response.success) << srv.response.message;
  EXPECT_TRUE(same(srv.response.transform.header.stamp, probe));
  const geometry_msgs::Transform& L = srv.response.transform.transform;
  const Mat3 R_lookup = rotationOf(L.rotation);
  const Vec3 t_lookup(L.translation.x, L.translation.y, L.translation.z);
  expectVecNear(pose.pose.pose.position.x, pose.pose.pose.position.y, pose.pose.pose.position.z, t_lookup, 1e-9,
                "pose vs lookup");
  EXPECT_NEAR((rotationOf(pose.pose.pose.orientation) - R_lookup).cwiseAbs().maxCoeff(), 0.0, 1e-9);
  for (int i = 0; i < 36; ++i) EXPECT_NEAR(pose.pose.covariance[i], srv.response.covariance[i], 1e-15) << i;
  // Lookup at a past stamp equals the core too.
  const surgnav::LookupResult r = graph_->tryLookup("ct", "pointer_tip", ns(probe));
  ASSERT_TRUE(r.ok()) << r.message;
  expectLookupEquals(srv.response, r.T_target_source, Vec3::Zero(), 0.95);

  // tf2 keeps nanosecond stamps: query it at the published stamp itself.
  ASSERT_TRUE(published(published_stamps_, probe));
  const ros::Time probe_ns = probe;
  std::string tf_error;
  ASSERT_TRUE(tf_buffer.canTransform("ct", "pointer_tip", probe_ns, ros::Duration(3.0), &tf_error)) << tf_error;
  const geometry_msgs::TransformStamped tf = tf_buffer.lookupTransform("ct", "pointer_tip", probe_ns);
  expectTransformNear(tf.transform, R_lookup, t_lookup, 1e-9, "tf vs lookup");
  // The tracked edges on /tf carry the published stamps; the static ones are on /tf_static.
  const geometry_msgs::TransformStamped tf_ptr = tf_buffer.lookupTransform("tracker", "pointer", probe_ns);
  EXPECT_EQ(tf_ptr.header.stamp, probe_ns);
  Mat3 R_pr, R_ptr;
  Vec3 t_pr, t_ptr;
  truth((probe_ns - t0_).toSec(), R_pr, t_pr, R_ptr, t_ptr);
  expectTransformNear(tf_ptr.transform, R_ptr, t_ptr, 1e-9, "tf tracker->pointer");
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "node_watch_test");
  testing::InitGoogleTest(&argc, argv);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  return RUN_ALL_TESTS();
}
