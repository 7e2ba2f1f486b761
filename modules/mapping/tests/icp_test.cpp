#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "orbis/mapping/Icp.h"

using namespace orbis::mapping;

namespace {
using Points = std::vector<Eigen::Vector3f>;

/** Random samples of a street scene in its own frame: the ground, two facades with recesses and
 * a gap (a side street), posts along the kerbs; `corridor`: the facades and the ground only,
 * flat and endless along x (nothing fixes the motion along the street). */
Points street(unsigned seed, bool corridor, double noise_m) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  std::normal_distribution<float> n(0, static_cast<float>(noise_m));
  Points p;
  auto add = [&](float x, float y, float z) { p.emplace_back(x + n(rng), y + n(rng), z + n(rng)); };
  for (int i = 0; i < 6000; ++i) add(-30 + 60 * u(rng), -8 + 16 * u(rng), 0);  // ground
  for (int side = -1; side <= 1; side += 2)
    for (int i = 0; i < 5000; ++i) {
      const float x = -30 + 60 * u(rng), z = 8 * u(rng);
      if (corridor) {
        add(x, side * 8.0f, z);
        continue;
      }
      if (side > 0 && x > 5 && x < 12) continue;             // a side street
      const float recess = std::fmod(x + 30, 10.0f) < 3 ? 1.5f : 0.0f;  // doorways every 10 m
      add(x, side * (8.0f + recess), z);
    }
  if (!corridor)  // the recesses' side walls, across the street
    for (float x = -30; x < 30; x += 10)
      for (float edge : {0.0f, 3.0f})
        for (int side = -1; side <= 1; side += 2)
          for (int k = 0; k < 150; ++k) add(x + edge, side * (8.0f + 1.5f * u(rng)), 8 * u(rng));
  if (!corridor)
    for (int post = 0; post < 8; ++post)
      for (int k = 0; k < 300; ++k) {
        const float a = 6.2832f * u(rng);
        add(-25 + 7.0f * post + 0.1f * std::cos(a), 6.5f + 0.1f * std::sin(a), 3 * u(rng));
      }
  return p;
}

Points transformed(const Points& in, const Eigen::Isometry3d& T) {
  Points out;
  for (const auto& x : in) out.push_back((T * x.cast<double>()).cast<float>());
  return out;
}

Eigen::Isometry3d motion(double x, double y, double yaw_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
               Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0.05);
  return T;
}
}  // namespace

TEST(Icp, RecoversAKnownMotionBetweenTwoSamplingsOfAStreet) {
  // The same street sampled twice at other points (as two scans are), 2 cm of noise; the source
  // is expressed in a frame moved by T_true, and ICP starts from identity, 1.2 m and 4 deg off.
  const Points target = street(1, false, 0.02);
  const Eigen::Isometry3d T_true = motion(1.0, -0.7, 4.0);  // x_target = T_true x_source
  const Points source = transformed(street(2, false, 0.02), T_true.inverse());
  const IcpResult r = icpPointToPlane(source, target, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r.valid);
  const Eigen::Isometry3d d = T_true.inverse() * r.T_target_source;
  EXPECT_LT(d.translation().norm(), 0.03) << d.translation().transpose();
  EXPECT_LT(Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI, 0.1);
  EXPECT_GT(r.inlier_fraction, 0.8);
  EXPECT_LT(r.rmse_m, 0.05);
  EXPECT_GT(r.translation_conditioning, 0.01);
  // Deterministic.
  const IcpResult again = icpPointToPlane(source, target, Eigen::Isometry3d::Identity());
  EXPECT_TRUE(again.T_target_source.isApprox(r.T_target_source, 0));
}

TEST(Icp, AFlatCorridorLeavesTheMotionAlongItUnconstrained) {
  const Points target = street(3, true, 0.02);
  const Points source = transformed(street(4, true, 0.02), motion(0.5, 0.3, 1.0).inverse());
  const IcpResult r = icpPointToPlane(source, target, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r.valid);
  EXPECT_LT(r.translation_conditioning, 0.01);  // x is free (what is left is the normals' noise): not to be trusted
  // The constrained directions are still recovered: across the street and up.
  const Eigen::Isometry3d T_true = motion(0.5, 0.3, 1.0);
  EXPECT_NEAR(r.T_target_source.translation().y(), T_true.translation().y(), 0.03);
  EXPECT_NEAR(r.T_target_source.translation().z(), T_true.translation().z(), 0.03);
}

TEST(Icp, DisjointCloudsAreNotValidOrHaveFewInliers) {
  const Points target = street(5, false, 0.02);
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(500, 0, 0);
  const IcpResult r = icpPointToPlane(transformed(target, far), target, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.valid && r.inlier_fraction > 0.1);
  EXPECT_FALSE(icpPointToPlane({}, target, Eigen::Isometry3d::Identity()).valid);
}

TEST(Icp, NonFinitePointsAreIgnored) {
  Points target = street(6, false, 0.02);
  const Eigen::Isometry3d T_true = motion(0.4, 0.2, 1.0);
  Points source = transformed(street(7, false, 0.02), T_true.inverse());
  for (Points* c : {&target, &source}) {
    c->emplace_back(std::numeric_limits<float>::quiet_NaN(), 0.0f, 0.0f);
    c->emplace_back(0.0f, std::numeric_limits<float>::infinity(), 1.0f);
  }
  const IcpResult r = icpPointToPlane(source, target, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r.valid);
  EXPECT_LT((T_true.inverse() * r.T_target_source).translation().norm(), 0.03);
}
