#include "orbis/gnss/Alignment.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

#include "orbis/core/Sim3.h"
#include "orbis/core/SplitMix.h"

namespace orbis::gnss {

Eigen::Vector3d principalSpread(const std::vector<Eigen::Vector3d>& points) {
  if (points.size() < 2) return Eigen::Vector3d::Zero();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  cov /= static_cast<double>(points.size());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0).cwiseSqrt();  // ascending
  return {ev[2], ev[1], ev[0]};
}

namespace {
void residuals(Alignment& a, const std::vector<Eigen::Vector3d>& slam, const std::vector<Eigen::Vector3d>& enu,
               const std::vector<size_t>& use) {
  double s2 = 0, h2 = 0;
  for (size_t i : use) {
    const Eigen::Vector3d d = a.toEnu(slam[i]) - enu[i];
    s2 += d.squaredNorm();
    h2 += d.head<2>().squaredNorm();
  }
  a.rmse_m = use.empty() ? 0 : std::sqrt(s2 / use.size());
  a.rmse_horizontal_m = use.empty() ? 0 : std::sqrt(h2 / use.size());
}

Alignment fit(const std::vector<Eigen::Vector3d>& slam, const std::vector<Eigen::Vector3d>& enu, const std::vector<size_t>& use,
              bool with_scale) {
  Eigen::Matrix3Xd src(3, use.size()), dst(3, use.size());
  for (size_t k = 0; k < use.size(); ++k) {
    src.col(static_cast<long>(k)) = slam[use[k]];
    dst.col(static_cast<long>(k)) = enu[use[k]];
  }
  const core::Sim3 S = core::umeyama(src, dst, with_scale);
  Alignment a;
  a.scale = S.scale;
  a.R = S.R;
  a.t = S.t;
  a.valid = true;
  a.status = "ok";
  a.pairs = slam.size();
  a.inliers = use.size();
  residuals(a, slam, enu, use);
  return a;
}
}  // namespace

Alignment umeyamaFit(const std::vector<Eigen::Vector3d>& slam, const std::vector<Eigen::Vector3d>& enu, bool with_scale) {
  std::vector<size_t> all(slam.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  if (all.size() < 3) return {};
  return fit(slam, enu, all, with_scale);
}

Alignment align(const std::vector<Eigen::Vector3d>& slam, const std::vector<Eigen::Vector3d>& enu, const AlignmentOptions& o) {
  Alignment none;
  none.pairs = slam.size();
  const Eigen::Vector3d spread = principalSpread(enu);
  none.spread_m = spread[0];
  none.lateral_m = spread[1];
  if (slam.size() != enu.size() || slam.size() < std::max<size_t>(3, o.min_pairs)) {
    none.status = "not enough pairs (" + std::to_string(slam.size()) + " of " + std::to_string(o.min_pairs) + ")";
    return none;
  }
  if (spread[0] < o.min_spread_m) {
    none.status = "path too short";
    return none;
  }
  if (spread[1] < o.min_lateral_m) {
    none.status = "path too straight: a rotation about it is unobservable";
    return none;
  }
  uint64_t state = o.seed;
  const size_t n = slam.size();
  std::vector<size_t> best;
  for (int it = 0; it < o.iterations; ++it) {
    size_t s[3];
    s[0] = core::splitMix64(state) % n;
    do s[1] = core::splitMix64(state) % n; while (s[1] == s[0]);
    do s[2] = core::splitMix64(state) % n; while (s[2] == s[0] || s[2] == s[1]);
    const std::vector<size_t> sample{s[0], s[1], s[2]};
    // Skip nearly collinear samples.
    const Eigen::Vector3d a = enu[s[1]] - enu[s[0]], b = enu[s[2]] - enu[s[0]];
    if (a.cross(b).norm() < 1e-3 * a.norm() * b.norm() + 1e-9) continue;
    const Alignment m = fit(slam, enu, sample, o.with_scale);
    std::vector<size_t> inl;
    for (size_t i = 0; i < n; ++i)
      if ((m.toEnu(slam[i]) - enu[i]).norm() < o.inlier_m) inl.push_back(i);
    if (inl.size() > best.size()) best = inl;
  }
  if (best.size() < std::max<size_t>(3, o.min_pairs / 2)) {
    none.status = "no consistent alignment (" + std::to_string(best.size()) + " inliers)";
    return none;
  }
  // Refit on the inliers; the inliers must themselves span the plane.
  std::vector<Eigen::Vector3d> inlier_enu;
  for (size_t i : best) inlier_enu.push_back(enu[i]);
  const Eigen::Vector3d inlier_spread = principalSpread(inlier_enu);
  if (inlier_spread[1] < o.min_lateral_m) {
    none.status = "inliers too straight";
    return none;
  }
  Alignment a = fit(slam, enu, best, o.with_scale);
  // One refinement: the inlier set of the refit.
  std::vector<size_t> again;
  for (size_t i = 0; i < n; ++i)
    if ((a.toEnu(slam[i]) - enu[i]).norm() < o.inlier_m) again.push_back(i);
  if (again.size() >= best.size()) a = fit(slam, enu, again, o.with_scale);
  a.pairs = n;
  a.spread_m = spread[0];
  a.lateral_m = spread[1];
  return a;
}

}  // namespace orbis::gnss
