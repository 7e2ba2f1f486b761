// The homotopy solver on problems with known sparse solutions, checked by the optimality (KKT)
// conditions of the l1 problem rather than by the solver's own bookkeeping.
#include <gtest/gtest.h>

#include <random>

#include "orbis/appearance/L1.h"

using namespace orbis::appearance;

namespace {

Eigen::MatrixXf randomDictionary(int d, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  Eigen::MatrixXf D(d, n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < d; ++i) D(i, j) = g(rng);
    D.col(j).normalize();
  }
  return D;
}

/** The dense solution vector over A's columns. */
Eigen::VectorXd dense(const L1Result& r, int n) {
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  for (const auto& [i, v] : r.support) x[i] = v;
  return x;
}

Eigen::MatrixXd fullA(const Eigen::MatrixXf& D, bool error_part) {
  const int d = static_cast<int>(D.rows());
  Eigen::MatrixXd A(d, (error_part ? d : 0) + D.cols());
  if (error_part) A.leftCols(d) = Eigen::MatrixXd::Identity(d, d);
  A.rightCols(D.cols()) = D.cast<double>();
  return A;
}

/** KKT of min 1/2 |y - Ax|^2 + lambda |x|_1: |A^T r| <= lambda everywhere, = lambda sign(x) on
 * the support. Returns the largest violation. */
double kktViolation(const Eigen::MatrixXd& A, const Eigen::VectorXd& y, const Eigen::VectorXd& x, double lambda) {
  const Eigen::VectorXd c = A.transpose() * (y - A * x);
  double worst = 0;
  for (int j = 0; j < c.size(); ++j) {
    if (x[j] != 0) worst = std::max(worst, std::abs(c[j] - lambda * (x[j] > 0 ? 1 : -1)));
    else worst = std::max(worst, std::abs(c[j]) - lambda);
  }
  return worst;
}

}  // namespace

TEST(L1Homotopy, RecoversAThreeSparseCombinationAndMeetsTheOptimalityConditions) {
  const Eigen::MatrixXf D = randomDictionary(64, 400, 3);
  Eigen::VectorXf y = 0.8f * D.col(17) + 0.45f * D.col(250) + 0.3f * D.col(3);
  y.normalize();
  L1Options o;
  o.lambda = 0.01;
  o.error_part = false;
  o.max_iterations = 100;
  const L1Result r = solveHomotopy(D, y, o);
  ASSERT_TRUE(r.reached_lambda);
  const Eigen::VectorXd x = dense(r, 400);
  EXPECT_LT(kktViolation(fullA(D, false), y.cast<double>(), x, o.lambda), 1e-4);
  // The true atoms carry the solution, in the right order.
  Eigen::Index top = 0;
  x.maxCoeff(&top);
  EXPECT_EQ(top, 17);
  EXPECT_GT(x[250], 0.2);
  EXPECT_GT(x[3], 0.1);
  double others = 0;
  for (int j = 0; j < 400; ++j)
    if (j != 17 && j != 250 && j != 3) others += std::abs(x[j]);
  EXPECT_LT(others, 0.05);
}

TEST(L1Homotopy, TheErrorPartAbsorbsASparseCorruptionAndTheMatchSurvivesIt) {
  const int d = 64;
  const Eigen::MatrixXf D = randomDictionary(d, 1000, 5);
  Eigen::VectorXf y = D.col(421);
  // A few corrupted components (an occluder, a reflection): sparse, large.
  y[5] += 0.6f;
  y[40] -= 0.5f;
  y.normalize();
  L1Options o;
  o.lambda = 0.02;
  o.max_iterations = 60;
  const L1Result r = solveHomotopy(D, y, o);
  ASSERT_TRUE(r.reached_lambda);
  const Eigen::VectorXd x = dense(r, d + 1000);
  EXPECT_LT(kktViolation(fullA(D, true), y.cast<double>(), x, o.lambda), 1e-4);
  int best = -1;
  double bx = 0;
  for (const auto& [i, v] : r.support)
    if (mapColumn(i, d, true) >= 0 && v > bx) bx = v, best = mapColumn(i, d, true);
  EXPECT_EQ(best, 421);
  EXPECT_GT(x[5], 0.1);   // the corruption went to the error part
  EXPECT_LT(x[40], -0.1);
}

