// Loop verification against true, false and implausible candidates.
#include <gtest/gtest.h>

#include <random>

#include "orbis/backend/LoopClosing.h"

using namespace orbis;
using namespace orbis::backend;

namespace {

const map::Camera kCam{500, 500, 320, 240, 0.54, 640, 480};

struct Scene {
  std::vector<Eigen::Vector3d> points;
  std::vector<cv::Mat> descriptors;
};

Scene makeScene(int n, uint32_t seed) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(-10, 10), y(-3, 3), z(6, 25);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < n; ++i) {
    s.points.emplace_back(x(rng), y(rng), z(rng));
    cv::Mat d(1, 32, CV_8U);
    for (int b = 0; b < 32; ++b) d.at<uint8_t>(b) = static_cast<uint8_t>(byte(rng));
    s.descriptors.push_back(d);
  }
  return s;
}

Eigen::Isometry3d pose(double x, double z, double yaw_deg) {
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T_wc.translation() = Eigen::Vector3d(x, 0, z);
  return T_wc.inverse();
}

/** A stereo frame seeing `s` from the true pose `T_true`, stamped with the pose `T_cw` (drifted). */
map::Frame view(const Scene& s, const Eigen::Isometry3d& T_true, const Eigen::Isometry3d& T_cw, long id, double time_s,
                std::vector<int>* index) {
  map::Frame f;
  f.id = id;
  f.time_s = time_s;
  f.T_cw = T_cw;
  f.has_pose = true;
  f.features.descriptors.create(0, 32, CV_8U);
  index->assign(s.points.size(), -1);
  for (size_t i = 0; i < s.points.size(); ++i) {
    const Eigen::Vector3d c = T_true * s.points[i];
    if (c.z() <= 0) continue;
    const double u = kCam.fx * c.x() / c.z() + kCam.cx, v = kCam.fy * c.y() / c.z() + kCam.cy;
    if (!kCam.inImage(u, v)) continue;
    (*index)[i] = static_cast<int>(f.features.keypoints.size());
    f.features.keypoints.emplace_back(cv::Point2f(static_cast<float>(u), static_cast<float>(v)), 31.f, 0.f, 0.f, 0);
    f.features.descriptors.push_back(s.descriptors[i]);
    f.u_right.push_back(u - kCam.bf() / c.z());
    f.depth_m.push_back(c.z());
    f.close.push_back(c.z() < 40 * kCam.baseline_m);
  }
  f.map_points.assign(f.size(), -1);
  f.outlier.assign(f.size(), false);
  f.buildGrid(kCam);
  return f;
}

/** Map points for the keypoints of `kf` at `positions` (world). */
void addPoints(map::Map& m, long kf, const std::vector<Eigen::Vector3d>& positions, const std::vector<int>& index,
               const features::OrbExtractor& orb) {
  for (size_t i = 0; i < positions.size(); ++i)
    if (index[i] >= 0) m.updatePoint(m.addMapPoint(positions[i], kf, index[i]), orb);
}

struct Fixture {
  features::OrbExtractor orb{features::OrbParams{}};
  Scene scene = makeScene(400, 3);
  map::Map m;
  long candidate = -1, query = -1, impostor = -1;
  Eigen::Isometry3d T_query_true = pose(1.0, 0.5, 8);
  Fixture(double drift_m) {
    std::vector<int> idx;
    candidate = m.addKeyFrame(view(scene, pose(0, 0, 0), pose(0, 0, 0), 0, 0.0, &idx));
    addPoints(m, candidate, scene.points, idx, orb);
    // An impostor: the same descriptors on a different structure (a repeated facade elsewhere).
    Scene other = makeScene(400, 9);
    other.descriptors = scene.descriptors;
    impostor = m.addKeyFrame(view(other, pose(0, 0, 0), pose(60, 0, 0), 1, 10.0, &idx));
    std::vector<Eigen::Vector3d> moved;
    for (const auto& p : other.points) moved.push_back(pose(60, 0, 0).inverse() * p);
    addPoints(m, impostor, moved, idx, orb);
    // The query: truly near the candidate, but its pose drifted by drift_m along x.
    Eigen::Isometry3d drifted = T_query_true.inverse();
    drifted.translation().x() += drift_m;
    query = m.addKeyFrame(view(scene, T_query_true, drifted.inverse(), 2, 100.0, &idx));
  }
};

LoopContext context(double path_m) {
  LoopContext c;
  c.path_m = [path_m](long, long) { return path_m; };
  return c;
}

}  // namespace

TEST(LoopVerification, ATrueLoopIsAcceptedWithTheRelativePose) {
  Fixture f(0.8);
  LoopClosingParams p;
  LoopDetector d(p, kCam, f.orb);
  const auto r = d.verify(f.m, f.query, f.candidate, context(100));
  EXPECT_EQ(r.verdict, "accepted");
  EXPECT_GE(r.inliers, p.min_inliers);
  // T_match_query = T_cw_candidate * T_wc_query (true poses).
  const Eigen::Isometry3d expected = pose(0, 0, 0) * f.T_query_true.inverse();
  EXPECT_LT((r.T_match_query.t - expected.translation()).norm(), 1e-6);
  EXPECT_LT(Eigen::AngleAxisd(r.T_match_query.R * expected.linear().transpose()).angle(), 1e-8);
  EXPECT_NEAR(r.correction_m, 0.8, 1e-6);
}

TEST(LoopVerification, ALookAlikeWithOtherGeometryIsRefused) {
  Fixture f(0.8);
  LoopDetector d(LoopClosingParams(), kCam, f.orb);
  const auto r = d.verify(f.m, f.query, f.impostor, context(100));
  EXPECT_NE(r.verdict, "accepted");
  EXPECT_GE(r.bow_matches, 20);  // it looks the same
}

TEST(LoopVerification, ACorrectionOdometryCannotHaveDriftedIsRefused) {
  Fixture f(8.0);
  LoopDetector d(LoopClosingParams(), kCam, f.orb);
  // 8 m over 30 m of path is far more than the 3% (+ 2 m) odometry may drift; over 400 m it is not.
  EXPECT_EQ(d.verify(f.m, f.query, f.candidate, context(30)).verdict, "implied correction larger than odometry can drift");
  EXPECT_EQ(d.verify(f.m, f.query, f.candidate, context(400)).verdict, "accepted");
}
