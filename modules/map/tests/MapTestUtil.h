#pragma once

#include "orbis/map/Map.h"

namespace orbis::map::test {

/** A frame with `n` keypoints on a grid and a pose (camera at `centre`, looking along +z). */
inline Frame frame(long id, const Eigen::Vector3d& centre, int n = 20) {
  Frame f;
  f.id = id;
  f.time_s = 0.1 * static_cast<double>(id);
  for (int i = 0; i < n; ++i) f.features.keypoints.emplace_back(static_cast<float>(10 + 5 * i), static_cast<float>(20 + 3 * i), 31.f);
  f.features.descriptors = cv::Mat::zeros(n, 32, CV_8U);
  f.u_right.assign(static_cast<size_t>(n), -1.0);
  f.depth_m.assign(static_cast<size_t>(n), -1.0);
  f.close.assign(static_cast<size_t>(n), false);
  f.map_points.assign(static_cast<size_t>(n), -1);
  f.outlier.assign(static_cast<size_t>(n), false);
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.translation() = centre;
  f.T_cw = T_wc.inverse();
  f.has_pose = true;
  return f;
}

}  // namespace orbis::map::test