TEST(L1Homotopy, ALambdaAboveTheMaximumGivesTheZeroSolution) {
  const Eigen::MatrixXf D = randomDictionary(32, 50, 7);
  Eigen::VectorXf y = D.col(1);
  L1Options o;
  o.lambda = 1.5;  // above every correlation of a unit vector with unit columns
  const L1Result r = solveHomotopy(D, y, o);
  EXPECT_TRUE(r.reached_lambda);
  EXPECT_TRUE(r.support.empty());
  EXPECT_EQ(r.iterations, 0);
  EXPECT_NEAR(r.lambda_max, 1.0, 1e-5);
}

TEST(L1Homotopy, AnEmptyMapAndDuplicatedColumnsEndCleanly) {
  Eigen::MatrixXf empty(16, 0);
  Eigen::VectorXf y = Eigen::VectorXf::Ones(16).normalized();
  L1Options o;
  o.error_part = false;
  EXPECT_TRUE(solveHomotopy(empty, y, o).support.empty());
  Eigen::MatrixXf D = randomDictionary(16, 10, 9);
  D.col(4) = D.col(2);  // the same image twice
  y = D.col(2);
  o.lambda = 1e-4;
  o.max_iterations = 50;
  const L1Result r = solveHomotopy(D, y, o);
  ASSERT_FALSE(r.support.empty());
  const int m = r.support.front().first;
  EXPECT_TRUE(m == 2 || m == 4);
  EXPECT_LE(r.iterations, 50);
}

TEST(L1Homotopy, AWorkingSetGivesTheWholeMapsSolutionAndGrowsWhenTheCheckFails) {
  // Queries made of map columns, a few of them weakly correlated with the query as a whole, so
  // that a small first working set misses columns of the solution and must grow.
  const int d = 64, N = 3000;
  const Eigen::MatrixXf D = randomDictionary(d, N, 5);
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> col(0, N - 1);
  std::normal_distribution<float> g;
  int grew = 0;
  for (int q = 0; q < 20; ++q) {
    Eigen::VectorXf y = Eigen::VectorXf::Zero(d);
    for (int k = 0; k < 6; ++k) y += (k == 0 ? 1.0f : 0.4f / static_cast<float>(k)) * D.col(col(rng));
    for (int i = 0; i < d; ++i) y[i] += 0.05f * g(rng);
    y.normalize();
    for (bool error_part : {true, false}) {
      L1Options whole;
      whole.lambda = 0.02;
      whole.max_iterations = 200;
      whole.error_part = error_part;
      L1Options ws = whole;
      ws.working_set = 8;
      const L1Result a = solveHomotopy(D, y, whole);
      const L1Result b = solveHomotopy(D, y, ws);
      ASSERT_TRUE(a.reached_lambda);
      ASSERT_TRUE(b.reached_lambda);
      EXPECT_EQ(a.working_set_rounds, 0);
      EXPECT_GE(b.working_set_rounds, 1);
      if (b.working_set_rounds > 1) ++grew;
      const int n = (error_part ? d : 0) + N;
      const Eigen::VectorXd xa = dense(a, n), xb = dense(b, n);
      EXPECT_LT((xa - xb).cwiseAbs().maxCoeff(), 1e-4) << "query " << q;
      // The optimality conditions hold over the whole map, not only the working set.
      EXPECT_LT(kktViolation(fullA(D, error_part), y.cast<double>(), xb, b.lambda), 1e-4) << "query " << q;
      EXPECT_EQ(b.correlations.size(), N);
      EXPECT_LT((b.correlations - a.correlations).cwiseAbs().maxCoeff(), 1e-6);
    }
  }
  EXPECT_GT(grew, 0) << "the first working set always held: the test does not exercise the check";
}

TEST(L1Homotopy, AWorkingSetAsLargeAsTheMapIsTheWholeSolver) {
  const Eigen::MatrixXf D = randomDictionary(32, 50, 2);
  Eigen::VectorXf y = (D.col(4) + 0.5f * D.col(9)).normalized();
  L1Options o;
  o.working_set = 50;
  EXPECT_EQ(solveHomotopy(D, y, o).working_set_rounds, 0);
}
