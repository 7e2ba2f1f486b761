#include "orbis/sim/Renderer.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace orbis::sim {

Eigen::Vector2d CameraModel::project(const Eigen::Vector3d& p) const {
  const double x = p.x() / p.z(), y = p.y() / p.z();
  const double r2 = x * x + y * y;
  const double radial = 1 + k1 * r2 + k2 * r2 * r2;
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  return {fx * xd + cx, fy * yd + cy};
}

namespace {
/** Undistorts a normalised point by fixed-point iteration (as OpenCV does). */
Eigen::Vector2d undistortNormalised(const CameraModel& c, double xd, double yd) {
  double x = xd, y = yd;
  for (int i = 0; i < 20; ++i) {
    const double r2 = x * x + y * y;
    const double radial = 1 + c.k1 * r2 + c.k2 * r2 * r2;
    const double dx = 2 * c.p1 * x * y + c.p2 * (r2 + 2 * x * x);
    const double dy = c.p1 * (r2 + 2 * y * y) + 2 * c.p2 * x * y;
    x = (xd - dx) / radial;
    y = (yd - dy) / radial;
  }
  return {x, y};
}
}  // namespace

Renderer::Renderer(const World& world, const CameraModel& camera, double near_m)
    : world_(world), camera_(camera), near_(near_m) {
  if (!camera_.distorted()) return;
  // Where each output pixel looks, in ideal pixel coordinates with the same focal length.
  map_x_.create(camera_.height, camera_.width, CV_32F);
  map_y_.create(camera_.height, camera_.width, CV_32F);
  double min_x = 1e9, min_y = 1e9, max_x = -1e9, max_y = -1e9;
  for (int v = 0; v < camera_.height; ++v)
    for (int u = 0; u < camera_.width; ++u) {
      const auto n = undistortNormalised(camera_, (u - camera_.cx) / camera_.fx, (v - camera_.cy) / camera_.fy);
      const double ix = camera_.fx * n.x(), iy = camera_.fy * n.y();
      map_x_.at<float>(v, u) = static_cast<float>(ix);
      map_y_.at<float>(v, u) = static_cast<float>(iy);
      min_x = std::min(min_x, ix), max_x = std::max(max_x, ix);
      min_y = std::min(min_y, iy), max_y = std::max(max_y, iy);
    }
  ideal_cx_ = -std::floor(min_x) + 2;
  ideal_cy_ = -std::floor(min_y) + 2;
  ideal_width_ = static_cast<int>(std::ceil(max_x) + ideal_cx_) + 3;
  ideal_height_ = static_cast<int>(std::ceil(max_y) + ideal_cy_) + 3;
  map_x_ += ideal_cx_;
  map_y_ += ideal_cy_;
}

