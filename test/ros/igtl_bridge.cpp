// rostest igtl_bridge.test: surgnav_igtl_bridge beside surgnav_node, a client acting as 3D Slicer.
// The test publishes the tracker (patient_ref still, the pointer moving, 100 Hz) and checks on the wire:
// - TRANSFORM TipInCt equals the node's ~lookup at the message's stamp (mm, float precision), and the STRING
//   TipInCtError carries the same rms/bound/worst case in mm; the default name PatientRefToTracker is used;
// - at most the bridge's rate (20 Hz) per watch while the node publishes 100 Hz;
// - an invalid watch (pointer stopped: STALE) sends only its status STRING, no TRANSFORM, until data returns;
// - the static edges arrive latched on connect (CtToPatientRef = the scene's edge in mm) and a changed
//   registration goes out once;
// - a POINT list sent by the client arrives on ~igtl/points in metres;
// - two clients at once, disconnect and reconnect;
// - device names (CamelCase default, 15 + "Error", a too-long default refused at start naming the watch).
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <thread>

#include "../igtl/igtl_test_client.h"
#include "rostest_helpers.h"
#include "surgnav/ErrorBound.h"
#include "surgnav/IgtlPoints.h"
#include "surgnav/SetTransform.h"
#include "surgnav/core/errors.h"
#include "surgnav/igtl/igtl_bridge.h"

using namespace surgnav_test;
using igtl_test::Client;
using igtl_test::Received;

namespace {

const std::string kNode = "/surgnav_igtl_test";
const std::string kBridge = "/surgnav_igtl_test_bridge";

class IgtlBridgeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    pr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/igtl_test_tracker/patient_ref/pose", 100);
    ptr_pub_ = nh_.advertise<geometry_msgs::PoseStamped>("/igtl_test_tracker/pointer/pose", 100);
    ASSERT_TRUE(ros::service::waitForService(kNode + "/lookup", ros::Duration(30.0)));
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(20.0);
    while (!ros::param::get(kBridge + "/bound_port", port_) && ros::WallTime::now() < end) ros::WallDuration(0.01).sleep();
    ASSERT_GT(port_, 0) << "the bridge did not report ~bound_port";
    ASSERT_TRUE(igtl_test::waitFor([&] { return pr_pub_.getNumSubscribers() > 0 && ptr_pub_.getNumSubscribers() > 0; }, 10.0));
    publisher_ = std::thread([this] { publishLoop(); });
  }

  void TearDown() override {
    stop_ = true;
    if (publisher_.joinable()) publisher_.join();
  }

  /// 100 Hz: patient_ref still, the pointer on a slow circle (while publish_pointer_).
  void publishLoop() {
    ros::WallRate rate(100.0);
    const ros::WallTime start = ros::WallTime::now();
    while (!stop_ && ros::ok()) {
      const ros::Time stamp = ros::Time::now();
      const double s = (ros::WallTime::now() - start).toSec();
      pr_pub_.publish(poseStamped("tracker", stamp, R_pr_, t_pr_));
      if (publish_pointer_) {
        const Vec3 t(0.05 + 0.03 * std::cos(s), 0.02 + 0.03 * std::sin(s), -1.0);
        ptr_pub_.publish(poseStamped("tracker", stamp, rot(Vec3(0.3, 1.0, 0.1), 0.5 + 0.2 * std::sin(s)), t));
      }
      rate.sleep();
    }
  }

  std::unique_ptr<Client> connect() {
    auto c = std::make_unique<Client>(port_);
    EXPECT_TRUE(c->connected()) << "cannot connect to the bridge on port " << port_;
    return c;
  }

  /// Next message of `type` and `device` within the timeout (others are passed over).
  static std::optional<Received> next(Client& c, const std::string& type, const std::string& device,
                                      double timeout_s = 3.0) {
    const auto end = igtl_test::after(timeout_s);
    while (igtl_test::Clock::now() < end) {
      const double left = std::chrono::duration<double>(end - igtl_test::Clock::now()).count();
      auto m = c.receive(std::max(left, 0.01));
      if (m && m->type == type && m->device == device) return m;
    }
    return {};
  }

  /// Everything received for `seconds`.
  static std::vector<Received> collect(Client& c, double seconds) {
    std::vector<Received> out;
    const auto end = igtl_test::after(seconds);
    while (igtl_test::Clock::now() < end) {
      const double left = std::chrono::duration<double>(end - igtl_test::Clock::now()).count();
      if (auto m = c.receive(std::max(left, 0.001))) out.push_back(*m);
    }
    return out;
  }

  static std::size_t count(const std::vector<Received>& v, const std::string& type, const std::string& device) {
    return static_cast<std::size_t>(
        std::count_if(v.begin(), v.end(), [&](const Received& m) { return m.type == type && m.device == device; }));
  }

  static surgnav::LookupPose::Response lookup(const std::string& target, const std::string& source,
                                              const ros::Time& stamp, const Vec3& point = Vec3::Zero()) {
    surgnav::LookupPose srv;
    srv.request.target_frame = target;
    srv.request.source_frame = source;
    srv.request.stamp = stamp;
    srv.request.point = surgnav::ros_conv::toPointMsg(point);
    EXPECT_TRUE(ros::service::call(kNode + "/lookup", srv));
    return srv.response;
  }

  /// A TRANSFORM (mm) against a transform in metres, to float precision.
  static void expectMatrixEquals(const igtl::Matrix4x4& m, const geometry_msgs::Transform& T, const std::string& what) {
    const Mat3 R = rotationOf(T.rotation);
    const Vec3 t(T.translation.x, T.translation.y, T.translation.z);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(m[r][c], R(r, c), 2e-6) << what << " R(" << r << ", " << c << ")";
      EXPECT_NEAR(m[r][3], t(r) * 1e3, 2e-4 + 1e-6 * std::abs(t(r) * 1e3)) << what << " t[" << r << "] (mm)";
    }
  }

  static ros::Time stampOf(const Received& m) { return ros::Time(m.sec, m.nsec); }

  /// "key=value" from a status STRING.
  static double field(const std::string& text, const std::string& key) {
    const auto pos = text.find(key + "=");
    if (pos == std::string::npos) return std::nan("");
    return std::stod(text.substr(pos + key.size() + 1));
  }

  ros::NodeHandle nh_;
  ros::Publisher pr_pub_, ptr_pub_;
  int port_ = 0;
  std::thread publisher_;
  std::atomic<bool> stop_{false}, publish_pointer_{true};
  const Mat3 R_pr_ = rot(Vec3(0.2, 0.1, 1.0), 0.4);
  const Vec3 t_pr_ = Vec3(0.1, -0.05, -1.1);
};

