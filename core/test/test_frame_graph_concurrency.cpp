// Frame graph under concurrent writers and readers: no torn reads, readers see only written transforms.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace {

// Writer k's n-th sample of T_tracker_body_k encodes (k, n) in the transform: t = (k, n, stamp) and
// R = Exp(n * 1e-4 * axis_k). A reader checks that R, t and the stamp all belong to the same (k, n).
Vec3 axisOf(int k) { return Vec3(1.0 + k, 0.5 * k - 1.0, 2.0).normalized(); }
Mat3 rotationOf(int k, double n) { return expSO3(axisOf(k) * (n * 1e-4)); }

TEST(FrameGraphConcurrency, FourWritersFourReadersNoTornReads) {
  // Deterministic in what it checks: each writer inserts a fixed sequence with its own synthetic stamps
  // (1 ms apart), so descheduling on a loaded machine changes only how reads and writes interleave, never
  // which results are correct; readers run until every writer is done. (A wall-clock version failed once on a
  // loaded 2-core machine: a writer descheduled for over a second made its stamp a "time jump" that cleared
  // every buffer under a reader.)
  constexpr int kBodies = 4;
  constexpr int kSamples = 20000;
  FrameGraph g;
  TrackedEdgeConfig cfg;
  cfg.rules.max_age = 1e6;           // staleness is not what this test is about
  cfg.rules.buffer_duration = 1.0;   // 1000 samples: writers prune while readers read
  cfg.default_covariance = Mat6::Identity() * 1e-6;
  for (int k = 0; k < kBodies; ++k) {
    g.setTracked("tracker", "body" + std::to_string(k), cfg);
    g.addStatic(StaticEdge::measured("body" + std::to_string(k), "tip" + std::to_string(k), Mat3::Identity(), Vec3(0, 0, 0.1)));
  }
  std::atomic<int> writers_left{kBodies};
  std::atomic<long> writes{0}, reads{0}, bad{0}, failed{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < kBodies; ++k) {
    threads.emplace_back([&, k] {
      const std::string body = "body" + std::to_string(k);
      for (int n = 1; n <= kSamples; ++n) {
        const double stamp = 1000.0 + 1e-3 * n;
        g.addTrackedSample(body, stamp, rotationOf(k, n), Vec3(k, n, stamp));
        writes.fetch_add(1, std::memory_order_relaxed);
        if (n % 64 == 0) std::this_thread::yield();
      }
      writers_left.fetch_sub(1);
    });
  }
  for (int r = 0; r < 4; ++r) {
    threads.emplace_back([&, r] {
      LookupResult res;
      long i = 0;
      while (writers_left.load(std::memory_order_relaxed) > 0) {
        const int k = static_cast<int>((i + r) % kBodies);
        const bool via_tip = (i % 2) == 1;
        ++i;
        g.tryLookup("tracker", (via_tip ? "tip" : "body") + std::to_string(k), 0.0, Vec3::Zero(), 0.95, res);
        if (res.status == LookupStatus::NoData) continue;  // before the first sample
        if (!res.ok()) {
          failed.fetch_add(1);
          continue;
        }
        reads.fetch_add(1, std::memory_order_relaxed);
        UncertainTransform T = res.T_target_source;
        if (via_tip) T = T * UncertainTransform(Mat3::Identity(), Vec3(0, 0, -0.1));
        const Vec3 t = T.translation();
        const double n = std::round(t.y());
        const bool ok = std::abs(t.x() - k) < 1e-9 && std::abs(t.y() - n) < 1e-6 &&
                        std::abs(t.z() - res.stamp) < 1e-9 &&
                        (T.rotation() - rotationOf(k, n)).cwiseAbs().maxCoeff() < 1e-9 &&
                        std::abs(T.messageCovariance()(0, 0) - 1e-6) < 1e-12;
        if (!ok) bad.fetch_add(1);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_EQ(failed.load(), 0);
  EXPECT_GT(reads.load(), 100);
  EXPECT_EQ(writes.load(), kBodies * kSamples);
  // Buffers stayed bounded by age (1 s) even at full writer speed.
  for (const TrackedEdgeInfo& e : g.trackedEdges()) {
    const std::vector<TrackedSample> s = g.trackedSamples(e.child);
    EXPECT_LE(s.back().stamp - s.front().stamp, 1.0 + 1e-9);
    EXPECT_EQ(s.back().stamp, Stamp(1000.0 + 1e-3 * kSamples));
  }
}

// Structural changes (replace a static edge, listing) while readers run: readers see the old or the new
// edge, never a mixture.
TEST(FrameGraphConcurrency, ReplaceStaticWhileReading) {
  FrameGraph g;
  g.addStatic(StaticEdge::measured("patient_ref", "ct", Mat3::Identity(), Vec3(0, 0, 0)));
  std::atomic<bool> stop{false};
  std::atomic<long> bad{0}, reads{0};
  std::thread writer([&] {
    for (int n = 1; !stop.load(); ++n) {
      g.replaceStatic(StaticEdge::measured("patient_ref", "ct", expSO3(Vec3(0, 0, 1e-3 * n)), Vec3(n, 2.0 * n, 0), Mat6::Identity() * (1e-8 * n)));
      if (n % 16 == 0) (void)g.listFrames();
    }
  });
  std::vector<std::thread> readers;
  for (int r = 0; r < 3; ++r) {
    readers.emplace_back([&] {
      LookupResult res;
      while (!stop.load()) {
        g.tryLookup("patient_ref", "ct", 0.0, Vec3::Zero(), 0.95, res);
        if (!res.ok()) {
          bad.fetch_add(1);
          continue;
        }
        const double n = res.T_target_source.translation().x();
        const bool ok = std::abs(res.T_target_source.translation().y() - 2.0 * n) < 1e-12 &&
                        (res.T_target_source.rotation() - expSO3(Vec3(0, 0, 1e-3 * n))).cwiseAbs().maxCoeff() < 1e-12 &&
                        (n == 0.0 || std::abs(res.T_target_source.messageCovariance()(0, 0) - 1e-8 * n) < 1e-15);
        if (!ok) bad.fetch_add(1);
        reads.fetch_add(1);
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  stop = true;
  writer.join();
  for (std::thread& t : readers) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GT(reads.load(), 100);
}

}  // namespace
}  // namespace surgnav
