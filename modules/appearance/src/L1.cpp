#include "orbis/appearance/L1.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <limits>

namespace orbis::appearance {

namespace {

/** The homotopy over every column of [I D]. */
L1Result solveWhole(const Eigen::MatrixXf& D, const Eigen::VectorXf& y, const L1Options& o) {
  L1Result r;
  const int d = static_cast<int>(y.size());
  const int N = static_cast<int>(D.cols());
  const int off = o.error_part ? d : 0;
  const int n = off + N;
  r.correlations = N > 0 ? Eigen::VectorXf(D.transpose() * y) : Eigen::VectorXf();
  if (n == 0 || d == 0) return r;
  // c = A^T (y - A x): the correlations of every column with the residual.
  Eigen::VectorXd c(n);
  if (o.error_part) c.head(d) = y.cast<double>();
  if (N > 0) c.tail(N) = r.correlations.cast<double>();
  Eigen::Index j0 = 0;
  double lambda = c.cwiseAbs().maxCoeff(&j0);
  r.lambda_max = lambda;
  r.lambda = lambda;
  if (!(lambda > o.lambda)) {  // x = 0 already solves it
    r.reached_lambda = true;
    return r;
  }
  // Each support atom keeps its column of A^T A (A^T col): an identity atom's is (e_i, row i of
  // D), read without a pass over D; a map atom's costs one product D^T d_m when it enters. The
  // step direction's correlations are then a sum over the support, not a product with D.
  std::vector<int> support;
  std::vector<double> sign, x;
  std::vector<Eigen::VectorXf> gram;  // A^T col_p, length n
  std::vector<char> active(static_cast<size_t>(n), 0);
  auto enter = [&](int j) {
    active[static_cast<size_t>(j)] = 1;
    support.push_back(j);
    sign.push_back(c[j] > 0 ? 1.0 : -1.0);
    x.push_back(0.0);
    Eigen::VectorXf g(n);
    if (j < off) {
      if (o.error_part) {
        g.head(d).setZero();
        g[j] = 1;
      }
      if (N > 0) g.tail(N) = D.row(j).transpose();
    } else {
      if (o.error_part) g.head(d) = D.col(j - off);
      if (N > 0) g.tail(N).noalias() = D.transpose() * D.col(j - off);
    }
    gram.push_back(std::move(g));
  };
  enter(static_cast<int>(j0));
  Eigen::VectorXd a(n);
  Eigen::VectorXf af(n);
  const double tiny = 1e-12;
  for (int it = 0; it < o.max_iterations; ++it) {
    const int k = static_cast<int>(support.size());
    Eigen::MatrixXd G(k, k);
    Eigen::VectorXd z(k);
    for (int p = 0; p < k; ++p) {
      z[p] = sign[static_cast<size_t>(p)];
      for (int q = 0; q < k; ++q) G(p, q) = gram[static_cast<size_t>(p)][support[static_cast<size_t>(q)]];
    }
    G = 0.5 * (G + G.transpose()).eval();
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(G);
    const Eigen::VectorXd delta = ldlt.solve(z);
    if (ldlt.info() != Eigen::Success || !delta.allFinite() || (G * delta - z).norm() > 1e-6 * (1 + z.norm())) break;  // singular support
    af.setZero();
    for (int p = 0; p < k; ++p) af += static_cast<float>(delta[p]) * gram[static_cast<size_t>(p)];
    a = af.cast<double>();
    for (int p = 0; p < k; ++p) a[support[static_cast<size_t>(p)]] = z[p];  // exact on the support
    double gamma_plus = std::numeric_limits<double>::infinity();
    int j_plus = -1;
    for (int j = 0; j < n; ++j) {
      if (active[static_cast<size_t>(j)]) continue;
      const double aj = a[j], cj = c[j];
      if (1 - aj > tiny) {
        const double g = (lambda - cj) / (1 - aj);
        if (g > tiny && g < gamma_plus) gamma_plus = g, j_plus = j;
      }
      if (1 + aj > tiny) {
        const double g = (lambda + cj) / (1 + aj);
        if (g > tiny && g < gamma_plus) gamma_plus = g, j_plus = j;
      }
    }
    double gamma_minus = std::numeric_limits<double>::infinity();
    int i_minus = -1;
    for (int p = 0; p < k; ++p) {
      if (delta[p] == 0) continue;
      const double g = -x[static_cast<size_t>(p)] / delta[p];
      if (g > tiny && g < gamma_minus) gamma_minus = g, i_minus = p;
    }
    const double gamma_end = lambda - o.lambda;
    const double gamma = std::min({gamma_plus, gamma_minus, gamma_end});
    for (int p = 0; p < k; ++p) x[static_cast<size_t>(p)] += gamma * delta[p];
    c -= gamma * a;
    lambda -= gamma;
    for (int p = 0; p < k; ++p) c[support[static_cast<size_t>(p)]] = lambda * z[p];  // no drift on the support
    r.iterations = it + 1;
    r.lambda = lambda;
    if (gamma == gamma_end) {
      r.reached_lambda = true;
      break;
    }
    if (gamma_minus < gamma_plus) {
      const auto at = static_cast<size_t>(i_minus);
      active[static_cast<size_t>(support[at])] = 0;
      support.erase(support.begin() + i_minus);
      sign.erase(sign.begin() + i_minus);
      x.erase(x.begin() + i_minus);
      gram.erase(gram.begin() + i_minus);
      if (support.empty()) break;
    } else {
      enter(j_plus);
    }
  }
  for (size_t p = 0; p < support.size(); ++p)
    if (x[p] != 0) r.support.push_back({support[p], x[p]});
  return r;
}

/** The homotopy over a working set W of map columns (every error column stays), checked against
 * the whole map: x solves the whole problem at the path's lambda when no column outside W has a
 * residual correlation above lambda (the lasso's optimality condition, which the columns in W
 * meet by construction). Columns that break it join W and the path is solved again. */
L1Result solveWorkingSet(const Eigen::MatrixXf& D, const Eigen::VectorXf& y, const L1Options& o,
                         const Eigen::VectorXf& correlations, int* rounds) {
  const int d = static_cast<int>(y.size());
  const int N = static_cast<int>(D.cols());
  const int off = o.error_part ? d : 0;
  // The first working set: the columns most correlated with y (the path's first map column is
  // the most correlated one, and the others that enter early are near it).
  std::vector<int> order(static_cast<size_t>(N));
  for (int j = 0; j < N; ++j) order[static_cast<size_t>(j)] = j;
  const int first = std::min(N, o.working_set);
  std::nth_element(order.begin(), order.begin() + first - 1, order.end(),
                   [&](int a, int b) { return std::abs(correlations[a]) > std::abs(correlations[b]); });
  std::vector<int> W(order.begin(), order.begin() + first);
  std::vector<char> in(static_cast<size_t>(N), 0);
  for (int j : W) in[static_cast<size_t>(j)] = 1;
  L1Options sub = o;
  sub.working_set = 0;
  for (int round = 1;; ++round) {
    *rounds = round;
    std::sort(W.begin(), W.end());  // the whole solver's column order, for its ties
    Eigen::MatrixXf DW(D.rows(), static_cast<Eigen::Index>(W.size()));
    for (size_t i = 0; i < W.size(); ++i) DW.col(static_cast<Eigen::Index>(i)) = D.col(W[i]);
    L1Result r = solveWhole(DW, y, sub);
    // The residual and every map column's correlation with it.
    Eigen::VectorXf residual = y;
    for (auto& [index, x] : r.support) {
      if (index < off)
        residual[index] -= static_cast<float>(x);
      else
        residual -= static_cast<float>(x) * DW.col(index - off);
    }
    const Eigen::VectorXf c = D.transpose() * residual;
    const float bound = static_cast<float>(r.lambda) * (1 + 1e-4f) + 1e-6f;
    std::vector<int> violators;
    for (int j = 0; j < N; ++j)
      if (!in[static_cast<size_t>(j)] && std::abs(c[j]) > bound) violators.push_back(j);
    if (violators.empty() || static_cast<int>(W.size()) == N) {
      for (auto& [index, x] : r.support)
        if (index >= off) index = off + W[static_cast<size_t>(index - off)];
      r.correlations = correlations;
      return r;
    }
    // The strongest violators join (as many as the working set had at first, at most), and the
    // path is solved again on the larger set.
    const size_t add = std::min(violators.size(), static_cast<size_t>(std::max(o.working_set, 1)));
    std::partial_sort(violators.begin(), violators.begin() + static_cast<std::ptrdiff_t>(add), violators.end(),
                      [&](int a, int b) { return std::abs(c[a]) > std::abs(c[b]); });
    for (size_t i = 0; i < add; ++i) {
      in[static_cast<size_t>(violators[i])] = 1;
      W.push_back(violators[i]);
    }
  }
}

}  // namespace

L1Result solveHomotopy(const Eigen::MatrixXf& D, const Eigen::VectorXf& y, const L1Options& o) {
  const int N = static_cast<int>(D.cols());
  if (o.working_set <= 0 || N <= o.working_set || y.size() == 0) return solveWhole(D, y, o);
  const Eigen::VectorXf correlations = D.transpose() * y;
  int rounds = 0;
  L1Result r = solveWorkingSet(D, y, o, correlations, &rounds);
  r.working_set_rounds = rounds;
  return r;
}

}  // namespace orbis::appearance