TEST_F(IgtlBridgeTest, TransformsAndStringsEqualLookupAtTheirStamps) {
  auto client = connect();
  const surgnav::SceneConfig scene = surgnav::loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/test/ros/igtl_scene.yaml");
  const Vec3 point = scene.findWatch("pointer_tip_in_ct")->point;
  int checked = 0;
  for (int i = 0; i < 15; ++i) {
    const auto tf = next(*client, "TRANSFORM", "TipInCt");
    ASSERT_TRUE(tf) << "no TRANSFORM TipInCt (message " << i << ")";
    const auto status = next(*client, "STRING", "TipInCtError");
    ASSERT_TRUE(status) << "no STRING TipInCtError after TRANSFORM " << i;
    EXPECT_EQ(status->sec, tf->sec);
    EXPECT_EQ(status->nsec, tf->nsec);
    const surgnav::LookupPose::Response res = lookup("ct", "pointer_tip", stampOf(*tf), point);
    ASSERT_TRUE(res.success) << res.message;
    EXPECT_NEAR((res.transform.header.stamp - stampOf(*tf)).toSec(), 0.0, 2e-6);
    expectMatrixEquals(tf->matrix, res.transform.transform, "TipInCt #" + std::to_string(i));
    EXPECT_EQ(status->text.rfind("status=OK ", 0), 0u) << status->text;
    EXPECT_NEAR(field(status->text, "rms_mm"), res.rms * 1e3, 6e-4) << status->text;
    EXPECT_NEAR(field(status->text, "bound_mm"), res.bound * 1e3, 6e-4) << status->text;
    EXPECT_NEAR(field(status->text, "worst_mm"), res.worst_case * 1e3, 6e-4) << status->text;
    ++checked;
  }
  EXPECT_EQ(checked, 15);
  // The default name <Source>To<Target> and the STRING's 15-character prefix.
  const auto pr = next(*client, "TRANSFORM", "PatientRefToTracker");
  ASSERT_TRUE(pr);
  const surgnav::LookupPose::Response res = lookup("tracker", "patient_ref", stampOf(*pr));
  ASSERT_TRUE(res.success) << res.message;
  expectMatrixEquals(pr->matrix, res.transform.transform, "PatientRefToTracker");
  ASSERT_TRUE(next(*client, "STRING", "PatientRefToTraError"));
}

