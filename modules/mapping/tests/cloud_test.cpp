#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <random>

#include "orbis/core/Error.h"
#include "orbis/mapping/Cloud.h"

using namespace orbis::mapping;

namespace {
PointCloud plane(double step, int n, float z = 0) {
  PointCloud c;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) c.xyz.emplace_back(static_cast<float>(i * step), static_cast<float>(j * step), z);
  return c;
}
}  // namespace

TEST(Cloud, VoxelGridKeepsOneCentroidAndMeanColourPerVoxel) {
  PointCloud c;
  c.xyz = {{0.01f, 0.01f, 0.01f}, {0.03f, 0.03f, 0.03f}, {0.12f, 0.0f, 0.0f}, {-0.01f, 0.0f, 0.0f}};
  c.rgb = {{0, 0, 0}, {100, 200, 50}, {10, 10, 10}, {7, 7, 7}};
  const PointCloud v = voxelDownsample(c, 0.05);
  ASSERT_EQ(v.size(), 3u);  // (0,0,0), (2,0,0), (-1,0,0) voxels
  EXPECT_TRUE(v.xyz[0].isApprox(Eigen::Vector3f(0.02f, 0.02f, 0.02f)));
  EXPECT_EQ(v.rgb[0][0], 50);
  EXPECT_EQ(v.rgb[0][1], 100);
  EXPECT_EQ(v.rgb[0][2], 25);
  EXPECT_TRUE(v.xyz[1].isApprox(Eigen::Vector3f(0.12f, 0, 0)));
  EXPECT_TRUE(v.xyz[2].isApprox(Eigen::Vector3f(-0.01f, 0, 0)));
  EXPECT_EQ(voxelDownsample(c, 0).size(), 4u);
}

TEST(Cloud, NearestNeighboursAreTheClosestOnesInOrder) {
  PointCloud c = plane(0.1, 5);
  const auto nn = nearestNeighbours(c, 4, 0.25);
  // The centre point (2, 2): its 4 neighbours at 0.1 m, never itself.
  const size_t centre = 2 * 5 + 2;
  ASSERT_EQ(nn[centre].size(), 4u);
  for (int j : nn[centre]) {
    EXPECT_NE(j, static_cast<int>(centre));
    EXPECT_NEAR((c.xyz[static_cast<size_t>(j)] - c.xyz[centre]).norm(), 0.1f, 1e-5);
  }
}

TEST(Cloud, NeighboursLieWithinTheSearchRadius) {
  PointCloud c = plane(0.1, 7);
  const auto nn = nearestNeighbours(c, 50, 0.15);
  // Within 0.15 m of a grid point of step 0.1: its 4 direct neighbours (the diagonals are 0.141).
  const size_t centre = 3 * 7 + 3;
  ASSERT_EQ(nn[centre].size(), 8u);
  for (size_t m = 0; m < nn[centre].size(); ++m) {
    const float d = (c.xyz[static_cast<size_t>(nn[centre][m])] - c.xyz[centre]).norm();
    EXPECT_LE(d, 0.15f);
    EXPECT_NEAR(d, m < 4 ? 0.1f : 0.1414f, 1e-3);  // nearest first
  }
  EXPECT_EQ(nn[0].size(), 3u);  // a corner: two direct neighbours and one diagonal
}

TEST(Cloud, FilterWithNormalsEqualsTheTwoSearches) {
  // A floor and a wall with noise near them: some kept points lose neighbours to the filter, so
  // both the shared lists and the second search are exercised.
  PointCloud c = plane(0.05, 24);
  for (int i = 0; i < 24; ++i)
    for (int k = 1; k < 16; ++k) c.xyz.emplace_back(1.2f, static_cast<float>(i * 0.05), static_cast<float>(k * 0.05));
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.2f), near(-0.04f, 0.04f);
  for (int i = 0; i < 120; ++i) c.xyz.emplace_back(u(rng), u(rng), std::abs(near(rng)) * 3 + (i % 3 == 0 ? 0.3f : 0.0f));
  for (size_t i = 0; i < c.size(); ++i) c.rgb.push_back({static_cast<uint8_t>(i % 256), 0, 0});
  const Eigen::Vector3f view(0.5f, 0.5f, 1.5f);
  for (const auto& [ok, nk] : {std::pair{20, 8}, std::pair{8, 8}, std::pair{8, 12}, std::pair{0, 8}}) {
    const PointCloud f = removeStatisticalOutliers(c, ok, 1.0, 0.2);
    const auto normals = estimateNormals(f, nearestNeighbours(f, nk, 0.2), view);
    const FilteredCloud g = filterWithNormals(c, ok, 1.0, nk, 0.2, view);
    ASSERT_EQ(g.cloud.size(), f.size()) << ok << " " << nk;
    ASSERT_EQ(g.normals.size(), f.size());
    ASSERT_EQ(g.cloud.rgb.size(), f.rgb.size());
    for (size_t i = 0; i < f.size(); ++i) {
      EXPECT_EQ(g.cloud.xyz[i], f.xyz[i]);
      EXPECT_EQ(g.cloud.rgb[i], f.rgb[i]);
      EXPECT_EQ(g.normals[i], normals[i]) << "point " << i << ", outlier_k " << ok << ", normal_k " << nk;
    }
    if (ok > 0) EXPECT_LT(f.size(), c.size());
  }
}

