#include <gtest/gtest.h>

#include "orbis/core/Strings.h"

using namespace orbis::core;

TEST(Strings, ParseDoubleStrict) {
  EXPECT_DOUBLE_EQ(*parseDouble(" 1.5 "), 1.5);
  EXPECT_DOUBLE_EQ(*parseDouble("-2e3"), -2000.0);
  EXPECT_FALSE(parseDouble("1.5m"));
  EXPECT_FALSE(parseDouble(""));
  EXPECT_FALSE(parseDouble("abc"));
  EXPECT_FALSE(parseDouble("1e999"));
}

TEST(Strings, ParseIntStrict) {
  EXPECT_EQ(*parseInt("42"), 42);
  EXPECT_EQ(*parseInt("+7"), 7);
  EXPECT_EQ(*parseInt("-7"), -7);
  EXPECT_FALSE(parseInt("4.2"));
  EXPECT_FALSE(parseInt("99999999999999999999999"));
}

TEST(Strings, ParseBool) {
  EXPECT_TRUE(*parseBool("Yes"));
  EXPECT_FALSE(*parseBool("off"));
  EXPECT_FALSE(parseBool("maybe"));
}

TEST(Strings, EditDistanceAndSuggestion) {
  EXPECT_EQ(editDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(editDistance("", "abc"), 3u);
  EXPECT_EQ(closestMatch("stero", {"stereo", "imu", "gps"}), "stereo");
  EXPECT_EQ(closestMatch("zzzzzz", {"stereo", "imu", "gps"}), "");
  EXPECT_EQ(didYouMean("gap_factr", {"gap_factor"}), " (did you mean 'gap_factor'?)");
}

TEST(Strings, SplitKeepsEmptyFields) {
  auto f = split("a,,b", ",");
  ASSERT_EQ(f.size(), 3u);
  EXPECT_EQ(f[1], "");
  EXPECT_EQ(split("a  b", " ", true).size(), 2u);
}

TEST(Strings, FormatDoubleRoundTrips) {
  for (double v : {0.1, 1.0 / 3.0, 1e-12, 12345.678, -0.0}) {
    EXPECT_EQ(*parseDouble(formatDouble(v)), v);
  }
  EXPECT_EQ(formatDouble(3.0), "3");
}