TEST_F(IgtlBridgeTest, SendsAtMostTheConfiguredRate) {
  std::atomic<int> node_messages{0};
  ros::Subscriber sub = nh_.subscribe<surgnav::ErrorBound>(kNode + "/error_bounds", 1000, [&](const surgnav::ErrorBound::ConstPtr& m) {
    if (m->name == "pointer_tip_in_ct" && m->valid) ++node_messages;
  });
  auto client = connect();
  ASSERT_TRUE(next(*client, "TRANSFORM", "TipInCt"));
  ASSERT_TRUE(igtl_test::waitFor([&] { return node_messages > 0; }, 5.0));
  const int node_before = node_messages;
  const double window = 3.0;
  const auto got = collect(*client, window);
  const double node_rate = (node_messages - node_before) / window;
  const double bridge_rate = count(got, "TRANSFORM", "TipInCt") / window;
  EXPECT_GT(node_rate, 50.0) << "the node should publish far above the bridge's 20 Hz";
  EXPECT_NEAR(bridge_rate, 20.0, 3.0) << "node at " << node_rate << " Hz";
  EXPECT_NEAR(count(got, "STRING", "TipInCtError") / window, 20.0, 3.0);
  EXPECT_NEAR(count(got, "TRANSFORM", "PatientRefToTracker") / window, 20.0, 3.0);
}

TEST_F(IgtlBridgeTest, InvalidWatchSendsOnlyItsStatus) {
  auto client = connect();
  ASSERT_TRUE(next(*client, "TRANSFORM", "TipInCt"));
  publish_pointer_ = false;
  std::optional<Received> stale;
  const auto end = igtl_test::Clock::now() + std::chrono::seconds(3);
  while (!stale && igtl_test::Clock::now() < end) {
    auto m = next(*client, "STRING", "TipInCtError", 1.0);
    if (m && m->text.rfind("status=OK", 0) != 0) stale = m;
  }
  ASSERT_TRUE(stale) << "no status STRING after the pointer stopped";
  EXPECT_EQ(stale->text.rfind("status=STALE message=", 0), 0u) << stale->text;
  EXPECT_TRUE(contains(stale->text, "pointer")) << stale->text;
  // While invalid: status STRINGs only, no TRANSFORM; the other watch goes on (the connection is alive).
  const auto got = collect(*client, 1.5);
  EXPECT_EQ(count(got, "TRANSFORM", "TipInCt"), 0u) << "a TRANSFORM was sent for an invalid watch";
  EXPECT_GT(count(got, "TRANSFORM", "PatientRefToTracker"), 10u);
  // The status goes on at the bridge's rate (20 Hz), not at the node's 100 Hz.
  EXPECT_GE(count(got, "STRING", "TipInCtError"), 20u);
  EXPECT_LE(count(got, "STRING", "TipInCtError"), 34u);
  for (const Received& m : got) {
    if (m.type == "STRING" && m.device == "TipInCtError") {
      EXPECT_EQ(m.text.rfind("status=STALE", 0), 0u) << m.text;
    }
  }
  publish_pointer_ = true;
  const auto back = next(*client, "TRANSFORM", "TipInCt", 3.0);
  ASSERT_TRUE(back) << "no TRANSFORM after the pointer came back";
  const auto ok = next(*client, "STRING", "TipInCtError");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->text.rfind("status=OK", 0), 0u) << ok->text;
  // And at the full rate again (the invalid period left no backlog in the rate limit).
  EXPECT_GE(count(collect(*client, 1.0), "TRANSFORM", "TipInCt"), 16u);
}

