// Every Ceres factor against central-difference derivatives.
#include <gtest/gtest.h>

#include <memory>
#include <random>

#include "orbis/testing/JacobianCheck.h"
#include "orbis/tracking/Factors.h"

using namespace orbis::tracking;
using orbis::testing::checkJacobians;

namespace {
const Intrinsics K{707.0, 705.0, 601.9, 183.1, 707.0 * 0.54};

}  // namespace

TEST(Factors, StereoAndMonoJacobiansMatchNumericalDerivatives) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> pose{0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng), u(rng), u(rng), u(rng)};
    std::vector<double> point{3 * u(rng), 2 * u(rng), 8 + 4 * u(rng)};
    const Eigen::Vector3d obs(600 + 50 * u(rng), 180 + 40 * u(rng), 560 + 30 * u(rng));
    checkJacobians(StereoFactor::create(obs, K, 0.8), {pose, point});
    checkJacobians(MonoFactor::create(obs.head<2>(), K, 0.7), {pose, point});
    const Eigen::Vector3d X(point[0], point[1], point[2]);
    checkJacobians(StereoPoseFactor::create(obs, X, K, 1.0), {pose});
    checkJacobians(MonoPoseFactor::create(obs.head<2>(), X, K, 1.0), {pose});
  }
}

TEST(Factors, ZeroResidualAtTheTruePose) {
  const Eigen::Isometry3d T = paramsToPose(std::vector<double>{0.1, -0.2, 0.05, 0.3, -0.1, 0.2}.data());
  const Eigen::Vector3d X(1.0, -0.5, 10.0);
  const Eigen::Vector3d c = T * X;
  const Eigen::Vector3d obs(K.fx * c.x() / c.z() + K.cx, K.fy * c.y() / c.z() + K.cy, K.fx * c.x() / c.z() + K.cx - K.bf / c.z());
  double pose[6];
  poseToParams(T, pose);
  double r[3];
  FixedPointFactor<StereoFactor> f(StereoFactor(obs, K, 1.0), X);
  ASSERT_TRUE(f(pose, r));
  for (double v : r) EXPECT_NEAR(v, 0.0, 1e-9);
  EXPECT_LT((paramsToPose(pose).matrix() - T.matrix()).norm(), 1e-12);
}

TEST(Factors, PositionPriorJacobianMatchesNumericalDerivatives) {
  // A GPS antenna 1.2 m above and 0.4 m behind the camera, at a few poses.
  const Eigen::Vector3d lever(0.0, -1.2, -0.4), target(3.0, -1.0, 12.0);
  for (const std::vector<double>& pose : {std::vector<double>{0.1, -0.2, 0.05, 0.3, -0.1, 2.0},
                                          std::vector<double>{1.2, 0.4, -0.7, -5.0, 2.0, 1.0},
                                          std::vector<double>{0.0, 0.0, 1e-9, 0.0, 0.0, 0.0}})
    checkJacobians(PositionPriorFactor::create(lever, target, 0.5), {pose});
}

TEST(Factors, PositionPriorIsZeroWhereTheAntennaIsAtTheTarget) {
  const Eigen::Vector3d lever(0.2, -1.0, 0.1);
  const std::vector<double> pose{0.3, -0.1, 0.2, 1.0, 2.0, 3.0};  // angle-axis, then translation of T_cw
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d aa(pose[0], pose[1], pose[2]);
  T_cw.linear() = Eigen::AngleAxisd(aa.norm(), aa.normalized()).toRotationMatrix();
  T_cw.translation() = Eigen::Vector3d(pose[3], pose[4], pose[5]);
  const Eigen::Vector3d antenna_world = T_cw.inverse() * lever;
  std::unique_ptr<ceres::CostFunction> cost(PositionPriorFactor::create(lever, antenna_world, 2.0));
  double r[3];
  const double* blocks[] = {pose.data()};
  ASSERT_TRUE(cost->Evaluate(blocks, r, nullptr));
  for (double v : r) EXPECT_NEAR(v, 0.0, 1e-12);
  // 1 m off along x with sigma 0.5 m: a residual of 2 sigmas.
  std::unique_ptr<ceres::CostFunction> off(PositionPriorFactor::create(lever, antenna_world + Eigen::Vector3d(1, 0, 0), 2.0));
  ASSERT_TRUE(off->Evaluate(blocks, r, nullptr));
  EXPECT_NEAR(r[0], -2.0, 1e-12);
}

TEST(Factors, GravityPoseJacobianMatchesNumericalDerivatives) {
  const Eigen::Vector3d down_world(0.1, 0.2, -1.0), down_camera(0.05, 0.99, 0.1);
  for (const std::vector<double>& pose : {std::vector<double>{0.1, -0.2, 0.05, 0.3, -0.1, 2.0},
                                          std::vector<double>{1.2, 0.4, -0.7, -5.0, 2.0, 1.0},
                                          std::vector<double>{0.0, 0.0, 1e-9, 0.0, 0.0, 0.0}})
    checkJacobians(GravityPoseFactor::create(down_world, down_camera, 20.0), {pose});
}

