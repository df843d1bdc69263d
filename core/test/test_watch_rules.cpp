// The publishing rules shared by the session's watches and the OpenIGTLink bridge (watch_rules.h).
#include <gtest/gtest.h>

#include "surgnav/core/watch_rules.h"

using namespace surgnav;

TEST(WatchGate, RequestedOrChangedInStampOrderOneValidPerStamp) {
  WatchGate g;
  EXPECT_TRUE(g.admit(false, "NO_DATA", 1.0, false));   // the first result always goes out
  EXPECT_FALSE(g.admit(false, "NO_DATA", 1.1, false));  // unchanged, not requested
  EXPECT_TRUE(g.admit(false, "NO_DATA", 1.1, true));    // requested (an update of the chain)
  EXPECT_TRUE(g.admit(true, "OK", 1.2, false));         // a change of validity goes out unrequested
  EXPECT_FALSE(g.admit(true, "OK", 1.2, true));         // one valid message per stamp
  EXPECT_TRUE(g.admit(true, "OK", 1.3, true));
  EXPECT_FALSE(g.admit(false, "STALE", 1.25, false));   // older than what was published: dropped, changed or not
  EXPECT_TRUE(g.admit(false, "STALE", 1.4, false));
  EXPECT_TRUE(g.admit(false, "MISSING", 1.4, false));   // a change of status at the same stamp goes out
  EXPECT_TRUE(g.admit(false, "MISSING", 1.4, true));    // an invalid verdict may repeat a stamp when requested
  g.reset();                                            // a new timeline
  EXPECT_TRUE(g.admit(true, "OK", 0.5, true));
  EXPECT_EQ(g.state().lastStamp(), Stamp(0.5));
}

TEST(RateLimitedGate, ChangesAtOnceOthersAtTheRateWithOnePeriodOfCredit) {
  using C = RateLimitedGate::Clock;
  RateLimitedGate g;
  const C::time_point t0{};
  const auto period = std::chrono::milliseconds(20);  // 50 Hz
  EXPECT_TRUE(g.admit(true, "OK", 1.0, t0, period));
  EXPECT_FALSE(g.admit(true, "OK", 1.01, t0 + std::chrono::milliseconds(10), period));
  EXPECT_TRUE(g.admit(false, "STALE", 1.011, t0 + std::chrono::milliseconds(11), period));  // a change: at once
  // 60 Hz input under the 50 Hz limit: 50 of 60 go out over a second (the credit of one period, not 30 Hz).
  int sent = 0;
  for (int k = 1; k <= 60; ++k) {
    const auto now = t0 + std::chrono::milliseconds(11) + std::chrono::microseconds(16667 * k);
    sent += g.admit(false, "STALE", 1.0 + k / 60.0, now, period) ? 1 : 0;
  }
  EXPECT_GE(sent, 49);
  EXPECT_LE(sent, 51);
}