TEST_F(IgtlBridgeTest, PointListArrivesOnTopicInMetres) {
  std::mutex mutex;
  std::vector<surgnav::IgtlPoints> received;
  ros::Subscriber sub = nh_.subscribe<surgnav::IgtlPoints>(kBridge + "/igtl/points", 10, [&](const surgnav::IgtlPoints::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    received.push_back(*m);
  });
  ASSERT_TRUE(igtl_test::waitFor([&] { return sub.getNumPublishers() > 0; }, 10.0));
  auto client = connect();
  igtl::PointMessage::Pointer points = igtl::PointMessage::New();
  points->SetDeviceName("CtFiducials");
  for (int i = 0; i < 4; ++i) {
    igtl::PointElement::Pointer e = igtl::PointElement::New();
    e->SetName(("F-" + std::to_string(i + 1)).c_str());
    e->SetGroupName("Fiducial");
    e->SetPosition(-12.5f + 10.0f * i, 40.0f, 7.25f * i);  // mm, Slicer RAS
    points->AddPointElement(e);
  }
  const ros::Time before = ros::Time::now();
  ASSERT_TRUE(client->send(points));
  ASSERT_TRUE(igtl_test::waitFor([&] {
    std::lock_guard<std::mutex> lock(mutex);
    return !received.empty();
  }, 5.0)) << "nothing on " << kBridge << "/igtl/points";
  std::lock_guard<std::mutex> lock(mutex);
  ASSERT_EQ(received.size(), 1u);
  const surgnav::IgtlPoints& m = received.front();
  EXPECT_EQ(m.header.frame_id, "ct");
  EXPECT_GE(m.header.stamp, before);
  EXPECT_LE(m.header.stamp, ros::Time::now());
  EXPECT_EQ(m.device_name, "CtFiducials");
  EXPECT_EQ(m.sender, "127.0.0.1");  // the client's address (CONVENTIONS.md section 9)
  ASSERT_EQ(m.points.size(), 4u);
  ASSERT_EQ(m.labels.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(m.labels[i], "F-" + std::to_string(i + 1));
    EXPECT_EQ(m.groups[i], "Fiducial");
    EXPECT_NEAR(m.points[i].x, (-12.5 + 10.0 * i) * 1e-3, 1e-9);
    EXPECT_NEAR(m.points[i].y, 0.040, 1e-9);
    EXPECT_NEAR(m.points[i].z, 7.25e-3 * i, 1e-9);
  }
}

TEST_F(IgtlBridgeTest, TwoClientsLatchedStaticEdgesDisconnectAndReconnect) {
  const surgnav::SceneConfig scene = surgnav::loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/test/ros/igtl_scene.yaml");
  auto a = connect();
  auto b = connect();
  // Each new client first gets the static edges (latched), then the live watches.
  for (Client* c : {a.get(), b.get()}) {
    const auto ct = next(*c, "TRANSFORM", "CtToPatientRef");
    ASSERT_TRUE(ct) << "no latched CtToPatientRef";
    const surgnav::StaticEdge* e = scene.findStaticEdge("ct");
    geometry_msgs::Transform T;
    T.translation.x = e->translation().x();
    T.translation.y = e->translation().y();
    T.translation.z = e->translation().z();
    T.rotation = surgnav::ros_conv::toQuaternionMsg(surgnav::Quat(e->rotation()));
    expectMatrixEquals(ct->matrix, T, "CtToPatientRef");
    ASSERT_TRUE(next(*c, "TRANSFORM", "TipInCt"));
  }
  // A new registration goes out once, to both.
  surgnav::SetTransform set;
  set.request.parent_frame = "patient_ref";
  set.request.child_frame = "ct";
  set.request.transform.translation.x = 0.07;
  set.request.transform.translation.y = 0.09;
  set.request.transform.translation.z = -0.03;
  set.request.transform.rotation.w = 1.0;
  set.request.covariance[0] = set.request.covariance[7] = set.request.covariance[14] = 1e-6;
  set.request.covariance[21] = set.request.covariance[28] = set.request.covariance[35] = 4e-6;
  std::atomic<int> node_tip{0};
  std::atomic<int> node_tip_invalid{0};
  ros::Subscriber sub = nh_.subscribe<surgnav::ErrorBound>(kNode + "/error_bounds", 1000, [&](const surgnav::ErrorBound::ConstPtr& m) {
    if (m->name == "pointer_tip_in_ct") ++(m->valid ? node_tip : node_tip_invalid);
  });
  ASSERT_TRUE(ros::service::call(kNode + "/set_transform", set));
  ASSERT_TRUE(set.response.success) << set.response.message;
  for (Client* c : {a.get(), b.get()}) {
    const auto got = collect(*c, 1.5);
    EXPECT_EQ(count(got, "TRANSFORM", "CtToPatientRef"), 1u) << "a changed static edge goes out once";
    EXPECT_EQ(count(got, "TRANSFORM", "PointerTipToPointer"), 0u) << "an unchanged static edge was resent";
    std::string last_status = "(none)";
    for (const Received& m : got) {
      if (m.device == "TipInCtError") last_status = m.text;
    }
    EXPECT_GT(count(got, "TRANSFORM", "TipInCt"), 10u)
        << "last TipInCtError: " << last_status << "; the node published " << node_tip << " valid, "
        << node_tip_invalid << " invalid";
    for (const Received& m : got) {
      if (m.device == "CtToPatientRef") expectMatrixEquals(m.matrix, set.request.transform, "new CtToPatientRef");
    }
  }
  // A leaves; B keeps being served; A comes back and starts with the latest static edges.
  a->close();
  a.reset();
  ASSERT_TRUE(next(*b, "TRANSFORM", "TipInCt"));
  collect(*b, 0.3);
  ASSERT_TRUE(next(*b, "TRANSFORM", "TipInCt")) << "the remaining client stopped being served";
  a = connect();
  const auto first = a->receive();
  ASSERT_TRUE(first);
  EXPECT_EQ(first->type, "TRANSFORM");
  const auto ct = first->device == "CtToPatientRef" ? first : next(*a, "TRANSFORM", "CtToPatientRef");
  ASSERT_TRUE(ct);
  expectMatrixEquals(ct->matrix, set.request.transform, "CtToPatientRef after reconnect");
  ASSERT_TRUE(next(*a, "TRANSFORM", "TipInCt"));
  ASSERT_TRUE(next(*b, "TRANSFORM", "TipInCt"));
}

