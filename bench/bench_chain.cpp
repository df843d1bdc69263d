// The navigation chain "pointer tip in CT", ct <- patient_ref <- tracker -> pointer -> pointer_tip (two
// inverses), composed with covariance, worst-case sources and the bounds at the tip, against
// tf2::BufferCore::lookupTransform on the same tree in the same run (tf2 computes no covariance).
// Reported by scripts/run_bench.sh as "ratio chain_with_covariance_vs_tf2 <ours / tf2>".
#include <benchmark/benchmark.h>

#include <geometry_msgs/TransformStamped.h>
#include <tf2/buffer_core.h>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

#include "bench_scene.h"

using namespace surgnav;
using namespace surgnav::bench;

namespace {

void ours(benchmark::State& state) {
  const ChainEdges edges;
  const UncertainTransform& T_tracker_ref = edges.T_tracker_ref;
  const UncertainTransform& T_tracker_pointer = edges.T_tracker_pointer;
  const UncertainTransform& T_ref_ct = edges.T_ref_ct;
  const UncertainTransform& T_pointer_tip = edges.T_pointer_tip;
  for (auto _ : state) {
    const UncertainTransform T_ct_tip = T_ref_ct.inverse() * T_tracker_ref.inverse() * T_tracker_pointer * T_pointer_tip;
    const PointErrorReport report = pointErrorReport(T_ct_tip, Vec3::Zero(), 0.95);
    benchmark::DoNotOptimize(report);
  }
}

void peer(benchmark::State& state) {
  tf2::BufferCore buffer(ros::Duration(10.0));
  buffer.setTransform(toMsg(kPatientRefCt, "patient_ref", "ct", 0.0), "bench", true);
  buffer.setTransform(toMsg(kPointerTip, "pointer", "pointer_tip", 0.0), "bench", true);
  for (int i = 1; i <= 10; ++i) {
    buffer.setTransform(toMsg(kTrackerPatientRef, "tracker", "patient_ref", i), "bench", false);
    buffer.setTransform(toMsg(kTrackerPointer, "tracker", "pointer", i), "bench", false);
  }
  for (auto _ : state) {
    geometry_msgs::TransformStamped T = buffer.lookupTransform("ct", "pointer_tip", ros::Time(0));
    benchmark::DoNotOptimize(T);
  }
}

}  // namespace

BENCHMARK(ours)->Name("chain_with_covariance_vs_tf2/ours");
BENCHMARK(peer)->Name("chain_with_covariance_vs_tf2/peer");

BENCHMARK_MAIN();
