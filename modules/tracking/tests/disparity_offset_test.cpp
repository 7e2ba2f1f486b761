// The stereo disparity offset: shifting a frame's or a map's disparities, and its estimate in
// local bundle adjustment on synthetic stereo whose right image is off by a known amount (a
// rectification residual, as KITTI's: about 0.14 px on sequence 06).
#include <gtest/gtest.h>

#include <random>

#include "orbis/tracking/Optimizer.h"

using namespace orbis;
using namespace orbis::tracking;

namespace {
// KITTI-like rig: bf = 388 px m.
const Camera kCam{718, 718, 620, 188, 0.54, 1241, 376};

TEST(DisparityOffset, ShiftMovesTheRightCoordinateAndKeepsDepthTimesDisparity) {
  std::vector<cv::KeyPoint> kps{cv::KeyPoint(cv::Point2f(500, 100), 31.f), cv::KeyPoint(cv::Point2f(300, 100), 31.f),
                                cv::KeyPoint(cv::Point2f(200, 100), 31.f)};
  std::vector<double> u_right{480, -1, 199.95}, depth{kCam.bf() / 20, -1, kCam.bf() / 0.05};
  map::shiftDisparities(kps, u_right, depth, 0.5);
  EXPECT_DOUBLE_EQ(u_right[0], 479.5);
  EXPECT_NEAR(depth[0], kCam.bf() / 20.5, 1e-12);
  EXPECT_EQ(u_right[1], -1);  // unmatched stays so
  EXPECT_EQ(depth[1], -1);
  map::shiftDisparities(kps, u_right, depth, -0.6);  // 0.55 px of disparity cannot lose 0.6
  EXPECT_EQ(u_right[2], -1);
  EXPECT_EQ(depth[2], -1);
  EXPECT_NEAR(u_right[0], 480.1, 1e-9);
  EXPECT_NEAR(depth[0], kCam.bf() / 19.9, 1e-9);
}

TEST(DisparityOffset, AKeyFrameJoinsTheMapAtTheMapsOffset) {
  Map map;
  auto frame = [](double offset) {
    Frame f;
    f.features.keypoints = {cv::KeyPoint(cv::Point2f(500, 100), 31.f)};
    f.features.descriptors = cv::Mat::zeros(1, 32, CV_8U);
    f.u_right = {480};
    f.depth_m = {kCam.bf() / 20};
    f.close = {true};
    f.map_points = {-1};
    f.outlier = {false};
    f.disparity_offset_px = offset;
    return f;
  };
  const long a = map.addKeyFrame(frame(0.1));
  EXPECT_DOUBLE_EQ(map.disparityOffset(), 0.1);  // the first keyframe's
  map.shiftDisparities(0.2);
  EXPECT_NEAR(map.disparityOffset(), 0.3, 1e-12);
  EXPECT_NEAR(map.keyframe(a).u_right[0], 479.8, 1e-9);
  const long b = map.addKeyFrame(frame(0.1));  // measured with 0.1: brought to 0.3
  EXPECT_NEAR(map.keyframe(b).u_right[0], 479.8, 1e-9);
  EXPECT_NEAR(map.keyframe(b).depth_m[0], kCam.bf() / 20.2, 1e-9);
}

/** A straight drive along the optical axis, keyframes 2 m apart, through points 4-80 m ahead on
 * both sides of the road; every keyframe sees the points in view, with 0.3 px of noise on u, v
 * and the disparity, and its disparities `true_offset_px` short (measured = true - offset). The
 * points start where the first keyframe that sees them puts them by its stereo, the poses at the
 * truth: local BA then has the stereo error to explain. Returns the map. */
struct Drive {
  Map map;
  std::vector<long> keyframes;
  std::vector<Eigen::Isometry3d> truth;
};

Drive makeDrive(double true_offset_px, uint32_t seed) {
  Drive d;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 0.3);
  std::uniform_real_distribution<double> side(3, 12), height(-1.5, 3), along(4, 110);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 1500; ++i) points.emplace_back((i % 2 ? 1 : -1) * side(rng), height(rng), along(rng));
  const int n_kf = 12;
  std::vector<long> point_id(points.size(), -1);
  for (int k = 0; k < n_kf; ++k) {
    Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
    T_wc.translation() = Eigen::Vector3d(0, 0, 2.0 * k);
    const Eigen::Isometry3d T_cw = T_wc.inverse();
    d.truth.push_back(T_cw);
    Frame f;
    f.id = k;
    f.T_cw = T_cw;
    f.has_pose = true;
    f.features.descriptors.create(0, 32, CV_8U);
    std::vector<size_t> seen;
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3d c = T_cw * points[i];
      if (c.z() < 3 || c.z() > 80) continue;
      const double u = kCam.fx * c.x() / c.z() + kCam.cx + noise(rng), v = kCam.fy * c.y() / c.z() + kCam.cy + noise(rng);
      if (!kCam.inImage(u, v)) continue;
      const double disparity = kCam.bf() / c.z() - true_offset_px + noise(rng);
      if (disparity < 1) continue;
      f.features.keypoints.emplace_back(cv::Point2f(static_cast<float>(u), static_cast<float>(v)), 31.f, 0.f, 0.f, 0);
      f.features.descriptors.push_back(cv::Mat::zeros(1, 32, CV_8U));
      f.u_right.push_back(u - disparity);
      f.depth_m.push_back(kCam.bf() / disparity);
      f.close.push_back(kCam.bf() / disparity < 40 * kCam.baseline_m);
      seen.push_back(i);
    }
    f.map_points.assign(f.size(), -1);
    f.outlier.assign(f.size(), false);
    f.buildGrid(kCam);
    const long kf = d.map.addKeyFrame(f);
    d.keyframes.push_back(kf);
    for (size_t j = 0; j < seen.size(); ++j) {
      const size_t i = seen[j];
      if (point_id[i] < 0) {
        const Eigen::Vector3d X = d.map.keyframe(kf).unprojectWorld(static_cast<int>(j), kCam.fx, kCam.fy, kCam.cx, kCam.cy);
        point_id[i] = d.map.addMapPoint(X, kf, static_cast<int>(j));
      } else {
        d.map.addObservation(point_id[i], kf, static_cast<int>(j));
      }
    }
  }
  for (long k : d.keyframes) d.map.updateConnections(k);
  return d;
}