void Renderer::render(const Eigen::Isometry3d& T_wc, const Lighting& light, RenderResult& out) const {
  if (!camera_.distorted()) {
    renderIdeal(T_wc, light, camera_.width, camera_.height, camera_.cx, camera_.cy, out.radiance, out.depth, out.surface);
    return;
  }
  cv::Mat radiance, depth, surface;
  renderIdeal(T_wc, light, ideal_width_, ideal_height_, ideal_cx_, ideal_cy_, radiance, depth, surface);
  cv::remap(surface, out.surface, map_x_, map_y_, cv::INTER_NEAREST, cv::BORDER_REPLICATE);
  cv::remap(radiance, out.radiance, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  // Depth along the distorted pixel's own ray: nearest ideal sample keeps edges sharp.
  cv::remap(depth, out.depth, map_x_, map_y_, cv::INTER_NEAREST, cv::BORDER_REPLICATE);
}

void Renderer::renderIdeal(const Eigen::Isometry3d& T_wc, const Lighting& light, int W, int H, double cx,
                           double cy, cv::Mat& radiance, cv::Mat& depth, cv::Mat& surface) const {
  const double fx = camera_.fx, fy = camera_.fy;
  const float inf = std::numeric_limits<float>::infinity();
  radiance.create(H, W, CV_32F);
  depth.create(H, W, CV_32F);
  depth.setTo(inf);
  surface.create(H, W, CV_32S);
  surface.setTo(-1);
  const Eigen::Isometry3d T_cw = T_wc.inverse();
  const Eigen::Matrix3d R = T_cw.linear();
  const Eigen::Vector3d t = T_cw.translation();

  for (size_t qi = 0; qi < world_.quads.size(); ++qi) {
    const Quad& q = world_.quads[qi];
    const Eigen::Vector3d p0 = R * q.origin + t, U = R * q.u, V = R * q.v;
    // Clip the polygon to z > near to bound the pixels it can cover.
    const Eigen::Vector3d corners[4] = {p0, p0 + U, p0 + U + V, p0 + V};
    Eigen::Vector3d clipped[8];
    int n = 0;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d& a = corners[i];
      const Eigen::Vector3d& b = corners[(i + 1) % 4];
      const bool ina = a.z() > near_, inb = b.z() > near_;
      if (ina) clipped[n++] = a;
      if (ina != inb) clipped[n++] = a + (b - a) * ((near_ - a.z()) / (b.z() - a.z()));
    }
    if (n < 3) continue;
    double umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30;
    for (int i = 0; i < n; ++i) {
      const double u = fx * clipped[i].x() / clipped[i].z() + cx, v = fy * clipped[i].y() / clipped[i].z() + cy;
      umin = std::min(umin, u), umax = std::max(umax, u);
      vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    }
    const int u0 = std::max(0, static_cast<int>(std::floor(umin))), u1 = std::min(W - 1, static_cast<int>(std::ceil(umax)));
    const int v0 = std::max(0, static_cast<int>(std::floor(vmin))), v1 = std::min(H - 1, static_cast<int>(std::ceil(vmax)));
    if (u0 > u1 || v0 > v1) continue;

    const Eigen::Vector3d normal = U.cross(V);
    const double c = normal.dot(p0);
    if (std::abs(c) < 1e-12) continue;  // seen edge-on through the camera centre
    const double UU = U.squaredNorm(), VV = V.squaredNorm();
    const double p0U = p0.dot(U), p0V = p0.dot(V);
    const double lenU = std::sqrt(UU), lenV = std::sqrt(VV), nlen = normal.norm();
    const Texture& tex = world_.textures[q.texture];
    const double ppm = tex.pixels_per_m;
    const Eigen::Vector3d n_world = (q.u.cross(q.v)).normalized();
    const float shade = static_cast<float>(
        q.albedo * (light.ambient + (1 - light.ambient) * std::abs(n_world.dot(light.sun_direction))));

    for (int v = v0; v <= v1; ++v) {
      const double y = (v - cy) / fy;
      float* rad = radiance.ptr<float>(v);
      float* dep = depth.ptr<float>(v);
      int32_t* srf = surface.ptr<int32_t>(v);
      // Linear in x along the row: n.d, U.d, V.d with d = (x, y, 1).
      const double nd0 = normal.y() * y + normal.z(), Ud0 = U.y() * y + U.z(), Vd0 = V.y() * y + V.z();
      for (int u = u0; u <= u1; ++u) {
        const double x = (u - cx) / fx;
        const double nd = normal.x() * x + nd0;
        if (std::abs(nd) < 1e-12) continue;
        const double z = c / nd;
        if (z <= near_ || z >= dep[u]) continue;
        const double a = (z * (U.x() * x + Ud0) - p0U) / UU;
        if (a < 0 || a > 1) continue;
        const double b = (z * (V.x() * x + Vd0) - p0V) / VV;
        if (b < 0 || b > 1) continue;
        const double d2 = x * x + y * y + 1;
        const double footprint = z * d2 * nlen * ppm / (fx * std::abs(nd));
        const float value = tex.sample((a * lenU + q.tex_offset_m.x()) * ppm, (b * lenV + q.tex_offset_m.y()) * ppm, footprint);
        dep[u] = static_cast<float>(z);
        rad[u] = shade * value;
        srf[u] = static_cast<int32_t>(qi);
      }
    }
  }
  // Sky where nothing was hit: brighter towards the zenith.
  const Eigen::Vector3d up_cam = R * Eigen::Vector3d::UnitZ();
  for (int v = 0; v < H; ++v) {
    float* rad = radiance.ptr<float>(v);
    const float* dep = depth.ptr<float>(v);
    for (int u = 0; u < W; ++u) {
      if (std::isfinite(dep[u])) continue;
      Eigen::Vector3d d((u - cx) / fx, (v - cy) / fy, 1);
      const double elevation = std::max(0.0, d.normalized().dot(up_cam));
      rad[u] = static_cast<float>(light.sky + 0.1 * elevation);
    }
  }
}

}  // namespace orbis::sim
