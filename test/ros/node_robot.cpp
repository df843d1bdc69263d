// rostest node_robot.test: surgnav_node on config/robot_us_scene.yaml, the test publishing the arm's JointState.
// ~lookup of the probe tip (and of the image point) in the tracker equals the core's KinematicChain::transform
// composed with the base edge, at a reading's stamp and between two; the watch's ErrorBound equals the core's
// point report; /tf carries every link as robot_state_publisher would; a reading without a joint or with a NaN makes
// the chain MISSING (named) until a complete one; mismatched lengths and duplicate names are rejected and counted
// in /diagnostics "surgnav: chain arm".
#include <cmath>
#include <condition_variable>
#include <functional>
#include <map>
#include <mutex>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <sensor_msgs/JointState.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include "rostest_helpers.h"
#include "surgnav/ErrorBound.h"

using namespace surgnav_test;

namespace {

const std::string kNode = "/surgnav_robot";
const std::vector<std::string> kJoints = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};

/// A joint configuration near the scene's sweep (rad), varying with s.
std::vector<double> jointValues(double s) {
  const double home[6] = {-0.2212, -1.5774, 1.6952, -1.3806, -1.3093, 0.627};
  std::vector<double> q(6);
  for (int i = 0; i < 6; ++i) q[i] = home[i] + 0.1 * std::sin(0.7 * s + i);
  return q;
}

struct Reading {
  ros::Time stamp;
  std::vector<double> q;  // kJoints order
};

