// Instruction counts of the core's hot path, repeatable on a noisy machine (scripts/profile_core.sh runs this
// under valgrind --tool=callgrind --toggle-collect='*profileLoop*' and divides by the iterations). One operation
// per run, N iterations inside profileLoop (nothing outside it is counted):
//   chain            bench_chain's ours: ct <- patient_ref <- tracker -> pointer -> tip with covariance + report
//   chain_tf2        bench_chain's peer: tf2::BufferCore::lookupTransform on the same tree
//   latest           bench_frame_graph's graph_lookup_latest (memo on)       latest_tf2: its peer
//   latest_nomemo    graph_lookup_latest_nomemo (full composition)
//   interpolated     graph_lookup_interpolated (explicit stamps)             interpolated_tf2: its peer
//   insert           graph_insert (one sample into a full buffer)            insert_tf2: its peer
//   node_tick        the core work of one tick of the node-level load (bench/load_scene.yaml in a NavigationSession,
//                    as surgnav_node runs it): 10 tracker messages ingested (the clock, the tracker-input rules, the
//                    marker error model, the pivot collection, the listener's /tf call) and after each the on_update
//                    watches whose chain holds the body evaluated and handed to the listener; divide by 10 for one
//                    tracker message
//   profile_core <operation> [iterations]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include <geometry_msgs/TransformStamped.h>
#include <tf2/buffer_core.h>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/navigation_session.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/scene_graph.h"
#include "surgnav/core/tracked_body.h"
#include "surgnav/core/uncertain_transform.h"

#include "bench_scene.h"
#include "graph_scene.h"
#include "load_common.h"

using namespace surgnav;
using namespace surgnav::bench;

