/** \file Stats.h
 * The small timing and summary helpers every stage's statistics use.
 */
#pragma once

#include <algorithm>
#include <chrono>
#include <vector>

namespace orbis::core {

/** Milliseconds since `t0` (steady clock). */
inline double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/** The q-quantile (0..1) of `v` by the nearest rank (rounded); 0 for an empty vector. */
inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

}  // namespace orbis::core