/** Local BA at the last keyframe, `rounds` times over, as keyframes would call it. */
void adjust(Drive& d, int rounds, double step_sigma_px) {
  const features::OrbExtractor orb{features::OrbParams{}};
  const std::vector<double> inv_sigma2 = inverseLevelSigma2(orb);
  for (int r = 0; r < rounds; ++r) {
    LocalBAProblem p = LocalBAProblem::build(d.keyframes.back(), d.map, kCam, inv_sigma2, 0.25, {step_sigma_px, 50, 1.0});
    p.solve(10);
    const LocalBAStats s = p.apply(d.map, orb);
    EXPECT_EQ(s.disparity_offset_estimated, step_sigma_px > 0);
  }
}

double pathLength(const Map& m, const std::vector<long>& kfs) {
  double l = 0;
  for (size_t i = 1; i < kfs.size(); ++i) l += (m.keyframe(kfs[i]).centre() - m.keyframe(kfs[i - 1]).centre()).norm();
  return l;
}

TEST(DisparityOffset, LocalBAEstimatesARightImageOffsetAndTheDriveGetsItsTrueLength) {
  Drive d = makeDrive(0.15, 7);
  adjust(d, 12, 0.05);
  EXPECT_NEAR(d.map.disparityOffset(), 0.15, 0.03);
  // Every keyframe's disparities were shifted with it: the stored depths are near the truth again.
  const KeyFrame& last = d.map.keyframe(d.keyframes.back());
  double ratio_sum = 0;
  int n = 0;
  for (size_t i = 0; i < last.map_points.size(); ++i) {
    if (last.depth_m[i] <= 0 || last.map_points[i] < 0 || !d.map.pointIsGood(last.map_points[i])) continue;
    ratio_sum += last.depth_m[i] / (last.T_cw * d.map.point(last.map_points[i]).position).z();
    ++n;
  }
  ASSERT_GT(n, 100);
  EXPECT_NEAR(ratio_sum / n, 1.0, 0.01);
  EXPECT_NEAR(pathLength(d.map, d.keyframes), 22.0, 0.022);  // within 0.1 %

  // The same drive without the estimate: BA keeps the biased scale (the first keyframe fixed,
  // the rest follow the stereo).
  Drive fixed = makeDrive(0.15, 7);
  adjust(fixed, 12, 0);
  EXPECT_EQ(fixed.map.disparityOffset(), 0);
  EXPECT_GT(std::abs(pathLength(fixed.map, fixed.keyframes) - 22.0), 2 * std::abs(pathLength(d.map, d.keyframes) - 22.0));
}

TEST(DisparityOffset, AnUnbiasedRigStaysNearZero) {
  Drive d = makeDrive(0.0, 11);
  adjust(d, 12, 0.05);
  EXPECT_NEAR(d.map.disparityOffset(), 0.0, 0.02);
  EXPECT_NEAR(pathLength(d.map, d.keyframes), 22.0, 0.022);
}

TEST(DisparityOffset, TheTotalStaysWithinItsBound) {
  Drive d = makeDrive(0.5, 3);
  const features::OrbExtractor orb{features::OrbParams{}};
  const std::vector<double> inv_sigma2 = inverseLevelSigma2(orb);
  for (int r = 0; r < 12; ++r) {
    LocalBAProblem p = LocalBAProblem::build(d.keyframes.back(), d.map, kCam, inv_sigma2, 0.25, {0.2, 50, 0.1});
    p.solve(10);
    p.apply(d.map, orb);
  }
  EXPECT_NEAR(d.map.disparityOffset(), 0.1, 1e-12);
}
}  // namespace
