// Every pose-graph factor against central-difference derivatives, and zero at its optimum.
#include <gtest/gtest.h>

#include <random>

#include "orbis/backend/Factors.h"
#include "orbis/testing/JacobianCheck.h"

using namespace orbis::backend;
using orbis::testing::checkJacobians;

namespace {
std::vector<double> quat(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return {q.x(), q.y(), q.z(), q.w()};
}
std::vector<double> vec3(std::mt19937& rng, double s) {
  std::uniform_real_distribution<double> u(-s, s);
  return {u(rng), u(rng), u(rng)};
}
Eigen::Quaterniond asQ(const std::vector<double>& q) { return Eigen::Quaterniond(q[3], q[0], q[1], q[2]); }
Eigen::Vector3d asV(const std::vector<double>& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }
}  // namespace

TEST(BackendFactors, JacobiansMatchNumericalDerivatives) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Quaterniond qm = asQ(quat(rng));
    checkJacobians(RelativePoseFactor::create(qm, asV(vec3(rng, 5)), u(rng), 0.01, 0.05, 0.02),
                   {quat(rng), vec3(rng, 20), {u(rng)}, quat(rng), vec3(rng, 20), {u(rng)}});
    checkJacobians(RelativeSe3Factor::create(qm, asV(vec3(rng, 5)), 0.01, 0.05), {quat(rng), vec3(rng, 20), quat(rng), vec3(rng, 20)});
    checkJacobians(PositionPriorFactor::create(asV(vec3(rng, 50)), asV(vec3(rng, 1.5)), Eigen::Vector3d(1.5, 1.5, 3.0)),
                   {quat(rng), vec3(rng, 20), quat(rng), vec3(rng, 30), {u(rng)}});
    checkJacobians(WorldPositionFactor::create(asV(vec3(rng, 20)), asV(vec3(rng, 1.5)), 0.7), {quat(rng), vec3(rng, 20), {u(rng)}});
    std::vector<double> g = vec3(rng, 1);
    checkJacobians(GravityFactor::create(asV(vec3(rng, 1)).normalized() + Eigen::Vector3d(0, 1, 0), 0.02), {quat(rng), g});
  }
}

TEST(BackendFactors, ZeroAtTheMeasuredPoses) {
  std::mt19937 rng(5);
  const Eigen::Quaterniond qi = asQ(quat(rng)), qj = asQ(quat(rng));
  const Eigen::Vector3d ti(1, 2, 3), tj(-4, 0.5, 7);
  const double lsi = 0.2, lsj = -0.1;
  // S_ij = S_i^-1 S_j.
  const Eigen::Quaterniond qij = qi.conjugate() * qj;
  const Eigen::Vector3d tij = qi.conjugate() * (tj - ti) * std::exp(-lsi);
  RelativePoseFactor f(qij, tij, lsj - lsi, 0.01, 0.05, 0.02);
  double r[7];
  ASSERT_TRUE(f(qi.coeffs().data(), ti.data(), &lsi, qj.coeffs().data(), tj.data(), &lsj, r));
  for (double v : r) EXPECT_NEAR(v, 0, 1e-9);
  // GPS: the antenna through an alignment.
  const Eigen::Quaterniond qa = asQ(quat(rng));
  const Eigen::Vector3d ta(100, -50, 3), lever(0.2, -1.1, -0.3);
  const double lsa = 0.05;
  const Eigen::Vector3d enu = qa * (ti * std::exp(lsa) + qi * lever) + ta;
  PositionPriorFactor p(enu, lever, Eigen::Vector3d(1, 1, 2));
  double rp[3];
  ASSERT_TRUE(p(qi.coeffs().data(), ti.data(), qa.coeffs().data(), ta.data(), &lsa, rp));
  for (double v : rp) EXPECT_NEAR(v, 0, 1e-9);
  // Gravity: the world's down seen from the camera.
  const Eigen::Vector3d gw = Eigen::Vector3d(0.1, 0.9, -0.2).normalized();
  GravityFactor gf(qi.conjugate() * gw, 0.01);
  double rg[3];
  ASSERT_TRUE(gf(qi.coeffs().data(), gw.data(), rg));
  for (double v : rg) EXPECT_NEAR(v, 0, 1e-9);
}