TEST(Factors, GravityPoseMeasuresTiltButNotHeading) {
  // World z up (down = -z); a camera looking along world +x with its y axis down sees gravity on +y.
  const Eigen::Vector3d down_world(0, 0, -1);
  Eigen::Matrix3d R_wc;
  R_wc.col(0) = Eigen::Vector3d(0, -1, 0);  // camera x: world -y
  R_wc.col(1) = Eigen::Vector3d(0, 0, -1);  // camera y: down
  R_wc.col(2) = Eigen::Vector3d(1, 0, 0);   // camera z: forward
  auto params = [](const Eigen::Matrix3d& R_cw) {
    const Eigen::AngleAxisd aa(R_cw);
    const Eigen::Vector3d r = aa.angle() * aa.axis();
    return std::vector<double>{r.x(), r.y(), r.z(), 1, 2, 3};
  };
  const double sigma = 0.02;
  auto residualNorm = [&](const Eigen::Matrix3d& R_wc_test) {
    std::unique_ptr<ceres::CostFunction> cost(GravityPoseFactor::create(down_world, Eigen::Vector3d::UnitY(), 1 / sigma));
    const auto p = params(R_wc_test.transpose());
    const double* blocks[] = {p.data()};
    double r[3];
    EXPECT_TRUE(cost->Evaluate(blocks, r, nullptr));
    return Eigen::Vector3d(r[0], r[1], r[2]).norm();
  };
  EXPECT_NEAR(residualNorm(R_wc), 0.0, 1e-12);
  // Any heading: still level.
  EXPECT_NEAR(residualNorm(Eigen::AngleAxisd(1.3, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R_wc), 0.0, 1e-12);
  // Pitched by 1 degree: about 1 degree / sigma.
  const double tilt = M_PI / 180;
  EXPECT_NEAR(residualNorm(Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitY()).toRotationMatrix() * R_wc), tilt / sigma, 1e-3);
}

TEST(Factors, AnalyticJacobiansEqualAutomaticDifferentiation) {
  // The analytic costs the optimisers use against the jet-differentiated functors, down to
  // rotations of 1e-9 rad (the small-angle branches) and with a far match's right-image scale.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  auto compare = [](ceres::CostFunction* a, ceres::CostFunction* b, std::vector<std::vector<double>> params) {
    std::unique_ptr<ceres::CostFunction> ca(a), cb(b);
    const int n = a->num_residuals();
    std::vector<const double*> p;
    for (auto& v : params) p.push_back(v.data());
    std::vector<double> ra(static_cast<size_t>(n)), rb(static_cast<size_t>(n));
    std::vector<std::vector<double>> ja, jb;
    std::vector<double*> pa, pb;
    for (auto& v : params) {
      ja.emplace_back(static_cast<size_t>(n) * v.size());
      jb.emplace_back(static_cast<size_t>(n) * v.size());
    }
    for (size_t i = 0; i < params.size(); ++i) pa.push_back(ja[i].data()), pb.push_back(jb[i].data());
    ASSERT_TRUE(a->Evaluate(p.data(), ra.data(), pa.data()));
    ASSERT_TRUE(b->Evaluate(p.data(), rb.data(), pb.data()));
    for (int i = 0; i < n; ++i) EXPECT_NEAR(ra[static_cast<size_t>(i)], rb[static_cast<size_t>(i)], 1e-9 * (1 + std::abs(rb[static_cast<size_t>(i)])));
    for (size_t k = 0; k < ja.size(); ++k)
      // 1e-6: below 1e-8 rad ceres::AngleAxisRotatePoint switches to its first-order form, whose
      // jets drop terms of order angle x |X| that the analytic right Jacobian keeps.
      for (size_t i = 0; i < ja[k].size(); ++i) EXPECT_NEAR(ja[k][i], jb[k][i], 1e-6 * (1 + std::abs(jb[k][i]))) << "block " << k << " entry " << i;
  };
  for (int trial = 0; trial < 30; ++trial) {
    const double angle_scale = trial < 10 ? 0.5 : (trial < 20 ? 1e-5 : 1e-9);
    std::vector<double> pose{angle_scale * u(rng), angle_scale * u(rng), angle_scale * u(rng), u(rng), u(rng), u(rng)};
    std::vector<double> point{3 * u(rng), 2 * u(rng), 8 + 4 * u(rng)};
    const Eigen::Vector3d obs(600 + 50 * u(rng), 180 + 40 * u(rng), 560 + 30 * u(rng));
    const Eigen::Vector3d X(point[0], point[1], point[2]);
    compare(StereoFactor::create(obs, K, 0.8, 0.5), StereoFactor::createAutoDiff(obs, K, 0.8, 0.5), {pose, point});
    compare(MonoFactor::create(obs.head<2>(), K, 0.7), MonoFactor::createAutoDiff(obs.head<2>(), K, 0.7), {pose, point});
    compare(StereoPoseFactor::create(obs, X, K, 1.0, 0.25), StereoPoseFactor::createAutoDiff(obs, X, K, 1.0, 0.25), {pose});
    compare(MonoPoseFactor::create(obs.head<2>(), X, K, 1.0), MonoPoseFactor::createAutoDiff(obs.head<2>(), X, K, 1.0), {pose});
  }
}