class NodeRobot : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = surgnav::loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/robot_us_scene.yaml");
    ASSERT_EQ(scene_.kinematic_chains.size(), 1u);
    chain_ = scene_.kinematic_chains[0].chain;
    watch_ = *scene_.findWatch("us_point_in_tracker");
    js_pub_ = nh_.advertise<sensor_msgs::JointState>("/arm/joint_states", 100);
    tf_sub_ = nh_.subscribe<tf2_msgs::TFMessage>("/tf", 1000, [this](const tf2_msgs::TFMessage::ConstPtr& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      for (const auto& t : m->transforms) tf_[{t.child_frame_id, t.header.stamp.toNSec()}] = t;
      cv_.notify_all();
    });
    diag_sub_ = nh_.subscribe<diagnostic_msgs::DiagnosticArray>(
        "/diagnostics", 100, [this](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex_);
          for (const auto& s : m->status) {
            if (s.name != "surgnav: chain arm") continue;
            chain_diag_.clear();
            for (const auto& kv : s.values) chain_diag_[kv.key] = kv.value;
            ++diag_count_;
          }
          cv_.notify_all();
        });
    eb_sub_ = nh_.subscribe<surgnav::ErrorBound>(kNode + "/error_bounds", 1000,
                                                 [this](const surgnav::ErrorBound::ConstPtr& m) {
                                                   std::lock_guard<std::mutex> lock(mutex_);
                                                   if (m->name == watch_.name) bounds_.push_back(*m);
                                                   cv_.notify_all();
                                                 });
    ASSERT_TRUE(ros::service::waitForService(kNode + "/lookup", ros::Duration(30.0)));
    lookup_ = nh_.serviceClient<surgnav::LookupPose>(kNode + "/lookup", true);
    ASSERT_TRUE(waitUntil([&] {
      return js_pub_.getNumSubscribers() > 0 && tf_sub_.getNumPublishers() > 0 && eb_sub_.getNumPublishers() > 0 &&
             diag_sub_.getNumPublishers() > 0;
    }, 10.0)) << "the node did not connect to the test's topics";
  }

  // The spinner's threads may be inside a callback when a test ends: stop the subscriptions (shutdown waits for a
  // running callback) before the maps and the mutex they touch are destroyed (members go in reverse order).
  void TearDown() override {
    tf_sub_.shutdown();
    diag_sub_.shutdown();
    eb_sub_.shutdown();
  }

  /// Waits (bounded) for a predicate over the received messages; false on timeout.
  bool waitUntil(const std::function<bool()>& done, double timeout) {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout);
    while (ros::WallTime::now() < end) {
      if (done()) return true;
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::milliseconds(5));
    }
    return done();
  }

  /// Publishes one reading, the joints in another order than the chain's and with a joint not on it (as a
  /// driver of a robot with a gripper would).
  Reading publish(double s, const std::function<void(sensor_msgs::JointState&)>& edit = nullptr) {
    Reading r{ros::Time::now(), jointValues(s)};
    sensor_msgs::JointState m;
    m.header.stamp = r.stamp;
    m.name = {"gripper_joint"};
    m.position = {0.02};
    for (int i = 5; i >= 0; --i) {
      m.name.push_back(kJoints[i]);
      m.position.push_back(r.q[i]);
    }
    if (edit) edit(m);
    js_pub_.publish(m);
    return r;
  }

  surgnav::LookupPose::Response lookup(const std::string& target, const std::string& source, const ros::Time& stamp,
                                       const Vec3& point = Vec3::Zero()) {
    surgnav::LookupPose srv;
    srv.request.target_frame = target;
    srv.request.source_frame = source;
    srv.request.stamp = stamp;
    srv.request.point.x = point.x();
    srv.request.point.y = point.y();
    srv.request.point.z = point.z();
    srv.request.confidence = 0.95;
    EXPECT_TRUE(lookup_.call(srv));
    return srv.response;
  }

  /// Polls ~lookup of the probe tip at `stamp` until its status is `status` (the node has the reading); the last
  /// answer. Explicit stamps: a reading's answer does not depend on how late the test asks (max_age).
  surgnav::LookupPose::Response waitForStatus(const std::string& status, const ros::Time& stamp) {
    surgnav::LookupPose::Response res;
    waitUntil([&] {
      res = lookup("tracker", "probe_tip", stamp);
      return res.status == status;
    }, 5.0);
    return res;
  }

  /// Polls ~lookup at a reading's stamp until the node has it.
  surgnav::LookupPose::Response lookupWhenThere(const std::string& target, const std::string& source,
                                                const ros::Time& stamp, const Vec3& point = Vec3::Zero()) {
    surgnav::LookupPose::Response res;
    waitUntil([&] {
      res = lookup(target, source, stamp, point);
      return res.success;
    }, 5.0);
    return res;
  }

  // The core's answers: the scene's base edge times the chain's transform (to the tip, or to the image).
  surgnav::UncertainTransform expectedTip(const std::vector<double>& q) const {
    return sceneEdge(scene_, "base_link") * chain_->transform(kJoints, q);
  }
  surgnav::UncertainTransform expectedImage(const std::vector<double>& q) const {
    surgnav::UncertainTransform T = sceneEdge(scene_, "base_link");
    for (std::size_t i = 0; i < chain_->joints().size(); ++i) {
      const int k = chain_->positionIndex(i);
      T = T * chain_->jointEdge(i, k < 0 ? 0.0 : q[k]);
      if (chain_->joints()[i].child_link == "probe_link") break;
    }
    return T * sceneEdge(scene_, "us_image");
  }

  std::map<std::string, std::string> chainDiagnostics(std::uint64_t* count = nullptr) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (count) *count = diag_count_;
    return chain_diag_;
  }
  /// The chain's diagnostics once a message newer than now has arrived.
  std::map<std::string, std::string> freshChainDiagnostics() {
    std::uint64_t n0 = 0;
    chainDiagnostics(&n0);
    std::uint64_t n = n0;
    EXPECT_TRUE(waitUntil([&] {
      chainDiagnostics(&n);
      return n >= n0 + 2;  // the first may have been computed before the last message
    }, 5.0)) << "no /diagnostics";
    return chainDiagnostics();
  }

  ros::NodeHandle nh_;
  surgnav::SceneConfig scene_;
  std::shared_ptr<const surgnav::KinematicChain> chain_;
  surgnav::WatchConfig watch_;
  ros::Publisher js_pub_;
  ros::Subscriber tf_sub_, diag_sub_, eb_sub_;
  ros::ServiceClient lookup_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::pair<std::string, std::uint64_t>, geometry_msgs::TransformStamped> tf_;
  std::map<std::string, std::string> chain_diag_;
  std::uint64_t diag_count_ = 0;
  std::vector<surgnav::ErrorBound> bounds_;
};

