// Shared by the navigation session's gtests: a small scene, a listener that records what the session publishes,
// a fake clock that feeds tracker samples as it advances, and message builders.
#pragma once

#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include <unistd.h>

#include "surgnav/core/navigation_session.h"
#include "surgnav/core/rotation.h"

namespace surgnav::session_test {

/// tracker -> patient_ref, patient_ref2, pointer (tracked, fixed sigmas 0.1 mm / 1 mrad); pointer -> pointer_tip
/// (0.16 m); patient_ref -> ct (a registration, exact); us_probe tracked and unrelated to the tip's chain. The
/// watch tip_in_ct is guarded by the check second_reference (patient_ref2 in patient_ref).
inline const char* kScene = R"(
frames: [tracker]
tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /ref, max_age: 0.1,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
  - {frame: patient_ref2, parent: tracker, topic: /ref2, max_age: 0.1,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
  - {frame: pointer, parent: tracker, topic: /pointer, max_age: 0.1,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
  - {frame: us_probe, parent: tracker, topic: /probe, max_age: 0.1,
     error_model: {type: fixed, sigmas: [1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]}}
static_edges:
  - {parent: pointer, child: pointer_tip, translation: [0, 0, -0.16], sigmas: [2e-4, 2e-4, 2e-4, 0, 0, 0]}
  - {parent: patient_ref, child: ct, translation: [0.01, 0.02, 0.03]}
watches:
  - {name: tip_in_ct, target: ct, source: pointer_tip}
  - {name: probe_in_tracker, target: tracker, source: us_probe}
consistency_checks:
  - {name: second_reference, frame_a: patient_ref, frame_b: patient_ref2, confidence: 0.999, guards: [tip_in_ct]}
)";

enum Body : std::size_t { kRef = 0, kRef2 = 1, kPointer = 2, kProbe = 3 };

/// Everything the session handed to its listener, in order.
struct Recorder : SessionListener {
  struct WatchMessage {
    std::string name, status;
    bool valid = false;
    Stamp stamp;
    Vec3 point = Vec3::Zero();
  };
  std::vector<WatchMessage> watches;
  std::vector<CheckState> checks;
  std::vector<std::pair<std::string, Stamp>> samples;
  std::vector<std::string> logs;
  std::size_t static_announcements = 0;

  void watchUpdated(const SessionWatch& w) override {
    watches.push_back({w.config.name, toString(w.result.status), w.result.ok(), w.result.stamp,
                       w.result.ok() ? w.result.point.point.position : Vec3::Zero()});
  }
  void checkUpdated(const CheckState& c) override { checks.push_back(c); }
  void bodySample(std::size_t, const TrackedBodyConfig& b, Stamp stamp, const RigidPose&) override {
    samples.emplace_back(b.frame, stamp);
  }
  void chainSample(const KinematicChainEdges&, Stamp, const std::vector<std::pair<const ChainJoint*, RigidPose>>&) override {}
  void staticEdgesChanged(const std::vector<StaticEdge>&) override { ++static_announcements; }
  void log(LogLevel, const std::string& text) override { logs.push_back(text); }

  std::vector<WatchMessage> of(const std::string& name) const {
    std::vector<WatchMessage> out;
    for (const auto& m : watches)
      if (m.name == name) out.push_back(m);
    return out;
  }
};

/// A tracker message of a body at `t` (graph time = receive time), pose T_tracker_body.
inline TrackerMessage message(const std::string& frame_id, Stamp t, const RigidPose& T) {
  static thread_local std::string id;
  id = frame_id;
  TrackerMessage m;
  m.frame_id = &id;
  m.stamp = t;
  m.receive_time = t;
  m.position = T.t;
  m.q_xyzw = quaternionToXyzw(quaternionFromMatrix(T.R));
  return m;
}

/// The scene's nominal poses: the reference 1.2 m in front of the tracker, the second reference beside it, the
/// pointer tip near the reference.
inline RigidPose refPose() { return RigidPose{matrixFromRpy(0.1, -0.2, 0.3), Vec3(0.05, -0.02, -1.2)}; }
inline RigidPose ref2Pose() { return RigidPose{matrixFromRpy(0.1, -0.2, 0.35), Vec3(0.17, 0.01, -1.19)}; }
inline RigidPose pointerPose() { return RigidPose{matrixFromRpy(0.5, 0.1, -0.2), Vec3(0.0, 0.05, -1.0)}; }
inline RigidPose probePose() { return RigidPose{Mat3::Identity(), Vec3(-0.2, 0.0, -1.1)}; }

/// A fake session clock: sleep() advances it (and the wall clock) and calls `feed` with the new time, which
/// ingests the tracker samples due by then.
struct FakeClock : Clock {
  Stamp t;
  double wall = 0.0;
  bool stop_session_clock = false;  ///< the session clock stops (a bag that ended) while the wall clock runs
  std::function<void(Stamp)> feed;
  Stamp now() override { return t; }
  double wallSeconds() override { return wall; }
  bool sleep(double s) override {
    wall += s;
    if (!stop_session_clock) t += s;
    if (feed) feed(t);
    return true;
  }
};

/// A temporary directory, removed with its files.
struct TempDir {
  TempDir() {
    char templ[] = "/tmp/surgnav_session_XXXXXX";
    path = ::mkdtemp(templ);
  }
  ~TempDir() { std::system(("rm -rf '" + path + "'").c_str()); }
  std::string path;
};

}  // namespace surgnav::session_test
