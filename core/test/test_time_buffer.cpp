// TimeBuffer's storage (tracked_buffer.h): reserved once at the first sample, never reallocated as it fills (the
// doubling growth it replaces stalled the tracker thread at 1 kHz), with order and contents kept across the
// ring's wrap-around, clear() and reconfigure().
#include <gtest/gtest.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/tracked_buffer.h"

using namespace surgnav;

namespace {

struct Reading {
  Stamp stamp = 0.0;
  bool valid = true;
  long payload = 0;
};

BufferRules rules(std::size_t max_samples, double duration = 1e9) {
  BufferRules r;
  r.max_samples = max_samples;
  r.buffer_duration = duration;
  return r;
}

void insertRange(TimeBuffer<Reading>& b, long from, long to) {
  for (long k = from; k < to; ++k) ASSERT_EQ(b.insert(Reading{1.0 + 1e-3 * k, true, k}), InsertResult::Inserted);
}

// The samples are exactly payloads [first, last), in order, with their stamps.
void expectPayloads(const TimeBuffer<Reading>& b, long first, long last) {
  const std::vector<Reading> s = b.samples();
  ASSERT_EQ(s.size(), static_cast<std::size_t>(last - first));
  for (std::size_t i = 0; i < s.size(); ++i) {
    ASSERT_EQ(s[i].payload, first + static_cast<long>(i)) << "at " << i;
    ASSERT_EQ(s[i].stamp, Stamp(1.0 + 1e-3 * s[i].payload));
  }
}

}  // namespace

TEST(TimeBuffer, StorageIsReservedOnceAtTheFirstSample) {
  TimeBuffer<Reading> b(rules(10000));
  EXPECT_EQ(b.capacity(), 0u);  // an edge that never receives a sample costs no storage
  insertRange(b, 0, 1);
  const std::size_t cap = b.capacity();
  EXPECT_EQ(cap, 16384u);  // the power of two at or above max_samples
  insertRange(b, 1, 50000);  // fills, wraps around several times
  EXPECT_EQ(b.capacity(), cap);
  EXPECT_EQ(b.counters().count, 10000u);
  expectPayloads(b, 40000, 50000);
}

TEST(TimeBuffer, PrunedByAgeWhileFillingKeepsOrder) {
  // 2.5 s kept of a 1 kHz stream: the write position wraps while the ring is still being filled by age pruning.
  TimeBuffer<Reading> b(rules(16384, 2.5005));
  insertRange(b, 0, 40000);
  EXPECT_EQ(b.capacity(), 16384u);
  expectPayloads(b, 40000 - 2501, 40000);
}

TEST(TimeBuffer, ClearThenRefill) {
  TimeBuffer<Reading> b(rules(1000));
  insertRange(b, 0, 300);  // part of the ring constructed
  b.clear();
  EXPECT_EQ(b.counters().count, 0u);
  insertRange(b, 300, 2500);
  EXPECT_EQ(b.capacity(), 1024u);
  expectPayloads(b, 1500, 2500);
}

TEST(TimeBuffer, ReconfigureKeepsTheNewestSamples) {
  TimeBuffer<Reading> b(rules(1000));
  insertRange(b, 0, 1700);
  b.reconfigure(rules(100));
  EXPECT_EQ(b.capacity(), 128u);
  expectPayloads(b, 1600, 1700);
  insertRange(b, 1700, 1750);
  expectPayloads(b, 1650, 1750);
  b.reconfigure(rules(5000));
  EXPECT_EQ(b.capacity(), 8192u);
  insertRange(b, 1750, 9000);
  expectPayloads(b, 4000, 9000);
}

TEST(TimeBuffer, AbsurdMaxSamplesIsRefusedByName) {
  FrameGraph g;
  TrackedEdgeConfig c;
  c.rules.max_samples = kMaxBufferSamples + 1;
  try {
    g.setTracked("tracker", "pointer", c);
    FAIL() << "max_samples above the limit was accepted";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_samples"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(std::to_string(kMaxBufferSamples + 1)), std::string::npos) << e.what();
  }
  c.rules.max_samples = kMaxBufferSamples;
  EXPECT_NO_THROW(g.setTracked("tracker", "pointer", c));
}