TEST_F(IgtlBridgeTest, ImageEdgeCarriesThePixelScale) {
  // PLUS's ImageToProbe: pixels to mm, so the 3x3 block is R diag(sx, sy, (sx + sy) / 2) in mm/pixel and the
  // translation in mm (a pixel (u, v) maps to R (sx u, sy v, 0) + t, as ~lookup with pixel: true).
  const surgnav::SceneConfig scene = surgnav::loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/test/ros/igtl_scene.yaml");
  const surgnav::StaticEdge* e = scene.findStaticEdge("us_image");
  ASSERT_TRUE(e && e->image);
  const double sx = e->image->pixel_spacing[0] * 1e3, sy = e->image->pixel_spacing[1] * 1e3;
  auto c = connect();
  // The edge may first go out rigid (tf_static before ~image_geometry); the latest one is the scaled one.
  std::optional<Received> m;
  const auto end = igtl_test::after(5.0);
  while (igtl_test::Clock::now() < end) {
    auto got = next(*c, "TRANSFORM", "UsImageToUsProbe", 0.5);
    if (!got) break;
    m = got;
  }
  ASSERT_TRUE(m) << "no TRANSFORM UsImageToUsProbe";
  const Mat3 R = e->rotation();
  const double scale[3] = {sx, sy, 0.5 * (sx + sy)};
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(m->matrix[r][k], R(r, k) * scale[k], 1e-6) << "(" << r << ", " << k << ")";
    EXPECT_NEAR(m->matrix[r][3], e->translation()(r) * 1e3, 1e-4) << "t[" << r << "] (mm)";
  }
  // A pixel through the wire's matrix lands where the node's pixel lookup puts it.
  surgnav::LookupPose srv;
  srv.request.target_frame = "us_probe";
  srv.request.source_frame = "us_image";
  srv.request.point = surgnav::ros_conv::toPointMsg(Vec3(300.0, 200.0, 0.0));
  srv.request.pixel = true;
  ASSERT_TRUE(ros::service::call(kNode + "/lookup", srv));
  ASSERT_TRUE(srv.response.success) << srv.response.message;
  for (int r = 0; r < 3; ++r) {
    const double wire = m->matrix[r][0] * 300.0 + m->matrix[r][1] * 200.0 + m->matrix[r][3];
    const double node = r == 0 ? srv.response.point_in_target.x : r == 1 ? srv.response.point_in_target.y
                                                                          : srv.response.point_in_target.z;
    EXPECT_NEAR(wire, node * 1e3, 1e-3) << "pixel (300, 200) axis " << r << " (mm)";
  }
}

// ---- device names and the status text (no server needed)

