// Far stereo matches in pose optimisation: synthetic stereo with known depth noise.
#include <gtest/gtest.h>

#include <random>

#include "orbis/tracking/Optimizer.h"

using namespace orbis;
using namespace orbis::tracking;

namespace {
// KITTI-like rig: bf = 388 px m; the close threshold 35 baselines is 18.9 m.
const Camera kCam{718, 718, 620, 188, 0.54, 1241, 376};
constexpr double kCloseM = 35 * 0.54;

struct Scene {
  Map map;
  Frame frame;
};

/** Points made by a first stereo frame at the origin, as the tracker makes them: each from its
 * keypoint and its measured disparity, with pixel noise `sigma_px` on u, v and the disparity (a
 * far point's depth is then metres off: 13 % at 100 m); `close` of them at 6-18 m, `far` at
 * 40-200 m. The second frame, at the true pose `T_cw`, observes the true points with the same
 * noise. */
Scene makeScene(const Eigen::Isometry3d& T_cw, int close, int far, double sigma_px, uint32_t seed, double far_bias_px = 0) {
  Scene s;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, sigma_px);
  std::uniform_real_distribution<double> u(100, kCam.width - 100), v(60, kCam.height - 60), near_z(6, 18), far_z(40, 200);
  const size_t n = static_cast<size_t>(close + far);
  // The keyframe that owns the points: one keypoint per point.
  Frame anchor;
  anchor.id = 0;
  anchor.features.keypoints.assign(n, cv::KeyPoint(cv::Point2f(0, 0), 31.f, 0.f, 0.f, 0));
  anchor.features.descriptors = cv::Mat::zeros(static_cast<int>(n), 32, CV_8U);
  anchor.u_right.assign(n, -1.0);
  anchor.depth_m.assign(n, -1.0);
  anchor.close.assign(n, false);
  anchor.map_points.assign(n, -1);
  anchor.outlier.assign(n, false);
  const long kf = s.map.addKeyFrame(anchor);
  Frame& f = s.frame;
  f.id = 1;
  f.features.descriptors.create(0, 32, CV_8U);
  for (int i = 0; i < close + far; ++i) {
    const double z = i >= close ? far_z(rng) : near_z(rng), u0 = u(rng), v0 = v(rng);
    const Eigen::Vector3d X((u0 - kCam.cx) * z / kCam.fx, (v0 - kCam.cy) * z / kCam.fy, z);  // world = first camera
    const double bias = i >= close ? far_bias_px : 0.0;
    const double zm = kCam.bf() / std::max(0.5, kCam.bf() / z + noise(rng) + bias);
    const double um = u0 + noise(rng), vm = v0 + noise(rng);
    const long pid = s.map.addMapPoint(Eigen::Vector3d((um - kCam.cx) * zm / kCam.fx, (vm - kCam.cy) * zm / kCam.fy, zm), kf, i);
    const Eigen::Vector3d c = T_cw * X;
    const double u1 = kCam.fx * c.x() / c.z() + kCam.cx + noise(rng), v1 = kCam.fy * c.y() / c.z() + kCam.cy + noise(rng);
    const double disparity = std::max(0.5, kCam.bf() / c.z() + noise(rng) + bias);
    f.features.keypoints.emplace_back(cv::Point2f(static_cast<float>(u1), static_cast<float>(v1)), 31.f, 0.f, 0.f, 0);
    f.u_right.push_back(u1 - disparity);
    f.depth_m.push_back(kCam.bf() / disparity);
    f.close.push_back(kCam.bf() / disparity < kCloseM);
    f.map_points.push_back(pid);
  }
  f.outlier.assign(f.size(), false);
  return s;
}

Eigen::Isometry3d truePose() {
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T_wc.translation() = Eigen::Vector3d(0.1, -0.02, 2.5);
  return T_wc.inverse();
}

/** Camera-centre error after optimising from a perturbed start. */
double solve(Scene s, double far_weight) {
  Eigen::Isometry3d start = truePose();
  start.translation() += Eigen::Vector3d(0.2, 0.05, -0.4);
  s.frame.T_cw = start;
  const std::vector<double> inv_sigma2(8, 1.0);
  const int inliers = optimizePose(s.frame, s.map, kCam, inv_sigma2, far_weight);
  EXPECT_GT(inliers, 100);
  return (s.frame.centre() - truePose().inverse().translation()).norm();
}
}  // namespace

TEST(FarPoints, DownWeightedFarDisparitiesResistASystematicDisparityError) {
  // 40 close and 300 far points, 2.5 m forward (a highway frame). With unbiased disparity noise
  // every weight finds the translation about equally well (full stereo marginally best); with a
  // disparity error common to the far matches of both frames (-0.3 px: a rectification or
  // sub-pixel bias; 8 % of depth at 100 m), full stereo observations drag the translation more
  // (pose-only here: the larger effect is in bundle adjustment). Mean centre error over 10 scenes.
  auto mean = [](double bias, double w) {
    double e = 0;
    for (uint32_t seed = 1; seed <= 10; ++seed) e += solve(makeScene(truePose(), 40, 300, 0.5, seed, bias), w) / 10;
    return e;
  };
  const double full = mean(0, 1), weighted = mean(0, 0.25), bearing = mean(0, 0);
  const double full_b = mean(-0.3, 1), weighted_b = mean(-0.3, 0.25), bearing_b = mean(-0.3, 0);
  std::printf("far points, unbiased: %.4f m stereo, %.4f m weighted 0.25, %.4f m bearings\n", full, weighted, bearing);
  std::printf("far points, -0.3 px: %.4f m stereo, %.4f m weighted 0.25, %.4f m bearings\n", full_b, weighted_b, bearing_b);
  for (double e : {full, weighted, bearing}) EXPECT_LT(e, 0.02);
  EXPECT_LT(weighted_b, 0.95 * full_b);  // measured: 14.5 mm -> 12.9 mm (0.25) and 12.1 mm (bearings)
  EXPECT_LT(bearing_b, 0.95 * full_b);
}

TEST(FarPoints, CloseMatchesAlwaysCountAsStereo) {
  // Only close points, each with a disparity: the weight of far ones changes nothing.
  Scene a = makeScene(truePose(), 120, 0, 0.5, 9), b = a;
  const std::vector<double> inv_sigma2(8, 1.0);
  optimizePose(a.frame, a.map, kCam, inv_sigma2, 1.0);
  optimizePose(b.frame, b.map, kCam, inv_sigma2, 0.0);
  EXPECT_TRUE(a.frame.T_cw.isApprox(b.frame.T_cw, 1e-12));
}