namespace {

volatile double g_sink = 0.0;

// Every operation's loop body is a lambda; the loop is the only counted code.
template <class F>
__attribute__((noinline)) void profileLoop(long n, F&& f) {
  for (long i = 0; i < n; ++i) f(i);
}

/// A listener that only keeps what the node would publish (no ROS): the watches' bounds summed into the sink.
struct SinkListener : SessionListener {
  bool warm = false;  // after the warm-up every watch must be valid
  void watchUpdated(const SessionWatch& w) override {
    if (warm && !w.result.ok()) {
      std::fprintf(stderr, "watch %s: %s\n", w.config.name.c_str(), w.result.message.c_str());
      std::abort();
    }
    g_sink = g_sink + w.result.point.position.bound;
  }
  void checkUpdated(const CheckState&) override {}
  void bodySample(std::size_t, const TrackedBodyConfig&, Stamp, const RigidPose& T) override { g_sink = g_sink + T.t.x(); }
  void chainSample(const KinematicChainEdges&, Stamp, const std::vector<std::pair<const ChainJoint*, RigidPose>>&) override {}
  void staticEdgesChanged(const std::vector<StaticEdge>&) override {}
  void log(LogLevel, const std::string&) override {}
};

struct NodeScene {
  SinkListener listener;
  std::unique_ptr<NavigationSession> session;
  double t = 1.7e9;
  const std::string frame_id = "tracker";
  NodeScene() {
    session = std::make_unique<NavigationSession>(
        loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/bench/load_scene.yaml"), "", listener);
    session->start();
    for (int k = 0; k < 200; ++k) tick();  // warm-up: paths known, buffers allocated
    listener.warm = true;
  }
  void tick() {
    t += 1e-3;
    for (std::size_t i = 0; i < session->bodyCount(); ++i) {
      const RigidPose T = load::bodyPose(static_cast<int>(i), t - 1.7e9);
      const Quat q(T.R);
      TrackerMessage m;
      m.frame_id = &frame_id;
      m.stamp = t;
      m.receive_time = t;
      m.position = T.t;
      m.q_xyzw = Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
      if (session->ingest(i, m) != SampleOutcome::Accepted) std::abort();
    }
  }
};

}  // namespace

// One linear procedure: the scene, each profiled operation in turn (callgrind collects inside profileLoop), the
// report; kept in one function so the measured operations read top to bottom (scripts/profile_core.sh).
int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a Google benchmark
  if (argc < 2) {
    std::fprintf(stderr, "usage: profile_core <operation> [iterations]\n");
    return 2;
  }
  const std::string op = argv[1];
  const long n = argc > 2 ? std::atol(argv[2]) : 10000;
  if (op == "chain") {
    const ChainEdges edges;
    const UncertainTransform& T_tracker_ref = edges.T_tracker_ref;
    const UncertainTransform& T_tracker_pointer = edges.T_tracker_pointer;
    const UncertainTransform& T_ref_ct = edges.T_ref_ct;
    const UncertainTransform& T_pointer_tip = edges.T_pointer_tip;
    profileLoop(n, [&](long) {
      const UncertainTransform T_ct_tip = T_ref_ct.inverse() * T_tracker_ref.inverse() * T_tracker_pointer * T_pointer_tip;
      const PointErrorReport report = pointErrorReport(T_ct_tip, Vec3::Zero(), 0.95);
      g_sink = g_sink + report.position.bound;
    });
  } else if (op == "chain_tf2") {
    tf2::BufferCore buffer(ros::Duration(10.0));
    buffer.setTransform(toMsg(kPatientRefCt, "patient_ref", "ct", 0.0), "bench", true);
    buffer.setTransform(toMsg(kPointerTip, "pointer", "pointer_tip", 0.0), "bench", true);
    for (int i = 1; i <= 10; ++i) {
      buffer.setTransform(toMsg(kTrackerPatientRef, "tracker", "patient_ref", i), "bench", false);
      buffer.setTransform(toMsg(kTrackerPointer, "tracker", "pointer", i), "bench", false);
    }
    profileLoop(n, [&](long) {
      const geometry_msgs::TransformStamped T = buffer.lookupTransform("ct", "pointer_tip", ros::Time(0));
      g_sink = g_sink + T.transform.translation.x;
    });
  } else if (op == "latest" || op == "latest_nomemo") {
    OurScene s(op == "latest");
    LookupResult r;
    s.graph.tryLookup(kTarget, kSource, 0.0, Vec3::Zero(), 0.95, r);
    profileLoop(n, [&](long) {
      s.graph.tryLookup(kTarget, kSource, 0.0, Vec3::Zero(), 0.95, r);
      g_sink = g_sink + r.point.position.bound;
    });
    if (!r.ok()) std::fprintf(stderr, "%s\n", r.message.c_str());
  } else if (op == "latest_tf2") {
    PeerScene s;
    profileLoop(n, [&](long) {
      const geometry_msgs::TransformStamped T = s.buffer.lookupTransform(kTarget, kSource, ros::Time(0));
      g_sink = g_sink + T.transform.translation.x;
    });
  } else if (op == "interpolated") {
    OurScene s;
    const std::vector<double> stamps = interpolationStamps(s.newest);
    LookupResult r;
    s.graph.tryLookup(kTarget, kSource, stamps[0], Vec3::Zero(), 0.95, r);
    profileLoop(n, [&](long i) {
      s.graph.tryLookup(kTarget, kSource, stamps[static_cast<std::size_t>(i) % stamps.size()], Vec3::Zero(), 0.95, r);
      g_sink = g_sink + r.point.position.bound;
    });
    if (!r.ok()) std::fprintf(stderr, "%s\n", r.message.c_str());
  } else if (op == "interpolated_tf2") {
    PeerScene s;
    std::vector<ros::Time> stamps;
    for (double t : interpolationStamps(s.newest)) stamps.push_back(ros::Time(t));
    profileLoop(n, [&](long i) {
      const geometry_msgs::TransformStamped T =
          s.buffer.lookupTransform(kTarget, kSource, stamps[static_cast<std::size_t>(i) % stamps.size()]);
      g_sink = g_sink + T.transform.translation.x;
    });
  } else if (op == "insert") {
    OurScene s;
    const Pose p = pointerAt(s.newest);
    double t = s.newest;
    profileLoop(n, [&](long) {
      t += 1.0 / kRate;
      s.graph.addTrackedSample("pointer", t, p.R, p.t);
    });
  } else if (op == "insert_tf2") {
    PeerScene s;
    geometry_msgs::TransformStamped m = toMsg(pointerAt(s.newest), "tracker", "pointer", s.newest);
    double t = s.newest;
    profileLoop(n, [&](long) {
      t += 1.0 / kRate;
      m.header.stamp = ros::Time(t);
      s.buffer.setTransform(m, "bench");
    });
  } else if (op == "node_tick") {
    NodeScene s;
    profileLoop(n, [&](long) { s.tick(); });
  } else {
    std::fprintf(stderr, "unknown operation '%s'\n", op.c_str());
    return 2;
  }
  std::printf("%s: %ld iterations (sink %g)\n", op.c_str(), n, static_cast<double>(g_sink));
  return 0;
}