TEST(IgtlBridgeNames, DefaultNamesAreCamelCaseSourceToTarget) {
  surgnav::WatchConfig w;
  w.name = "pointer_tip_in_ct";
  w.source = "pointer_tip";
  w.target = "ct";
  EXPECT_EQ(surgnav::igtlWatchDeviceName(w), "PointerTipToCt");
  EXPECT_EQ(surgnav::igtlErrorDeviceName("PointerTipToCt"), "PointerTipToCtError");
  EXPECT_EQ(surgnav::igtlErrorDeviceName("PatientRefToTracker"), "PatientRefToTraError");  // 15 + 5
  EXPECT_EQ(surgnav::igtlCamelCase("/us_image"), "UsImage");
  EXPECT_EQ(surgnav::igtlCamelCase("robot/tool-0.tip"), "RobotTool0Tip");
  w.igtl_name = "Tip";
  EXPECT_EQ(surgnav::igtlWatchDeviceName(w), "Tip");
}

TEST(IgtlBridgeNames, TooLongDefaultIsRefusedNamingTheWatch) {
  surgnav::WatchConfig w;
  w.name = "tip_in_ref";
  w.source = "pointer_tip";
  w.target = "patient_ref";  // PointerTipToPatientRef: 22 characters
  try {
    surgnav::igtlWatchDeviceName(w);
    FAIL() << "a 22-character default name was accepted";
  } catch (const surgnav::ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_TRUE(contains(msg, "watch 'tip_in_ref'")) << msg;
    EXPECT_TRUE(contains(msg, "'PointerTipToPatientRef' has 22 characters")) << msg;
    EXPECT_TRUE(contains(msg, "igtl_name")) << msg;
  }
}

TEST(IgtlBridgeNames, StatusText) {
  surgnav::ErrorBound m;
  m.valid = true;
  m.status = "OK";
  m.rms = 0.0007124;
  m.bound = 0.00163;
  m.worst_case = 0.0029536;
  EXPECT_EQ(surgnav::igtlErrorText(m), "status=OK rms_mm=0.712 bound_mm=1.630 worst_mm=2.954");
  m.valid = false;
  m.status = "STALE";
  m.message = "tracked edge 'tracker' -> 'pointer' is STALE";
  EXPECT_EQ(surgnav::igtlErrorText(m), "status=STALE message=tracked edge 'tracker' -> 'pointer' is STALE");
}

/// Runs the bridge on a scene made of `watches` (YAML list entries); returns its exit status and output.
std::pair<int, std::string> runBridge(const std::string& watches) {
  const std::string scene = "/tmp/surgnav_igtl_bad_scene_" + std::to_string(::getpid()) + ".yaml";
  const std::string log = scene + ".log";
  {
    std::ofstream out(scene);
    out << "frames: [tracker]\nstatic_edges:\n  - {parent: tracker, child: patient_ref}\n"
           "  - {parent: patient_ref, child: pointer_tip}\nwatches:\n"
        << watches;
  }
  const int status = std::system(("rosrun surgnav surgnav_igtl_bridge __name:=surgnav_igtl_test_bad _scene:=" + scene +
                                  " _igtl_port:=0 > " + log + " 2>&1").c_str());
  std::ifstream in(log);
  const std::string output((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::remove(scene.c_str());
  std::remove(log.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}

// The bridge refuses to start on a scene whose device names cannot be sent, naming the watch (exit status 1).
TEST(IgtlBridgeStart, RefusesTooLongDefaultName) {
  const auto [status, output] = runBridge("  - {name: tip_in_ref, target: patient_ref, source: pointer_tip}\n");
  EXPECT_EQ(status, 1) << output;
  EXPECT_TRUE(contains(output, "watch 'tip_in_ref'")) << output;
  EXPECT_TRUE(contains(output, "set igtl_name")) << output;
}

TEST(IgtlBridgeStart, RefusesNamesSharingTheirStatusName) {
  // Both STRINGs would be PointerTipToCtAError (15 characters + Error).
  const auto [status, output] = runBridge(
      "  - {name: a, target: patient_ref, source: pointer_tip, igtl_name: PointerTipToCtAbc}\n"
      "  - {name: b, target: patient_ref, source: pointer_tip, igtl_name: PointerTipToCtAbd}\n");
  EXPECT_EQ(status, 1) << output;
  EXPECT_TRUE(contains(output, "watch 'b'")) << output;
  EXPECT_TRUE(contains(output, "'PointerTipToCtAError' is already used by watch 'a'")) << output;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "igtl_bridge_test");
  testing::InitGoogleTest(&argc, argv);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  return RUN_ALL_TESTS();
}
