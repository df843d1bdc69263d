// The frame graph against tf2::BufferCore on the same scene, in the same process:
//   tracker -> patient_ref, tracker -> pointer   tracked at 250 Hz, 10 s buffers full (2500 samples each)
//   patient_ref -> ct, pointer -> pointer_tip    static
// query "pointer_tip in ct" (T_ct_pointer_tip). Ours computes the covariance, the worst-case sources and the
// point report at the tip (rms, bound, worst case); tf2 returns the bare transform.
//
// Pairs (scripts/run_bench.sh prints "ratio <name> <ours/peer>" from real_time):
//   graph_lookup_latest_vs_tf2        time 0 (latest common time; both bodies share the tracker's stamps)
//   graph_lookup_interpolated_vs_tf2  explicit stamps between samples, cycling uniformly over the 10 s buffer
//   graph_insert_vs_tf2               one sample into a full buffer (ours: default covariance of the edge)
//   graph_4_readers_vs_tf2            4 reader threads doing latest lookups while 1 writer inserts both bodies
//                                     at 1 kHz; real_time per iteration is wall time / lookups per thread,
//                                     measured identically on both sides.
#include <benchmark/benchmark.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <thread>

#include <geometry_msgs/TransformStamped.h>
#include <tf2/buffer_core.h>

#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

#include "bench_scene.h"
#include "graph_scene.h"

using namespace surgnav;
using namespace surgnav::bench;

namespace {

// ----- lookups -----------------------------------------------------------------------------------------------

void latestOurs(benchmark::State& state) {
  OurScene s(state.range(0) != 0);
  LookupResult r;
  for (auto _ : state) {
    s.graph.tryLookup(kTarget, kSource, 0.0, Vec3::Zero(), 0.95, r);
    benchmark::DoNotOptimize(r.point.position.bound);
  }
  if (!r.ok()) state.SkipWithError(r.message.c_str());
}

void latestPeer(benchmark::State& state) {
  PeerScene s;
  geometry_msgs::TransformStamped out;
  for (auto _ : state) {
    out = s.buffer.lookupTransform(kTarget, kSource, ros::Time(0));
    benchmark::DoNotOptimize(out.transform.translation.x);
  }
}

void interpolatedOurs(benchmark::State& state) {
  OurScene s;
  const std::vector<double> stamps = interpolationStamps(s.newest);
  LookupResult r;
  std::size_t i = 0;
  for (auto _ : state) {
    s.graph.tryLookup(kTarget, kSource, stamps[i], Vec3::Zero(), 0.95, r);
    if (++i == stamps.size()) i = 0;
    benchmark::DoNotOptimize(r.point.position.bound);
  }
  if (!r.ok()) state.SkipWithError(r.message.c_str());
}

void interpolatedPeer(benchmark::State& state) {
  PeerScene s;
  std::vector<ros::Time> stamps;
  for (double t : interpolationStamps(s.newest)) stamps.push_back(ros::Time(t));
  geometry_msgs::TransformStamped out;
  std::size_t i = 0;
  for (auto _ : state) {
    out = s.buffer.lookupTransform(kTarget, kSource, stamps[i]);
    if (++i == stamps.size()) i = 0;
    benchmark::DoNotOptimize(out.transform.translation.x);
  }
}

// ----- insert ------------------------------------------------------------------------------------------------

void insertOurs(benchmark::State& state) {
  OurScene s;
  const Pose p = pointerAt(s.newest);
  double t = s.newest;
  for (auto _ : state) {
    t += 1.0 / kRate;
    s.graph.addTrackedSample("pointer", t, p.R, p.t);
  }
}

void insertPeer(benchmark::State& state) {
  PeerScene s;
  geometry_msgs::TransformStamped m = toMsg(pointerAt(s.newest), "tracker", "pointer", s.newest);
  double t = s.newest;
  for (auto _ : state) {
    t += 1.0 / kRate;
    m.header.stamp = ros::Time(t);
    s.buffer.setTransform(m, "bench");
  }
}

// ----- 4 readers + 1 writer at 1 kHz -------------------------------------------------------------------------

template <class Scene>
struct Shared {
  std::unique_ptr<Scene> scene;
  std::atomic<bool> stop{false};
  std::thread writer;
  template <class... Args>
  void start(Args... args) {
    scene = std::make_unique<Scene>(args...);
    stop = false;
    writer = std::thread([this] {
      double t = scene->newest;
      auto next = std::chrono::steady_clock::now();
      while (!stop.load(std::memory_order_relaxed)) {
        next += std::chrono::milliseconds(1);
        std::this_thread::sleep_until(next);
        t += 1e-3;
        scene->insert(t);
      }
    });
  }
  void finish() {
    stop = true;
    writer.join();
    scene.reset();
  }
};
Shared<OurScene> g_ours;
Shared<PeerScene> g_peer;

void readersOurs(benchmark::State& state) {
  if (state.thread_index() == 0) g_ours.start(state.range(0) != 0);
  LookupResult r;
  for (auto _ : state) {
    g_ours.scene->graph.tryLookup(kTarget, kSource, 0.0, Vec3::Zero(), 0.95, r);
    benchmark::DoNotOptimize(r.point.position.bound);
  }
  if (!r.ok()) state.SkipWithError(r.message.c_str());
  if (state.thread_index() == 0) g_ours.finish();
}

void readersPeer(benchmark::State& state) {
  if (state.thread_index() == 0) g_peer.start();
  geometry_msgs::TransformStamped out;
  for (auto _ : state) {
    out = g_peer.scene->buffer.lookupTransform(kTarget, kSource, ros::Time(0));
    benchmark::DoNotOptimize(out.transform.translation.x);
  }
  if (state.thread_index() == 0) g_peer.finish();
}

}  // namespace

BENCHMARK(latestOurs)->Name("graph_lookup_latest_vs_tf2/ours")->Arg(1);
BENCHMARK(latestPeer)->Name("graph_lookup_latest_vs_tf2/peer");
BENCHMARK(interpolatedOurs)->Name("graph_lookup_interpolated_vs_tf2/ours");
BENCHMARK(interpolatedPeer)->Name("graph_lookup_interpolated_vs_tf2/peer");
BENCHMARK(insertOurs)->Name("graph_insert_vs_tf2/ours");
BENCHMARK(insertPeer)->Name("graph_insert_vs_tf2/peer");
BENCHMARK(readersOurs)->Name("graph_4_readers_vs_tf2/ours")->Arg(1)->Threads(4)->UseRealTime();
BENCHMARK(readersPeer)->Name("graph_4_readers_vs_tf2/peer")->Threads(4)->UseRealTime();
// The same without the per-thread lookup memo (every lookup composes the chain): the cost of the computation.
BENCHMARK(latestOurs)->Name("graph_lookup_latest_nomemo_vs_tf2/ours")->Arg(0);
BENCHMARK(latestPeer)->Name("graph_lookup_latest_nomemo_vs_tf2/peer");
BENCHMARK(readersOurs)->Name("graph_4_readers_nomemo_vs_tf2/ours")->Arg(0)->Threads(4)->UseRealTime();
BENCHMARK(readersPeer)->Name("graph_4_readers_nomemo_vs_tf2/peer")->Threads(4)->UseRealTime();

BENCHMARK_MAIN();
