#include <gtest/gtest.h>

#include "orbis/io/Time.h"

using namespace orbis::io;

TEST(Time, NanosecondsSurviveRoundTripToMrptTicks) {
  const int64_t ns = 1403715273262142976LL;  // EuRoC stamp
  const auto t = fromUnixNanoseconds(ns);
  // MRPT ticks are 100 ns: the stamp is kept to 100 ns.
  EXPECT_NEAR(toUnixSeconds(t), 1403715273.2621430, 1e-7);
  EXPECT_EQ(fromUnixNanoseconds(ns + 20), t);
  EXPECT_NE(fromUnixNanoseconds(ns + 100), t);
}

TEST(Time, UnixSecondsAgreeWithMrptClock) {
  EXPECT_NEAR(mrpt::Clock::toDouble(fromUnixSeconds(1700000000.25)), 1700000000.25, 1e-6);
  EXPECT_NEAR(toUnixSeconds(mrpt::Clock::fromDouble(12.5)), 12.5, 1e-9);
}

TEST(Time, ParsesKittiAndExifDates) {
  int64_t ns = 0;
  ASSERT_TRUE(parseDateTimeUtc("2011-09-29 13:54:59.995847336", ns));
  // 2011-09-29T13:54:59Z = 1317304499 s since the epoch.
  EXPECT_EQ(ns, 1317304499LL * 1000000000LL + 995847336LL);
  ASSERT_TRUE(parseExifDateTime("2014:10:19 18:20:51", ns));
  EXPECT_EQ(ns, 1413742851LL * 1000000000LL);
  EXPECT_FALSE(parseDateTimeUtc("yesterday", ns));
  EXPECT_FALSE(parseDateTimeUtc("2011-13-29 13:54:59", ns));
}
