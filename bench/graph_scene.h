// The frame-graph scene of the tf2 comparisons (bench_frame_graph.cpp) and of the instruction-count profile
// (profile_core.cpp): tracker -> patient_ref and tracker -> pointer tracked at 250 Hz with full 10 s buffers,
// patient_ref -> ct and pointer -> pointer_tip static; the same scene in a tf2::BufferCore.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <tf2/buffer_core.h>

#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

#include "bench_scene.h"

namespace surgnav::bench {

constexpr double kRate = 250.0;      // Hz
constexpr double kBuffer = 10.0;     // s
constexpr double kStart = 1000.0;    // s, first stamp
constexpr int kSamples = static_cast<int>(kRate * kBuffer);

// A slow, smooth motion of both bodies about 1.5 m from the camera.
inline Pose patientRefAt(double t) {
  return {matrixFromRpy(0.1 + 0.01 * std::sin(t), -0.2, 0.3), Vec3(0.05, -0.02 + 0.001 * std::sin(t), -1.50)};
}
inline Pose pointerAt(double t) {
  return {matrixFromRpy(-0.4, 0.2 + 0.2 * std::sin(0.5 * t), 1.0 + 0.1 * t),
          Vec3(0.12 + 0.02 * std::sin(t), 0.04, -1.45)};
}

inline Mat6 diagCov(double st, double sr) {
  Vec6 s;
  s << st, st, 2 * st, sr, sr, 0.5 * sr;
  return s.cwiseAbs2().asDiagonal();
}

inline FrameGraphConfig graphConfig(bool memo) {
  FrameGraphConfig c;
  c.memoize_lookups = memo;
  return c;
}

struct OurScene {
  FrameGraph graph;
  double newest = 0.0;
  explicit OurScene(bool memo = true) : graph(graphConfig(memo)) {
    TrackedEdgeConfig cfg;
    cfg.rules.buffer_duration = kBuffer;
    cfg.rules.max_age = 1e9;  // benchmark clocks are synthetic
    cfg.default_covariance = diagCov(2.5e-4, 1e-3);
    graph.setTracked("tracker", "patient_ref", cfg);
    graph.setTracked("tracker", "pointer", cfg);
    graph.addStatic(StaticEdge::measured("patient_ref", "ct", kPatientRefCt.R, kPatientRefCt.t, diagCov(5e-4, 2e-3)));
    graph.addStatic(StaticEdge::measured("pointer", "pointer_tip", kPointerTip.R, kPointerTip.t, diagCov(2e-4, 0.0)));
    for (int k = 0; k < kSamples; ++k) insert(kStart + k / kRate);
  }
  void insert(double t) {
    const Pose a = patientRefAt(t), b = pointerAt(t);
    graph.addTrackedSample("patient_ref", t, a.R, a.t);
    graph.addTrackedSample("pointer", t, b.R, b.t);
    newest = t;
  }
};

struct PeerScene {
  tf2::BufferCore buffer{ros::Duration(kBuffer)};
  double newest = 0.0;
  PeerScene() {
    buffer.setTransform(toMsg(kPatientRefCt, "patient_ref", "ct", 0.0), "bench", true);
    buffer.setTransform(toMsg(kPointerTip, "pointer", "pointer_tip", 0.0), "bench", true);
    for (int k = 0; k < kSamples; ++k) insert(kStart + k / kRate);
  }
  void insert(double t) {
    buffer.setTransform(toMsg(patientRefAt(t), "tracker", "patient_ref", t), "bench");
    buffer.setTransform(toMsg(pointerAt(t), "tracker", "pointer", t), "bench");
    newest = t;
  }
};

inline const std::string kTarget = "ct", kSource = "pointer_tip";

// Query stamps between samples, spread uniformly over the buffer (skipping its first and last 50 ms).
inline std::vector<double> interpolationStamps(double newest) {
  std::vector<double> stamps;
  const int n = 997;  // prime, so the phase within a sample interval varies
  const double span = kBuffer - 0.2;
  for (int i = 0; i < n; ++i) stamps.push_back(newest - kBuffer + 0.1 + span * (i + 0.37) / n);
  return stamps;
}

}  // namespace surgnav::bench
