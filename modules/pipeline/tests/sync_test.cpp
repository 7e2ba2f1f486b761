#include <gtest/gtest.h>

#include "orbis/core/Error.h"
#include "orbis/pipeline/SensorSync.h"

using namespace orbis;
using namespace orbis::pipeline;

namespace {
PreparedFrame frame(long index, double t) {
  PreparedFrame p;
  p.index = index;
  p.time_s = t;
  p.frame.id = index;
  p.frame.time_s = t;
  return p;
}
io::GpsFix fix(double t, double east_m) {
  io::GpsFix f;
  f.time_s = t;
  f.latitude_deg = 48.0;
  f.longitude_deg = 11.0 + east_m / 74000.0;  // ~74 km per degree of longitude at 48 deg
  f.altitude_m = 500;
  f.fix_quality = 1;
  f.hdop = 1.0;
  f.message = "GGA";
  return f;
}
inertial::ImuSample imu(double t) {
  inertial::ImuSample s;
  s.time_s = t;
  s.has_gyro = true;
  return s;
}
}  // namespace

TEST(SensorSync, HoldsAFrameUntilTheLogIsPastItsLookahead) {
  SyncParams p;
  p.lookahead_s = 1.0;
  SensorSync sync(p, gnss::GnssParams{});
  // A log at 10 Hz camera, 5 Hz GPS, 100 Hz IMU, in time order.
  std::vector<SyncedFrame> out;
  for (int k = 0; k <= 300; ++k) {  // 3 s in 10 ms steps
    const double t = 100.0 + 0.01 * k;
    sync.addTime(t);
    sync.addImu(imu(t));
    if (k % 20 == 0) sync.addGps(fix(t, 10.0 * (t - 100.0)), Eigen::Vector3d(0, 0, 1.5));
    if (k % 10 == 5) {
      sync.addFrame(frame(k / 10, t));
      for (auto& f : sync.release()) out.push_back(std::move(f));
      // Released frames are all at least 1 s older than the newest time stamp.
      for (const auto& f : out) EXPECT_LE(f.frame.time_s + p.lookahead_s, t + 1e-9);
    }
  }
  EXPECT_EQ(out.size(), 18u);  // frames up to 101.75: GPS (102.8) is 1 s past them
  EXPECT_GT(sync.held(), 0u);
  for (auto& f : sync.release(true)) out.push_back(std::move(f));
  ASSERT_EQ(out.size(), 30u);
  EXPECT_EQ(sync.held(), 0u);
  EXPECT_GT(sync.releasedEarly(), 0);
  size_t gps = 0, imu_total = 0, imu_frames = 0;
  for (size_t i = 0; i < out.size(); ++i) {
    const auto& f = out[i];
    EXPECT_EQ(f.frame.index, static_cast<long>(i));
    gps += f.gps.size();
    imu_total += f.imu.size();
    imu_frames += f.imu_since_previous_frame.size();
    // The frame's own IMU samples lie in (previous frame, this frame].
    for (const auto& s : f.imu_since_previous_frame) {
      EXPECT_LE(s.time_s, f.frame.time_s);
      if (i > 0) {
        EXPECT_GT(s.time_s, out[i - 1].frame.time_s);
      }
    }
    EXPECT_EQ(f.frame.frame.sensors.imu.size(), f.imu_since_previous_frame.size());
    // Its GPS position, interpolated: 10 m/s east from t = 100.
    if (f.frame.frame.sensors.gps) {
      EXPECT_NEAR(f.frame.frame.sensors.gps->time_s, f.frame.time_s, 1e-9);
    }
  }
  EXPECT_EQ(gps, 16u);          // every GPS observation handed on once, with the first frame after it arrived
  EXPECT_EQ(imu_total, 301u);   // and every IMU sample
  EXPECT_LE(imu_frames, 301u);
  // The first frame comes with every fix of its lookahead window: the ones after it too.
  ASSERT_FALSE(out.front().gps.empty());
  EXPECT_GT(out.front().gps.back().fix.time_s, out.front().frame.time_s);
  ASSERT_TRUE(out[10].frame.frame.sensors.gps);
  const double east_0 = out[0].frame.frame.sensors.gps->enu.x();
  EXPECT_NEAR(out[10].frame.frame.sensors.gps->enu.x() - east_0, 10.0, 0.2);
}

TEST(SensorSync, AStalledClockReleasesFramesEarlyAndNearestModeTakesTheClosestFix) {
  SyncParams p;
  p.lookahead_s = 5.0;
  p.max_held_frames = 3;
  p.gps_mode = "nearest";
  p.gps_nearest_tolerance_s = 0.05;
  SensorSync sync(p, gnss::GnssParams{});
  sync.addGps(fix(0.0, 0), Eigen::Vector3d::Zero());
  sync.addGps(fix(1.0, 10), Eigen::Vector3d::Zero());
  sync.addGps(fix(2.0, 20), Eigen::Vector3d::Zero());
  std::vector<SyncedFrame> out;
  for (int k = 0; k < 6; ++k) {
    sync.addFrame(frame(k, 0.98 + 0.5 * k));  // no time stamps beyond the frames: the lookahead never passes
    for (auto& f : sync.release()) out.push_back(std::move(f));
  }
  EXPECT_EQ(out.size(), 3u);
  EXPECT_EQ(sync.held(), 3u);
  EXPECT_EQ(sync.releasedEarly(), 3);
  ASSERT_TRUE(out[0].frame.frame.sensors.gps);  // 0.98: the fix at 1.0 is within 0.05 s
  EXPECT_DOUBLE_EQ(out[0].frame.frame.sensors.gps->time_s, 1.0);
  EXPECT_FALSE(out[1].frame.frame.sensors.gps);  // 1.48: none within 0.05 s
  ASSERT_TRUE(out[2].frame.frame.sensors.gps);   // 1.98
  EXPECT_DOUBLE_EQ(out[2].frame.frame.sensors.gps->time_s, 2.0);
}

TEST(SyncParams, RejectsAnUnknownGpsMode) {
  SyncParams p;
  p.gps_mode = "closest";
  EXPECT_THROW(p.validate(), core::ConfigError);
}