TEST(Cloud, StatisticalOutlierRemovalDropsIsolatedPointsOnly) {
  PointCloud c = plane(0.05, 30);  // 900 points, 1.5 m square
  const size_t inliers = c.size();
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.5f);
  for (int i = 0; i < 20; ++i) c.xyz.emplace_back(u(rng), u(rng), 0.3f + u(rng));  // floating noise
  const PointCloud f = removeStatisticalOutliers(c, 20, 1.0, 0.25);
  size_t kept_plane = 0, kept_noise = 0;
  for (const auto& p : f.xyz) (std::abs(p.z()) < 1e-6 ? kept_plane : kept_noise)++;
  EXPECT_EQ(kept_noise, 0u);
  EXPECT_GE(kept_plane, inliers * 85 / 100);  // the plane's border points have fewer neighbours
  EXPECT_EQ(removeStatisticalOutliers(c, 0, 1.0, 0.25).size(), c.size());  // k = 0: off
}

TEST(Cloud, NormalsSeparateGroundFromAWall) {
  PointCloud c = plane(0.05, 20);  // floor z = 0
  const size_t floor = c.size();
  for (int i = 0; i < 20; ++i)
    for (int k = 1; k < 20; ++k) c.xyz.emplace_back(1.2f, static_cast<float>(i * 0.05), static_cast<float>(k * 0.05));  // wall x = 1.2
  const auto nn = nearestNeighbours(c, 8, 0.2);
  const auto normals = estimateNormals(c, nn, Eigen::Vector3f(0.5f, 0.5f, 1.5f));
  // Oriented towards the viewpoint: the floor's normal points up.
  EXPECT_GT(normals[5 * 20 + 5].z(), 0.99f);
  EXPECT_LT(normals[floor + 5 * 19 + 10].x(), -0.99f);
  const auto ground = segmentGround(c, normals, 30, 0.3);
  size_t floor_ground = 0, wall_ground = 0;
  for (size_t i = 0; i < c.size(); ++i)
    if (ground[i]) (i < floor ? floor_ground : wall_ground)++;
  EXPECT_GE(floor_ground, floor * 9 / 10);
  EXPECT_EQ(wall_ground, 0u);
  // A horizontal roof above the height limit is not ground.
  PointCloud roof = plane(0.05, 10, 2.0f);
  const auto rn = estimateNormals(roof, nearestNeighbours(roof, 8, 0.2), Eigen::Vector3f(0, 0, 0));
  for (bool g : segmentGround(roof, rn, 30, 0.3)) EXPECT_FALSE(g);
}

TEST(Cloud, StereoPairWithAKnownDisparityGivesItsDepth) {
  // A random texture; the right image is the left shifted by 16 px: depth = bf / 16 everywhere.
  cv::Mat left(240, 320, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(left, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(left, left, cv::Size(3, 3), 0.8);
  cv::Mat right = cv::Mat::zeros(left.size(), left.type());
  left(cv::Rect(16, 0, left.cols - 16, left.rows)).copyTo(right(cv::Rect(0, 0, left.cols - 16, left.rows)));
  orbis::map::Camera cam;
  cam.fx = cam.fy = 400, cam.cx = 160, cam.cy = 120, cam.baseline_m = 0.2, cam.width = 320, cam.height = 240;
  CloudParams p;
  p.min_depth_m = 1.0, p.max_depth_m = 20, p.pixel_step = 4;
  for (const std::string m : {"sgbm", "bm", "sgbm/2"}) {
    p.matcher = m.substr(0, m.find('/'));
    p.decimation = m == "sgbm/2" ? 2 : 1;  // half-size images: half the disparity, the same depth
    p.pixel_step = m == "sgbm/2" ? 2 : 4;
    p.block_size = 7;
    const PointCloud c = stereoCloud(left, right, cam, p);
    ASSERT_GT(c.size(), 1000u) << m;
    std::vector<float> z;
    for (const auto& x : c.xyz) z.push_back(x.z());
    std::nth_element(z.begin(), z.begin() + static_cast<long>(z.size() / 2), z.end());
    EXPECT_NEAR(z[z.size() / 2], 400 * 0.2 / 16, 0.05) << m;
    // The whole width is matched, also left of the disparity search range (80 px here): a point
    // at u < 40 px is at x < -1.5 m.
    float min_x = 0;
    for (const auto& x : c.xyz) min_x = std::min(min_x, x.x());
    EXPECT_LT(min_x, -1.5f) << m;
    size_t outside = 0;  // left of what the right camera sees: no true match exists
    for (const auto& x : c.xyz) outside += x.x() < (16 - 1 - 160) * 5.0f / 400;
    EXPECT_LT(outside, c.size() / 50) << m;  // measured: sgbm 0.2 %, bm 1.1 %
    EXPECT_TRUE(c.coloured());  // grey from the grey image
  }
  // Depth limits: a maximum nearer than the scene leaves nothing.
  p.max_depth_m = 4.0;
  EXPECT_TRUE(stereoCloud(left, right, cam, p).empty());
  EXPECT_THROW(stereoCloud(left, right(cv::Rect(0, 0, 100, 100)), cam, p), orbis::core::InputError);
}

TEST(Cloud, ParamsRefuseAnEvenBlockAndAnEmptyDepthRange) {
  CloudParams p;
  p.block_size = 4;
  p.max_depth_m = 0.5;
  std::vector<std::string> problems;
  p.checkConsistency(problems);
  EXPECT_EQ(problems.size(), 2u);
}
