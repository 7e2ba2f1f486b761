#include <gtest/gtest.h>

#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationPointCloud.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <unistd.h>

#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"
#include "orbis/pipeline/Outputs.h"

using namespace orbis;

TEST(LidarScans, EveryScanOfTheLabelInOrderWithoutNonFinitePoints) {
  const auto dir = std::filesystem::temp_directory_path() / ("orbis_lidar_scans_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto log = (dir / "l.rawlog").string();
  {
    io::RawlogWriter w(log);
    for (int k = 0; k < 3; ++k) {
      auto cloud = mrpt::obs::CObservationPointCloud::Create();
      auto points = mrpt::maps::CSimplePointsMap::Create();
      points->insertPoint(1.0f + k, 2, 3);
      points->insertPoint(std::numeric_limits<float>::quiet_NaN(), 0, 0);  // a no-return beam
      points->insertPoint(4, std::numeric_limits<float>::infinity(), 0);
      cloud->pointcloud = points;
      cloud->sensorLabel = k == 1 ? "OTHER" : "LIDAR";
      cloud->sensorPose = mrpt::poses::CPose3D(0.5, 0, 1.9, 0, 0, 0);
      cloud->timestamp = io::fromUnixSeconds(100.0 + k);
      w.write(*cloud);
      auto imu = mrpt::obs::CObservationIMU::Create();
      imu->sensorLabel = "LIDAR";  // same label, not a scan: skipped
      imu->timestamp = io::fromUnixSeconds(100.5 + k);
      w.write(*imu);
    }
  }
  std::vector<double> times;
  std::vector<size_t> sizes;
  std::vector<Eigen::Isometry3d> poses;
  std::vector<float> xs;
  auto collect = [&](double t, const Eigen::Isometry3d& T, const std::vector<Eigen::Vector3f>& pts) {
    times.push_back(t);
    sizes.push_back(pts.size());
    poses.push_back(T);
    for (const auto& p : pts) {
      EXPECT_TRUE(p.allFinite());
      xs.push_back(p.x());
    }
  };
  pipeline::forEachLidarScan(log, "LIDAR", std::nullopt, collect);
  ASSERT_EQ(times.size(), 2u);
  EXPECT_NEAR(times[0], 100.0, 1e-6);
  EXPECT_NEAR(times[1], 102.0, 1e-6);
  EXPECT_EQ(sizes, (std::vector<size_t>{1, 1}));
  EXPECT_EQ(xs, (std::vector<float>{1.0f, 3.0f}));
  EXPECT_NEAR(poses[0].translation().z(), 1.9, 1e-9);  // the observation's own sensor pose
  // The [sensors] override replaces it; an empty label reads nothing.
  times.clear();
  poses.clear();
  Eigen::Isometry3d over = Eigen::Isometry3d::Identity();
  over.translation() = Eigen::Vector3d(0, 0, 2.5);
  pipeline::forEachLidarScan(log, "LIDAR", over, collect);
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_NEAR(poses[1].translation().z(), 2.5, 1e-9);
  times.clear();
  pipeline::forEachLidarScan(log, "", std::nullopt, collect);
  EXPECT_TRUE(times.empty());
  std::filesystem::remove_all(dir);
}
