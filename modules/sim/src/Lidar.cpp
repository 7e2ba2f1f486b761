#include "orbis/sim/Lidar.h"

#include <algorithm>
#include <cmath>

namespace orbis::sim {
namespace {
/** Camera (x right, y down, z forward) looking along azimuth `a` of the sensor frame. */
Eigen::Matrix3d faceRotation(double a) {
  Eigen::Matrix3d R;
  const Eigen::Vector3d forward(std::cos(a), std::sin(a), 0), right(std::sin(a), -std::cos(a), 0);
  R.col(0) = right;
  R.col(1) = Eigen::Vector3d(0, 0, -1);
  R.col(2) = forward;
  return R;
}
}  // namespace

LidarModel::LidarModel(const World& world, const SimLidarParams& p) : p_(p) {
  // Each face covers 90 degrees of azimuth (plus a margin); rows cover the elevation range at
  // the face edges, where a beam's vertical image coordinate is largest.
  const int width = std::max(64, p.azimuth_steps / 4 + 8);
  face_.width = width;
  face_.fx = face_.fy = (width / 2.0) / std::tan(47.0 * M_PI / 180);
  const double max_tan = std::max(std::abs(std::tan(p.elevation_min_deg * M_PI / 180)),
                                  std::abs(std::tan(p.elevation_max_deg * M_PI / 180))) / std::cos(M_PI / 4);
  face_.height = std::max(8, static_cast<int>(std::ceil(2 * face_.fy * max_tan)) + 8);
  face_.cx = (face_.width - 1) / 2.0;
  face_.cy = (face_.height - 1) / 2.0;
  renderer_ = std::make_unique<Renderer>(world, face_, 0.3);
}

Eigen::Isometry3d LidarModel::mount() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(p_.mount_yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(p_.mount_x_m, p_.mount_y_m, p_.mount_z_m);
  return T;
}

std::vector<Eigen::Vector3f> LidarModel::scan(const Eigen::Isometry3d& T_ws, Random& rng) const {
  std::vector<Eigen::Vector3f> points;
  Lighting light;
  RenderResult faces[4];
  for (int k = 0; k < 4; ++k) {
    Eigen::Isometry3d T_sc = Eigen::Isometry3d::Identity();
    T_sc.linear() = faceRotation(k * M_PI / 2);
    renderer_->render(T_ws * T_sc, light, faces[k]);
  }
  for (int b = 0; b < p_.beams; ++b) {
    const double e = (p_.beams == 1 ? p_.elevation_min_deg
                                    : p_.elevation_min_deg + (p_.elevation_max_deg - p_.elevation_min_deg) * b / (p_.beams - 1)) *
                     M_PI / 180;
    for (int i = 0; i < p_.azimuth_steps; ++i) {
      const double a = 2 * M_PI * i / p_.azimuth_steps;
      const Eigen::Vector3d d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
      const int k = static_cast<int>(std::lround(a / (M_PI / 2))) % 4;
      const Eigen::Vector3d c = faceRotation(k * M_PI / 2).transpose() * d;  // in the face camera
      if (c.z() <= 0) continue;
      const double x = face_.fx * c.x() / c.z() + face_.cx, y = face_.fy * c.y() / c.z() + face_.cy;
      const int u = static_cast<int>(std::floor(x)), v = static_cast<int>(std::floor(y));
      if (u < 0 || v < 0 || u + 1 >= face_.width || v + 1 >= face_.height) continue;
      // The render tells which quads the beam may hit (those seen around its pixel); the range is
      // the exact beam-plane intersection with the nearest of them.
      const Eigen::Vector3d origin = T_ws.translation(), dir = T_ws.linear() * d;
      double best = INFINITY;
      int tried[9];
      int n_tried = 0;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          const int uu = std::clamp(u + du, 0, face_.width - 1), vv = std::clamp(v + dv, 0, face_.height - 1);
          const int qi = faces[k].surface.at<int32_t>(vv, uu);
          if (qi < 0 || std::find(tried, tried + n_tried, qi) != tried + n_tried) continue;
          tried[n_tried++] = qi;
          const Quad& q = renderer_->world().quads[static_cast<size_t>(qi)];
          const Eigen::Vector3d nrm = q.u.cross(q.v);
          const double den = nrm.dot(dir);
          if (std::abs(den) < 1e-12) continue;
          const double tq = nrm.dot(q.origin - origin) / den;
          if (tq <= 0 || tq >= best) continue;
          const Eigen::Vector3d rel = origin + tq * dir - q.origin;
          const double a = rel.dot(q.u) / q.u.squaredNorm(), b = rel.dot(q.v) / q.v.squaredNorm();
          if (a < -1e-9 || a > 1 + 1e-9 || b < -1e-9 || b > 1 + 1e-9) continue;
          best = tq;
        }
      if (!std::isfinite(best)) continue;
      const double depth = best * c.z();
      const double range = depth / c.z() + rng.gaussian(p_.range_noise_m);
      if (range <= 0.3 || range > p_.max_range_m) continue;
      points.push_back((range * d).cast<float>());
    }
  }
  return points;
}

}  // namespace orbis::sim
