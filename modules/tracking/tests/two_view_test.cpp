// Two-view initialisation on exact synthetic geometry: the model selection (homography for a
// plane, fundamental matrix for a 3D scene) and the recovered motion.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "orbis/tracking/TwoView.h"

using namespace orbis;

namespace {
tracking::Camera camera() { return {500, 500, 320, 240, 0, 640, 480}; }

struct Scene {
  std::vector<cv::Point2f> p1, p2;
  std::vector<Eigen::Vector3d> X;
};

/** Points seen by camera 1 at the origin and camera 2 at T_21, pixel noise sigma, `outliers`
 * correspondences replaced by random pixels. */
Scene makeScene(bool planar, const Eigen::Isometry3d& T_21, double sigma, int outliers, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-6, 6), uy(-4, 4), uz(8, 20), upx(0, 640), upy(0, 480);
  std::normal_distribution<double> noise(0, sigma);
  const auto cam = camera();
  Scene s;
  while (s.p1.size() < 300) {
    const double x = ux(rng), y = uy(rng), z = uz(rng);
    const Eigen::Vector3d X(x, y, planar ? 12 + 0.2 * x : z);  // a tilted plane, or a volume
    const Eigen::Vector3d X2 = T_21 * X;
    if (X2.z() <= 0) continue;
    const double u1 = cam.fx * X.x() / X.z() + cam.cx, v1 = cam.fy * X.y() / X.z() + cam.cy;
    const double u2 = cam.fx * X2.x() / X2.z() + cam.cx, v2 = cam.fy * X2.y() / X2.z() + cam.cy;
    if (!cam.inImage(u1, v1) || !cam.inImage(u2, v2)) continue;
    s.p1.emplace_back(static_cast<float>(u1 + noise(rng)), static_cast<float>(v1 + noise(rng)));
    s.p2.emplace_back(static_cast<float>(u2 + noise(rng)), static_cast<float>(v2 + noise(rng)));
    s.X.push_back(X);
  }
  for (int i = 0; i < outliers; ++i) s.p2[static_cast<size_t>(i * 7 % 300)] = cv::Point2f(static_cast<float>(upx(rng)), static_cast<float>(upy(rng)));
  return s;
}

Eigen::Isometry3d motion(double yaw_deg, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = t;
  return T;
}

double angleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / M_PI;
}
}  // namespace

TEST(TwoView, ThreeDimensionalSceneChoosesTheFundamentalMatrixAndRecoversTheMotion) {
  const Eigen::Isometry3d T = motion(3, Eigen::Vector3d(-1.0, 0.1, 0.2));
  const Scene s = makeScene(false, T, 0.5, 30, 1);
  const auto r = tracking::reconstructTwoView(s.p1, s.p2, camera(), {});
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(r.model, "fundamental");
  EXPECT_LT(r.ratio_h, 0.40);
  EXPECT_LT(angleDeg(r.T_21.linear(), T.linear()), 0.3);
  EXPECT_GT(r.T_21.translation().dot(T.translation().normalized()), 0.995);  // unit baseline, same direction
  EXPECT_GT(r.triangulated, 200);
  // The points agree with the truth up to the scale (unit baseline).
  const double scale = T.translation().norm();
  int close = 0;
  for (size_t i = 0; i < s.X.size(); ++i)
    if (r.good[i] && (r.points[i] * scale - s.X[i]).norm() < 0.05 * s.X[i].norm()) ++close;
  EXPECT_GT(close, 0.9 * r.triangulated);
}

TEST(TwoView, PlaneChoosesTheHomographyAndRecoversTheMotion) {
  // A nadir UAV over flat ground: forward motion along the image x axis.
  const Eigen::Isometry3d T = motion(2, Eigen::Vector3d(-1.5, 0.0, 0.1));
  const Scene s = makeScene(true, T, 0.5, 30, 2);
  const auto r = tracking::reconstructTwoView(s.p1, s.p2, camera(), {});
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(r.model, "homography");
  EXPECT_GT(r.ratio_h, 0.40);
  EXPECT_LT(angleDeg(r.T_21.linear(), T.linear()), 0.5);
  EXPECT_GT(r.T_21.translation().dot(T.translation().normalized()), 0.99);
}

TEST(TwoView, PureRotationAndTooFewMatchesAreRefused) {
  const Scene rot = makeScene(false, motion(4, Eigen::Vector3d::Zero()), 0.5, 0, 3);
  const auto r = tracking::reconstructTwoView(rot.p1, rot.p2, camera(), {});
  EXPECT_FALSE(r.ok);
  EXPECT_FALSE(r.reason.empty());
  const Scene s = makeScene(false, motion(3, Eigen::Vector3d(-1, 0, 0)), 0.5, 0, 4);
  const std::vector<cv::Point2f> few1(s.p1.begin(), s.p1.begin() + 6), few2(s.p2.begin(), s.p2.begin() + 6);
  EXPECT_FALSE(tracking::reconstructTwoView(few1, few2, camera(), {}).ok);
}

