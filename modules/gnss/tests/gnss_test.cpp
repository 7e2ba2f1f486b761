// GNSS fix filter (every rejection rule), interpolation to frame times, and the SLAM-to-ENU
// alignment on degenerate and good paths.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "orbis/gnss/Alignment.h"
#include "orbis/gnss/Gnss.h"

using namespace orbis;
using namespace orbis::gnss;

namespace {
constexpr double kLat0 = 48.137, kLon0 = 11.575;
io::GpsFix fixAt(double t, double east_m, double north_m, int quality = io::kFixGps, double hdop = 1.0) {
  io::GpsFix f;
  f.time_s = t;
  f.latitude_deg = kLat0 + north_m / 111195.0;
  f.longitude_deg = kLon0 + east_m / (111195.0 * std::cos(kLat0 * M_PI / 180));
  f.altitude_m = 500;
  f.fix_quality = quality;
  f.hdop = hdop;
  return f;
}
}  // namespace

TEST(FixFilter, RejectsAndCountsEachKindOfBadFix) {
  GnssParams p;
  FixFilter filter(p);
  ASSERT_TRUE(filter.add(fixAt(0, 0, 0)));
  io::GpsFix nan = fixAt(1, 1, 0);
  nan.latitude_deg = NAN;
  EXPECT_FALSE(filter.add(nan));
  io::GpsFix zero = fixAt(1, 1, 0);
  zero.latitude_deg = zero.longitude_deg = 0;
  EXPECT_FALSE(filter.add(zero));
  EXPECT_FALSE(filter.add(fixAt(1, 1, 0, io::kFixInvalid)));
  EXPECT_FALSE(filter.add(fixAt(1, 1, 0, io::kFixGps, 9.0)));  // HDOP above 5
  io::GpsFix sigma = fixAt(1, 1, 0);
  sigma.hdop = NAN;
  sigma.sigma_east_m = sigma.sigma_north_m = 40;
  EXPECT_FALSE(filter.add(sigma));
  EXPECT_FALSE(filter.add(fixAt(0, 0.5, 0)));  // same time stamp as the accepted one
  EXPECT_FALSE(filter.add(fixAt(1, 100, 0)));  // 100 m in 1 s
  const auto ok = filter.add(fixAt(1, 10, 0));  // 10 m/s is fine
  ASSERT_TRUE(ok);
  EXPECT_NEAR(ok->enu.x(), 10, 0.05);
  EXPECT_NEAR(ok->enu.y(), 0, 0.05);
  EXPECT_NEAR(ok->sigma_m, 3.0, 1e-9);  // HDOP 1 x UERE 3 m
  const auto& r = filter.rejected();
  for (const char* why : {"no_position", "zero_coordinates", "fix_quality", "hdop", "sigma", "stale_or_duplicated_time", "jump"})
    EXPECT_EQ(r.count(why) ? r.at(why) : 0, 1) << why;
  EXPECT_EQ(filter.accepted(), 2);
  EXPECT_EQ(filter.total(), 9);
}

TEST(FixFilter, ReanchorsAfterConsistentJumpsAndHonoursTheConfiguredOrigin) {
  GnssParams p;
  p.jump_reset_fixes = 3;
  p.origin = "48.137 11.575 500";
  FixFilter filter(p);
  ASSERT_TRUE(filter.add(fixAt(0, 0, 0)));
  EXPECT_FALSE(filter.add(fixAt(1, 500, 0)));
  EXPECT_FALSE(filter.add(fixAt(2, 505, 0)));
  const auto third = filter.add(fixAt(3, 510, 0));  // three consistent fixes: the receiver moved
  ASSERT_TRUE(third);
  EXPECT_NEAR(third->enu.x(), 510, 3.0);  // the test converts metres to degrees on a sphere
  EXPECT_EQ(filter.reanchored(), 1);
  GnssParams bad;
  bad.origin = "91 0 0";
  std::string error;
  EXPECT_FALSE(bad.isValid(&error));
  EXPECT_NE(error.find("origin"), std::string::npos);
}

TEST(GpsTrack, InterpolatesBetweenFixesAndNotAcrossOutages) {
  GpsTrack track(2.0);
  track.add({0.0, {0, 0, 0}, 1});
  track.add({1.0, {10, 0, 0}, 2});
  track.add({5.0, {50, 0, 0}, 1});  // 4 s gap: an outage
  ASSERT_TRUE(track.at(0.25));
  EXPECT_NEAR(track.at(0.25)->enu.x(), 2.5, 1e-12);
  EXPECT_DOUBLE_EQ(track.at(0.25)->sigma_m, 2);
  EXPECT_TRUE(track.at(1.0));
  EXPECT_FALSE(track.at(3.0));   // inside the outage
  EXPECT_FALSE(track.at(-1.0));  // before the first fix
  EXPECT_FALSE(track.at(6.0));   // the receiver stopped
}

namespace {
Eigen::Isometry3d truthSlamToEnu() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX())).toRotationMatrix();
  T.translation() = Eigen::Vector3d(30, -20, 2);
  return T;
}
}  // namespace

TEST(Alignment, RefusesAStraightPathAndRecoversTheTransformOnACurvedOne) {
  const Eigen::Isometry3d T = truthSlamToEnu();
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 1.0);
  std::vector<Eigen::Vector3d> slam, enu;
  for (int i = 0; i < 60; ++i) {  // straight 120 m
    const Eigen::Vector3d e(2.0 * i, 0, 0);
    enu.push_back(e + Eigen::Vector3d(noise(rng), noise(rng), 0) * 0.1);
    slam.push_back(T.inverse() * e);
  }
  AlignmentOptions o;
  EXPECT_FALSE(align(slam, enu, o).valid);
  EXPECT_NE(align(slam, enu, o).status.find("straight"), std::string::npos);
  // Then a 90-degree turn and 60 m north, with 1 m noise and a few 30 m outliers.
  for (int i = 1; i <= 30; ++i) {
    const Eigen::Vector3d e(118, 2.0 * i, 0);
    Eigen::Vector3d measured = e + Eigen::Vector3d(noise(rng), noise(rng), 0);
    if (i % 10 == 0) measured.x() += 30;
    enu.push_back(measured);
    slam.push_back(T.inverse() * e);
  }
  const Alignment a = align(slam, enu, o);
  ASSERT_TRUE(a.valid) << a.status;
  EXPECT_EQ(a.inliers, slam.size() - 3);
  EXPECT_LT(Eigen::AngleAxisd(a.R.transpose() * T.linear()).angle(), 0.01);
  EXPECT_LT((a.t - T.translation()).norm(), 1.0);
  EXPECT_LT(a.rmse_horizontal_m, 1.6);
  // Similarity for mono: the SLAM map at a third of the scale.
  std::vector<Eigen::Vector3d> small;
  for (const auto& p : slam) small.push_back(p / 3.0);
  AlignmentOptions os = o;
  os.with_scale = true;
  const Alignment s = align(small, enu, os);
  ASSERT_TRUE(s.valid) << s.status;
  EXPECT_NEAR(s.scale, 3.0, 0.05);
}