TEST_F(NodeRobot, LookupsThroughTheArmEqualTheCoreChain) {
  std::vector<Reading> readings;
  for (int k = 0; k < 4; ++k) {
    readings.push_back(publish(0.3 * k));
    ros::WallDuration(0.02).sleep();
  }
  const Vec3 offset(0.0, 0.0, 0.01);
  for (const Reading& r : readings) {
    SCOPED_TRACE("reading at " + std::to_string(r.stamp.toSec()));
    const auto res = lookupWhenThere("tracker", "probe_tip", r.stamp, offset);
    expectLookupEquals(res, expectedTip(r.q), offset, 0.95);
    // Stamps are exact: the answer carries the reading's own stamp.
    EXPECT_EQ(res.transform.header.stamp, r.stamp);
    ASSERT_EQ(res.path.size(), 11u);  // tracker, base_link .. probe_tip
    EXPECT_EQ(res.path[1], "base_link");
    const auto img = lookupWhenThere("tracker", "us_image", r.stamp, watch_.point);
    expectLookupEquals(img, expectedImage(r.q), watch_.point, 0.95);
  }
  // Between two readings: the joint values interpolated linearly.
  const Reading& a = readings[1];
  const Reading& b = readings[2];
  const ros::Time mid = a.stamp + ros::Duration((b.stamp - a.stamp).toSec() * 0.3);
  // In integer nanoseconds, as the node interpolates (double seconds at 1.7e9 s would be off by ~1e-6 in w).
  const double w = static_cast<double>((mid - a.stamp).toNSec()) / static_cast<double>((b.stamp - a.stamp).toNSec());
  std::vector<double> q(6);
  for (int i = 0; i < 6; ++i) q[i] = a.q[i] + w * (b.q[i] - a.q[i]);
  expectLookupEquals(lookupWhenThere("tracker", "probe_tip", mid), expectedTip(q), Vec3::Zero(), 0.95);
  // The watch's ErrorBound at the last reading is the core's point report of the image chain.
  const Reading& last = readings.back();
  surgnav::ErrorBound eb;
  ASSERT_TRUE(waitUntil([&] {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& m : bounds_) {
      if (m.valid && std::abs((m.header.stamp - last.stamp).toSec()) < 1e-6) {
        eb = m;
        return true;
      }
    }
    return false;
  }, 5.0)) << "no valid ErrorBound of " << watch_.name << " at the last reading";
  const surgnav::PointErrorReport rep = surgnav::pointErrorReport(expectedImage(last.q), watch_.point, 0.95);
  expectVecNear(eb.point.x, eb.point.y, eb.point.z, rep.point.position, 1e-9, "ErrorBound point");
  EXPECT_NEAR(eb.rms, rep.position.rms, 1e-12);
  EXPECT_NEAR(eb.bound, rep.position.bound, 1e-12);
  EXPECT_NEAR(eb.worst_case, rep.position.worst_case, 1e-12);
  EXPECT_EQ(eb.status, "OK");
}

TEST_F(NodeRobot, TfCarriesTheLinksAsRobotStatePublisherWould) {
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer, nh_);
  ros::WallDuration(0.5).sleep();  // the listener's connections (and the latched /tf_static)
  const Reading r = publish(1.7);
  const std::uint64_t ns = r.stamp.toNSec();
  // Every joint of the chain (movable and fixed) as parent_link -> child_link at the reading's stamp.
  ASSERT_TRUE(waitUntil([&] {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& j : chain_->joints()) {
      if (!tf_.count({j.child_link, ns})) return false;
    }
    return true;
  }, 5.0)) << "/tf lacks links of the chain at the reading's stamp";
  for (std::size_t i = 0; i < chain_->joints().size(); ++i) {
    const surgnav::ChainJoint& j = chain_->joints()[i];
    geometry_msgs::TransformStamped t;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      t = tf_[{j.child_link, ns}];
    }
    EXPECT_EQ(t.header.frame_id, j.parent_link);
    const int k = chain_->positionIndex(i);
    const surgnav::UncertainTransform E = chain_->jointEdge(i, k < 0 ? 0.0 : r.q[k]);
    expectTransformNear(t.transform, E.rotation(), E.translation(), 1e-9, "/tf " + j.child_link);
  }
  // A tf user (RViz, tf2) composes them with /tf_static's base registration into the core's forward kinematics.
  geometry_msgs::TransformStamped composed;
  ASSERT_TRUE(waitUntil([&] { return buffer.canTransform("tracker", "probe_tip", r.stamp); }, 5.0));
  composed = buffer.lookupTransform("tracker", "probe_tip", r.stamp);
  const surgnav::UncertainTransform expected = expectedTip(r.q);
  expectTransformNear(composed.transform, expected.rotation(), expected.translation(), 1e-9, "tf2 tracker->probe_tip");
  const surgnav::RigidPose F = chain_->forwardKinematics(kJoints, r.q);
  geometry_msgs::TransformStamped fk = buffer.lookupTransform("base_link", "probe_tip", r.stamp);
  expectTransformNear(fk.transform, F.R, F.t, 1e-9, "tf2 base_link->probe_tip");
}

