#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/core/Sim3.h"

using orbis::core::Sim3;

namespace {
Sim3 example() {
  return {2.5, Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix(), {3, -1, 4}};
}
Eigen::Isometry3d pose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, 2, -3);
  return T;
}
}  // namespace

TEST(Sim3, AppliesToPointsAndVectors) {
  const Sim3 S = example();
  const Eigen::Vector3d p(0.3, -4, 2);
  EXPECT_TRUE(S.apply(p).isApprox(S.scale * S.R * p + S.t, 1e-12));
  EXPECT_TRUE(S.applyVector(p).isApprox(S.scale * S.R * p, 1e-12));
  EXPECT_TRUE(S.applyInverse(S.apply(p)).isApprox(p, 1e-12));
  EXPECT_TRUE(S.inverse().apply(S.apply(p)).isApprox(p, 1e-12));
}

TEST(Sim3, ComposesLikeFunctions) {
  const Sim3 a = example(), b(0.5, Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitX()).toRotationMatrix(), {-2, 0, 1});
  const Eigen::Vector3d p(1, 2, 3);
  EXPECT_TRUE((a * b).apply(p).isApprox(a.apply(b.apply(p)), 1e-12));
  EXPECT_TRUE((a * a.inverse()).isIdentity(1e-12));
  EXPECT_FALSE(a.isIdentity());
}

TEST(Sim3, MovesCameraPosesWithTheWorld) {
  // A point seen by the camera keeps its camera coordinates (up to the scale) after the move.
  const Sim3 S = example();
  const Eigen::Isometry3d T_wc = pose();
  const Eigen::Vector3d p_world(5, 1, -2);
  const Eigen::Vector3d in_camera = T_wc.inverse() * p_world;
  const Eigen::Isometry3d moved = S.applyToPose(T_wc);
  EXPECT_TRUE((moved.inverse() * S.apply(p_world)).isApprox(S.scale * in_camera, 1e-12));
  EXPECT_TRUE(S.applyToCameraPose(T_wc.inverse()).isApprox(moved.inverse(), 1e-12));
  // A rigid similarity is the isometry it came from.
  const Sim3 rigid = Sim3::fromIsometry(T_wc);
  EXPECT_TRUE(rigid.isometry().isApprox(T_wc, 1e-15));
  EXPECT_TRUE(rigid.applyToPose(Eigen::Isometry3d::Identity()).isApprox(T_wc, 1e-15));
  std::ostringstream os;
  os << S;
  EXPECT_NE(os.str().find("scale 2.5"), std::string::npos);
}

TEST(Umeyama, RecoversAKnownSimilarityAndRigidMotion) {
  const Sim3 S = example();
  std::vector<Eigen::Vector3d> src, dst;
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d p(std::sin(i) * 10, std::cos(3 * i) * 5, i * 0.5);
    src.push_back(p);
    dst.push_back(S.apply(p));
  }
  const Sim3 fit = orbis::core::umeyama(src, dst, true);
  EXPECT_TRUE(fit.isApprox(S, 1e-9)) << fit;
  std::vector<Eigen::Vector3d> rigid_dst;
  const Sim3 rigid(1.0, S.R, S.t);
  for (const auto& p : src) rigid_dst.push_back(rigid.apply(p));
  const Sim3 rfit = orbis::core::umeyama(src, rigid_dst, false);
  EXPECT_DOUBLE_EQ(rfit.scale, 1.0);
  EXPECT_TRUE(rfit.isApprox(rigid, 1e-9));
}

TEST(Umeyama, RefusesTooFewPairs) {
  EXPECT_THROW(orbis::core::umeyama(std::vector<Eigen::Vector3d>{{0, 0, 0}}, std::vector<Eigen::Vector3d>{{1, 1, 1}}, true),
               orbis::core::Error);
  EXPECT_THROW(orbis::core::umeyama(std::vector<Eigen::Vector3d>{{0, 0, 0}, {1, 0, 0}}, std::vector<Eigen::Vector3d>{{1, 1, 1}}, true),
               orbis::core::Error);
}
