// PnP RANSAC on synthetic correspondences with noise and outliers.
#include <gtest/gtest.h>

#include <random>

#include "orbis/tracking/Pnp.h"

using namespace orbis::tracking;

TEST(Pnp, RecoversThePoseDespiteOutliers) {
  const Camera cam{700, 700, 600, 180, 0.5, 1200, 370};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.5);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.5, -0.2, 1.0);
  std::vector<Eigen::Vector3d> world;
  std::vector<cv::Point2f> image;
  size_t outliers = 0;
  while (world.size() < 300) {
    const Eigen::Vector3d Xc(8 * u(rng), 2 * u(rng), 12 + 8 * u(rng));
    const double px = cam.fx * Xc.x() / Xc.z() + cam.cx, py = cam.fy * Xc.y() / Xc.z() + cam.cy;
    if (!cam.inImage(px, py)) continue;
    world.push_back(T.inverse() * Xc);
    if (world.size() % 3 == 0) {  // a third are wrong matches anywhere in the image
      image.emplace_back(static_cast<float>(cam.width * (0.5 + 0.5 * u(rng))), static_cast<float>(cam.height * (0.5 + 0.5 * u(rng))));
      ++outliers;
    } else {
      image.emplace_back(static_cast<float>(px + noise(rng)), static_cast<float>(py + noise(rng)));
    }
  }
  const auto r = solvePnpRansac(world, image, cam, 42);
  ASSERT_TRUE(r.ok);
  EXPECT_LT((r.T_cw.translation() - T.translation()).norm(), 0.05);
  EXPECT_LT(Eigen::AngleAxisd(r.T_cw.linear().transpose() * T.linear()).angle(), 0.005);
  EXPECT_GE(r.inliers.size(), world.size() - outliers - 10);
  EXPECT_LE(r.inliers.size(), world.size() - outliers + 10);
  // Deterministic for a seed.
  const auto again = solvePnpRansac(world, image, cam, 42);
  EXPECT_EQ(again.inliers, r.inliers);
  EXPECT_FALSE(solvePnpRansac({world.begin(), world.begin() + 3}, {image.begin(), image.begin() + 3}, cam, 1).ok);
}
