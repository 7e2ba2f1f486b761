/** \file L1.h
 * Sparse place recognition as an l1 problem (Latif et al.'s loop closing by sparse optimisation,
 * AGA-SLAM's noise-aware form): the query descriptor y is explained by a few map descriptors and
 * a sparse error, y = [I  D] [e; c], found by basis pursuit denoising
 *   min_x  1/2 ||y - A x||^2 + lambda ||x||_1,   A = [I  D]  (or A = D without the error part)
 * with the homotopy (LARS-Lasso) algorithm: x follows the piecewise-linear solution path from
 * lambda_max = ||A^T y||_inf, where x = 0, down to the requested lambda, one support change
 * (a column entering or leaving) per step. The first column to enter is the one most correlated
 * with y; with unit columns that is the brute-force cosine top-1 unless the error part explains
 * y better. Each step costs one product D^T v (d x N) and a k x k solve (k: support size).
 *
 * On a large map, the path is followed over a working set of the map columns most correlated
 * with y (`working_set`), and the result checked against the whole map: it is the whole
 * problem's solution when no other column's correlation with the residual exceeds lambda (the
 * lasso's optimality condition). Columns that break it join the set and the path is solved
 * again, so the answer is the whole map's, at the cost of two products with D instead of one per
 * step.
 */
#pragma once

#include <Eigen/Core>

#include <vector>

namespace orbis::appearance {

struct L1Options {
  double lambda = 0.05;       ///< the target lambda (absolute; columns and y have unit norm)
  int max_iterations = 30;    ///< support changes at most
  bool error_part = true;     ///< A = [I D] (the noise-aware form) instead of A = D
  /** Map columns of the first working set (0: the path over the whole map at every step). */
  int working_set = 0;
};

struct L1Result {
  /** The non-zero coefficients: index < d is the error part (row of y), index >= d is map
   * column index - d (or index itself without the error part: see column()). */
  std::vector<std::pair<int, double>> support;
  double lambda = 0;       ///< where the path stopped
  double lambda_max = 0;   ///< ||A^T y||_inf
  int iterations = 0;
  /** Paths solved on a working set (0: none, the whole map; 1: the first set held). */
  int working_set_rounds = 0;
  bool reached_lambda = false;  ///< false: stopped by max_iterations or a singular support
  /** D^T y: every map column's correlation with y (the cosines for unit vectors), a by-product
   * of the first step. */
  Eigen::VectorXf correlations;
};

/** Solves the problem above. `D`: d x N, unit columns (float); `y`: d, unit norm. An empty map
 * gives an empty support. */
L1Result solveHomotopy(const Eigen::MatrixXf& D, const Eigen::VectorXf& y, const L1Options& options);

/** The map column of a support index (-1 for the error part). */
inline int mapColumn(int index, int dims, bool error_part) { return error_part ? (index >= dims ? index - dims : -1) : index; }

}  // namespace orbis::appearance