TEST_F(NodeRobot, AMissingOrNanJointMakesTheChainMissingUntilACompleteReading) {
  const Reading first = publish(2.0);
  ASSERT_EQ(waitForStatus("OK", first.stamp).status, "OK");
  const int lost0 = std::stoi(freshChainDiagnostics().at("lost (joint absent or NaN)"));
  for (const std::string& fault : {std::string("absent"), std::string("nan")}) {
    SCOPED_TRACE(fault);
    std::size_t eb_from;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      eb_from = bounds_.size();
    }
    const Reading bad = publish(2.1, [&](sensor_msgs::JointState& m) {
      for (std::size_t i = 0; i < m.name.size(); ++i) {
        if (m.name[i] != "elbow_joint") continue;
        if (fault == "nan") {
          m.position[i] = std::nan("");
        } else {
          m.name.erase(m.name.begin() + i);
          m.position.erase(m.position.begin() + i);
        }
        break;
      }
    });
    const auto res = waitForStatus("MISSING", bad.stamp);
    EXPECT_FALSE(res.success);
    EXPECT_EQ(res.status, "MISSING") << res.message;
    EXPECT_TRUE(contains(res.message, "chain 'arm'")) << res.message;
    // The latest answer too, and the watch says so at once with the same status.
    const auto latest = lookup("tracker", "probe_tip", ros::Time(0));
    EXPECT_EQ(latest.status, "MISSING") << latest.message;
    EXPECT_TRUE(waitUntil([&] {
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t i = eb_from; i < bounds_.size(); ++i) {
        if (!bounds_[i].valid && bounds_[i].status == "MISSING") return true;
      }
      return false;
    }, 5.0)) << "no MISSING ErrorBound of " << watch_.name;
    const auto diag = freshChainDiagnostics();
    EXPECT_TRUE(contains(diag.at("last problem"), "elbow_joint")) << diag.at("last problem");
    EXPECT_EQ(diag.at("status"), "MISSING");
    // Recovery: the next complete reading is answered, and the watch is valid again.
    const Reading r = publish(2.2);
    const auto ok = waitForStatus("OK", r.stamp);
    ASSERT_TRUE(ok.success) << ok.message;
    expectLookupEquals(ok, expectedTip(r.q), Vec3::Zero(), 0.95);
    EXPECT_TRUE(waitUntil([&] {
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t i = eb_from; i < bounds_.size(); ++i) {
        if (bounds_[i].valid && std::abs((bounds_[i].header.stamp - r.stamp).toSec()) < 1e-6) return true;
      }
      return false;
    }, 5.0)) << "the watch did not recover";
  }
  EXPECT_EQ(std::stoi(freshChainDiagnostics().at("lost (joint absent or NaN)")), lost0 + 2);
}

TEST_F(NodeRobot, MalformedJointStatesAreRejectedAndCounted) {
  const Reading good = publish(3.0);
  ASSERT_TRUE(lookupWhenThere("tracker", "probe_tip", good.stamp).success);
  const auto before = freshChainDiagnostics();
  const int rejected0 = std::stoi(before.at("rejected"));
  const int accepted0 = std::stoi(before.at("accepted"));
  // Six names, five positions.
  const Reading bad = publish(3.1, [](sensor_msgs::JointState& m) { m.position.pop_back(); });
  auto after = freshChainDiagnostics();
  EXPECT_EQ(std::stoi(after.at("rejected")), rejected0 + 1);
  EXPECT_EQ(std::stoi(after.at("accepted")), accepted0);
  EXPECT_TRUE(contains(after.at("last problem"), "chain 'arm'")) << after.at("last problem");
  EXPECT_TRUE(contains(after.at("last problem"), "7 names but 6 positions")) << after.at("last problem");
  // Nothing of it reached the graph: no reading at its stamp.
  EXPECT_FALSE(lookup("tracker", "probe_tip", bad.stamp).success);
  // A joint named twice.
  publish(3.2, [](sensor_msgs::JointState& m) { m.name[0] = "wrist_3_joint"; });
  after = freshChainDiagnostics();
  EXPECT_EQ(std::stoi(after.at("rejected")), rejected0 + 2);
  EXPECT_TRUE(contains(after.at("last problem"), "'wrist_3_joint' twice")) << after.at("last problem");
  // The chain goes on with the next good reading.
  const Reading next = publish(3.3);
  expectLookupEquals(lookupWhenThere("tracker", "probe_tip", next.stamp), expectedTip(next.q), Vec3::Zero(), 0.95);
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "node_robot_test");
  testing::InitGoogleTest(&argc, argv);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  return RUN_ALL_TESTS();
}
