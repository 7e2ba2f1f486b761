/** \file JacobianCheck.h
 * Test helper: a Ceres cost function's Jacobians against central differences (every factor of
 * the project is checked with it).
 */
#pragma once

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace orbis::testing {

/** Compares the analytic (autodiff) Jacobians of `cost` at `params` with central differences. */
inline void checkJacobians(ceres::CostFunction* cost, std::vector<std::vector<double>> params) {
  const int nr = cost->num_residuals();
  std::vector<double*> blocks;
  for (auto& p : params) blocks.push_back(p.data());
  std::vector<std::vector<double>> J(params.size());
  std::vector<double*> jac;
  for (size_t b = 0; b < params.size(); ++b) {
    J[b].resize(static_cast<size_t>(nr) * params[b].size());
    jac.push_back(J[b].data());
  }
  std::vector<double> r(static_cast<size_t>(nr));
  ASSERT_TRUE(cost->Evaluate(blocks.data(), r.data(), jac.data()));
  for (size_t b = 0; b < params.size(); ++b)
    for (size_t k = 0; k < params[b].size(); ++k) {
      const double h = 1e-6 * std::max(1.0, std::abs(params[b][k]));
      std::vector<double> rp(static_cast<size_t>(nr)), rm(static_cast<size_t>(nr));
      const double saved = params[b][k];
      params[b][k] = saved + h;
      cost->Evaluate(blocks.data(), rp.data(), nullptr);
      params[b][k] = saved - h;
      cost->Evaluate(blocks.data(), rm.data(), nullptr);
      params[b][k] = saved;
      for (int i = 0; i < nr; ++i) {
        const double numeric = (rp[static_cast<size_t>(i)] - rm[static_cast<size_t>(i)]) / (2 * h);
        const double analytic = J[b][static_cast<size_t>(i) * params[b].size() + k];
        EXPECT_NEAR(analytic, numeric, 1e-5 * std::max(1.0, std::abs(numeric))) << "block " << b << " param " << k << " residual " << i;
      }
    }
  delete cost;
}
}  // namespace orbis::testing
