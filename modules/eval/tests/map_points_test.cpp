// False map points against a known world: points on the ground are true, points off it false,
// and a monocular map at another scale and in another frame is judged through its keyframes.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/eval/MapPoints.h"

using namespace orbis;

namespace {
Eigen::Isometry3d pose(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  // Camera looking straight down (z forward = world -z), x right = world x.
  T.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}
}  // namespace

TEST(FalseMapPoints, PointsOffTheSurfacesAreCountedInTheirKeyframesFrame) {
  sim::World world;
  world.addGround(-100, -100, 100, 100, 0.0, world.addTexture(sim::Texture{}));
  io::Trajectory gt, kfs;
  // The estimate lives in another frame (shifted and rotated) at half the scale.
  Eigen::Isometry3d T_est_world = Eigen::Isometry3d::Identity();
  T_est_world.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_est_world.translation() = Eigen::Vector3d(5, -3, 2);
  const double s = 0.5;
  auto toEst = [&](const Eigen::Isometry3d& T_world_cam) {
    Eigen::Isometry3d T = T_est_world * T_world_cam;
    T.translation() = s * T.translation();
    return T;
  };
  for (int i = 0; i < 5; ++i) {
    const Eigen::Isometry3d T = pose(10.0 * i, 3.0 * i * i, 40);
    gt.push_back({100.0 + i, T});
    kfs.push_back({100.0 + i, toEst(T)});
  }
  std::vector<eval::MapPointRecord> points;
  auto add = [&](int kf, const Eigen::Vector3d& world_point) {
    Eigen::Vector3d p = T_est_world * world_point;
    eval::MapPointRecord r;
    r.id = static_cast<long>(points.size());
    r.position = s * p;
    r.observations = 2;
    r.reference_time_s = 100.0 + kf;
    points.push_back(r);
  };
  for (int i = 0; i < 8; ++i) add(i % 5, Eigen::Vector3d(3.0 * i, -2.0 * i, 0.1));  // on the ground (10 cm)
  add(2, Eigen::Vector3d(20, 5, 5.0));   // 5 m above it
  add(3, Eigen::Vector3d(-7, 1, -2.0));  // 2 m below it
  eval::MapPointRecord orphan = points.front();
  orphan.reference_time_s = 50;  // no keyframe there
  points.push_back(orphan);
  const auto r = eval::falseMapPoints(points, kfs, gt, world);
  EXPECT_NEAR(r.scale, 2.0, 1e-6);
  EXPECT_EQ(r.points, 10u);
  EXPECT_EQ(r.unmatched, 1u);
  EXPECT_EQ(r.false_points, 2u);
  EXPECT_NEAR(r.percent(), 20.0, 1e-9);
  EXPECT_NEAR(r.median_distance_m, 0.1, 1e-6);
}

TEST(FalseMapPoints, ReadsWhatTheRunWritesAndNamesTheBadLine) {
  const std::string path = testing::TempDir() + "/map_points.csv";
  std::ofstream(path) << "# id,x,y,z,observations,reference_keyframe_time_s\n3,1.5,2,3,4,100.25\n";
  const auto pts = eval::readMapPoints(path);
  ASSERT_EQ(pts.size(), 1u);
  EXPECT_EQ(pts[0].id, 3);
  EXPECT_EQ(pts[0].observations, 4u);
  EXPECT_DOUBLE_EQ(pts[0].reference_time_s, 100.25);
  std::ofstream(path) << "# header\n1,2,3\n";
  try {
    eval::readMapPoints(path);
    FAIL() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":2:"), std::string::npos) << e.what();
  }
}

TEST(CloudToSurface, MeasuresTheDistanceAfterTheGivenTransform) {
  sim::World world;
  world.addGround(-50, -50, 50, 50, 0.0, world.addTexture(sim::Texture{}));
  // A cloud 0.1 m above the ground in a frame turned 90 degrees about x and shifted: the given
  // transform brings it back onto z = 0.1.
  core::Sim3 T(1.0, Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix(), Eigen::Vector3d(1, 2, 3));
  std::vector<Eigen::Vector3f> cloud;
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d world_point(0.05 * i - 25, 0.02 * i - 10, i < 900 ? 0.1 : 0.5);  // 10 % at 0.5 m
    cloud.push_back(T.applyInverse(world_point).cast<float>());
  }
  const auto r = eval::cloudToSurface(cloud, T, world, 500);
  EXPECT_EQ(r.points, 500u);
  EXPECT_NEAR(r.median_m, 0.1, 1e-5);
  EXPECT_NEAR(r.within_0_05_percent, 0.0, 1e-9);
  EXPECT_GT(r.p90_m, 0.09);
  const auto id = eval::cloudToSurface(cloud, core::Sim3{}, world);  // not transformed: far off
  EXPECT_GT(id.median_m, 1.0);
  EXPECT_EQ(eval::cloudToSurface({}, T, world).points, 0u);
}
