#include <gtest/gtest.h>

#include <cmath>

#include "orbis/inertial/Imu.h"

using namespace orbis::inertial;

namespace {
ImuSample gyro(double t, const Eigen::Vector3d& w, const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  ImuSample s;
  s.time_s = t;
  s.gyro_rad_s = w;
  s.has_gyro = true;
  s.R_vehicle_imu = R;
  return s;
}
}  // namespace

TEST(GyroIntegrator, ConstantRateGivesTheAngle) {
  GyroIntegrator g;
  for (int k = 0; k <= 200; ++k) EXPECT_TRUE(g.add(gyro(0.01 * k, {0, 0, 0.5})));  // 0.5 rad/s about z, 2 s
  const auto R = g.rotation(0.25, 1.25);
  ASSERT_TRUE(R);
  EXPECT_NEAR(Eigen::AngleAxisd(*R).angle(), 0.5, 1e-9);
  EXPECT_NEAR((Eigen::AngleAxisd(*R).axis() - Eigen::Vector3d::UnitZ()).norm(), 0, 1e-9);
}

TEST(GyroIntegrator, MountingRotationTurnsRatesIntoTheVehicleFrame) {
  GyroIntegrator g;
  const Eigen::Matrix3d R_vehicle_imu = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (int k = 0; k <= 100; ++k) g.add(gyro(0.01 * k, {0, 0, 1.0}, R_vehicle_imu));
  const auto R = g.rotation(0, 0.5);
  ASSERT_TRUE(R);
  EXPECT_NEAR((Eigen::AngleAxisd(*R).axis() - R_vehicle_imu * Eigen::Vector3d::UnitZ()).norm(), 0, 1e-9);
}

TEST(GyroIntegrator, RefusesUncoveredIntervalsGapsAndBadSamples) {
  GyroIntegrator g;
  EXPECT_FALSE(g.add(gyro(0, {NAN, 0, 0})));
  ImuSample no_gyro;
  EXPECT_FALSE(g.add(no_gyro));
  for (int k = 0; k <= 10; ++k) g.add(gyro(0.01 * k, {0, 0, 1}));
  EXPECT_FALSE(g.add(gyro(0.05, {0, 0, 1})));  // not after the last sample
  EXPECT_FALSE(g.rotation(-0.1, 0.05));         // starts before the samples
  EXPECT_FALSE(g.rotation(0.05, 0.2));          // ends after them
  g.add(gyro(0.5, {0, 0, 1}));                  // a 0.4 s gap
  EXPECT_FALSE(g.rotation(0.05, 0.45));
  EXPECT_TRUE(g.rotation(0.01, 0.09));
}

TEST(GyroIntegrator, ForgettingOldSamplesKeepsRecentIntegrals) {
  GyroIntegrator g;
  for (int k = 0; k <= 300; ++k) g.add(gyro(0.01 * k, {0.1, 0, 0}));
  const auto before = g.rotation(2.0, 2.5);
  g.forgetBefore(1.5);
  EXPECT_LT(g.size(), 200u);
  EXPECT_EQ(g.added(), 301u);
  const auto after = g.rotation(2.0, 2.5);
  ASSERT_TRUE(before && after);
  EXPECT_TRUE(before->isApprox(*after, 1e-15));
  EXPECT_FALSE(g.rotation(1.0, 1.2));
}
