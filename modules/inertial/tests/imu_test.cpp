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

namespace {
ImuSample full(double t, const Eigen::Vector3d& accel, const Eigen::Vector3d& w) {
  ImuSample s = gyro(t, w);
  s.accel_m_s2 = accel;
  s.has_accel = true;
  return s;
}
}  // namespace

TEST(ImuSync, InterpolatesBetweenJitteredSamples) {
  // 200 Hz with up to 1 ms of jitter: accel ramps linearly, so interpolation is exact.
  std::vector<ImuSample> v;
  const double jitter[] = {0.0, 0.0008, -0.0006, 0.0003, -0.0009, 0.0005};
  for (int k = 0; k < 6; ++k) {
    const double t = 0.005 * k + jitter[k];
    v.push_back(full(t, {t * 10, 0, 9.8}, {0, 0, t}));
  }
  const auto s = sampleAt(v, 0.0123, "interpolate", 0.001);
  ASSERT_TRUE(s);
  EXPECT_NEAR(s->accel_m_s2.x(), 0.123, 1e-9);
  EXPECT_NEAR(s->gyro_rad_s.z(), 0.0123, 1e-9);
  EXPECT_DOUBLE_EQ(s->time_s, 0.0123);
}

TEST(ImuSync, NearestOnlyWithinTheTolerance) {
  std::vector<ImuSample> v{full(0.000, {1, 0, 9.8}, {}), full(0.005, {2, 0, 9.8}, {}), full(0.010, {3, 0, 9.8}, {})};
  const auto near = sampleAt(v, 0.0056, "nearest", 0.001);
  ASSERT_TRUE(near);
  EXPECT_EQ(near->accel_m_s2.x(), 2);
  EXPECT_FALSE(sampleAt(v, 0.0075, "nearest", 0.001));  // 2.5 ms from either
  EXPECT_TRUE(sampleAt(v, 0.0075, "interpolate", 0.001));
}

TEST(ImuSync, MissingAndNonFiniteSamplesLeaveNoReading) {
  // A 0.3 s gap (dropped samples) cannot be interpolated; a NaN sample is skipped.
  std::vector<ImuSample> v{full(0.0, {0, 0, 9.8}, {}), full(0.3, {0, 0, 9.8}, {}), full(0.302, {NAN, 0, 9.8}, {})};
  EXPECT_FALSE(sampleAt(v, 0.15, "interpolate", 0.001));
  EXPECT_TRUE(sampleAt(v, 0.3005, "interpolate", 0.001));  // the nearest, 0.5 ms away
  const auto s = sampleAt(v, 0.3019, "nearest", 0.002);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->time_s, 0.3);  // not the NaN one at 0.302
  EXPECT_FALSE(sampleAt({}, 0.0, "interpolate", 0.001));
}

TEST(Gravity, DirectionFromTheAccelerometerInTheVehicleFrame) {
  // IMU mounted rolled 90 degrees: its y axis is the vehicle's up.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  std::vector<ImuSample> v;
  for (int k = 0; k < 10; ++k) {
    ImuSample s = full(0.005 * k, R.transpose() * Eigen::Vector3d(0.05 * (k % 2 ? 1 : -1), 0, 9.80665), {});
    s.R_vehicle_imu = R;
    v.push_back(s);
  }
  const auto down = gravityDirection(v, 9.80665, 0.3);
  ASSERT_TRUE(down);
  EXPECT_LT((*down - Eigen::Vector3d(0, 0, -1)).norm(), 1e-9);
  // Braking at 3 m/s^2: |f| = 10.25, refused.
  for (auto& s : v) s.accel_m_s2 = R.transpose() * Eigen::Vector3d(3.0, 0, 9.80665);
  EXPECT_FALSE(gravityDirection(v, 9.80665, 0.3));
}
