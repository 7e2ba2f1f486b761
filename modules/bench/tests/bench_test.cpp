#include <gtest/gtest.h>

#include <set>

#include "orbis/bench/Bench.h"

using namespace orbis::bench;

TEST(Bench, AReductionFromZeroIsNotApplicable) {
  const Metric zero = reduction("lost-frame reduction", 0, 0, 70);
  EXPECT_TRUE(zero.not_applicable);
  EXPECT_EQ(zero.verdict(), "n/a");
  const Metric half = reduction("lost-frame reduction", 10, 5, 70);
  EXPECT_FALSE(half.not_applicable);
  EXPECT_DOUBLE_EQ(half.value, 50);
  EXPECT_EQ(half.verdict(), "NO");
  EXPECT_EQ(reduction("r", 10, 0, 70).verdict(), "yes");
  EXPECT_EQ(reduction("r", 10, 20, 70).verdict(), "NO");  // worse: a negative reduction
  EXPECT_EQ((Metric{"frames", "", 3, 0, ""}).verdict(), "");
}

TEST(Bench, SpreadOfRepeats) {
  const Spread s = spread({1.3, 0.9, 1.1, 1.6});
  EXPECT_EQ(s.n, 4u);
  EXPECT_DOUBLE_EQ(s.median, 1.2);
  EXPECT_DOUBLE_EQ(s.min, 0.9);
  EXPECT_DOUBLE_EQ(s.max, 1.6);
  EXPECT_DOUBLE_EQ(spread({2.0, 1.0, 3.0}).median, 2.0);
  EXPECT_EQ(spread({}).n, 0u);
}

TEST(Bench, CasesHaveUniqueNamesAndDescriptions) {
  const auto all = cases(defaultOptions());
  std::set<std::string> names;
  for (const auto& c : all) {
    EXPECT_TRUE(names.insert(c.name).second) << c.name;
    EXPECT_FALSE(c.description.empty()) << c.name;
    EXPECT_TRUE(c.run) << c.name;
  }
  EXPECT_TRUE(names.count("gps-slam-car") && names.count("kitti-snippet") && names.count("sim-car-1km"));
}