TEST(TwoView, MinimalSolversAreExactOnNoiseFreeData) {
  const Eigen::Isometry3d T = motion(5, Eigen::Vector3d(-1, 0.2, 0.1));
  const Scene s = makeScene(false, T, 0.0, 0, 5);
  std::vector<Eigen::Vector2d> a, b;
  for (size_t i = 0; i < 8; ++i) a.emplace_back(s.p1[i].x, s.p1[i].y), b.emplace_back(s.p2[i].x, s.p2[i].y);
  const Eigen::Matrix3d F = tracking::fundamentalEightPoint(a, b);
  for (size_t i = 0; i < s.p1.size(); ++i) {
    const Eigen::Vector3d x1(s.p1[i].x, s.p1[i].y, 1), x2(s.p2[i].x, s.p2[i].y, 1);
    const Eigen::Vector3d l = F * x1;
    EXPECT_LT(std::abs(x2.dot(l)) / l.head<2>().norm(), 0.05);  // px from the epipolar line
  }
  const Scene plane = makeScene(true, T, 0.0, 0, 6);
  std::vector<Eigen::Vector2d> c, d;
  for (size_t i = 0; i < 8; ++i) c.emplace_back(plane.p1[i].x, plane.p1[i].y), d.emplace_back(plane.p2[i].x, plane.p2[i].y);
  const Eigen::Matrix3d H = tracking::homographyDlt(c, d);
  for (size_t i = 0; i < plane.p1.size(); ++i) {
    const Eigen::Vector2d q = (H * Eigen::Vector3d(plane.p1[i].x, plane.p1[i].y, 1)).hnormalized();
    EXPECT_LT((q - Eigen::Vector2d(plane.p2[i].x, plane.p2[i].y)).norm(), 0.05);
  }
}

TEST(TwoView, OtherModelIsTriedWhenTheChosenOneFails) {
  // A plane that R_H is made to send to the fundamental matrix (a threshold no score reaches):
  // the eight-point F of a plane is degenerate and its motion fails; the homography then holds.
  const Eigen::Isometry3d T = motion(2, Eigen::Vector3d(-1.5, 0.0, 0.1));
  const Scene s = makeScene(true, T, 0.5, 30, 7);
  tracking::TwoViewOptions o;
  o.homography_ratio = 0.999;
  const auto plain = tracking::reconstructTwoView(s.p1, s.p2, camera(), o);
  ASSERT_FALSE(plain.ok) << "the fundamental matrix of a plane should not give the motion";
  EXPECT_EQ(plain.model, "fundamental");
  o.other_model_on_failure = true;
  const auto r = tracking::reconstructTwoView(s.p1, s.p2, camera(), o);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_TRUE(r.other_model);
  EXPECT_EQ(r.model, "homography");
  EXPECT_LT(angleDeg(r.T_21.linear(), T.linear()), 0.5);
  EXPECT_GT(r.T_21.translation().dot(T.translation().normalized()), 0.99);
}

TEST(TwoView, DominantPlaneRecoversTheMotionWhenMostMatchesAreWrong) {
  // Two photos sharing a third of their ground: 200 of 300 matches wrong. Eight-point samples
  // of right matches only are one in about 6,600 draws: both models fail. The plane's four-point
  // homography finds the 100 right ones and the motion comes from them.
  const Eigen::Isometry3d T = motion(2, Eigen::Vector3d(-1.5, 0.0, 0.1));
  const Scene s = makeScene(true, T, 0.5, 200, 8);
  tracking::TwoViewOptions o;
  o.other_model_on_failure = true;
  const auto plain = tracking::reconstructTwoView(s.p1, s.p2, camera(), o);
  EXPECT_FALSE(plain.ok);
  EXPECT_EQ(plain.planar_subset, 0);
  o.planar_subset_on_failure = true;
  const auto r = tracking::reconstructTwoView(s.p1, s.p2, camera(), o);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_GE(r.planar_subset, 90);
  EXPECT_LE(r.planar_subset, 110);
  EXPECT_EQ(r.model, "homography");
  EXPECT_LT(angleDeg(r.T_21.linear(), T.linear()), 0.5);
  EXPECT_GT(r.T_21.translation().dot(T.translation().normalized()), 0.99);
  // Per match of the caller (300), good only among the right ones.
  ASSERT_EQ(r.good.size(), s.p1.size());
  int good_wrong = 0, good_right = 0;
  for (size_t i = 0; i < s.p1.size(); ++i) {
    bool wrong = false;
    for (int k = 0; k < 200; ++k) wrong = wrong || static_cast<size_t>(k * 7 % 300) == i;
    if (r.good[i]) ++(wrong ? good_wrong : good_right);
  }
  EXPECT_GE(good_right, 80);
  EXPECT_LE(good_wrong, 3);
}
