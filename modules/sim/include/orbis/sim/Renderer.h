/** \file Renderer.h
 * Perspective rendering of the textured world with a z-buffer: every pixel intersects its
 * viewing ray with the planes of the quads that cover it, so geometry is exact (no triangle
 * rasterisation error) and depth is the true z along the optical axis. Textures are sampled from
 * the mip level that matches the pixel footprint. Lens distortion (radial-tangential) is applied
 * by resampling an ideal render through the distortion model.
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "orbis/sim/World.h"

namespace orbis::sim {

struct CameraModel {
  int width = 640, height = 480;
  double fx = 500, fy = 500, cx = 319.5, cy = 239.5;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;  ///< plumb-bob distortion of the output image
  bool distorted() const { return k1 != 0 || k2 != 0 || p1 != 0 || p2 != 0; }
  /** Pixel of a point in camera coordinates (z forward), with distortion. */
  Eigen::Vector2d project(const Eigen::Vector3d& p) const;
};

struct Lighting {
  Eigen::Vector3d sun_direction = Eigen::Vector3d(0.4, 0.3, 0.866).normalized();  ///< towards the sun
  double ambient = 0.45;
  double sky = 0.85;  ///< sky radiance at the horizon
};

struct RenderResult {
  cv::Mat radiance;  ///< CV_32F, scene radiance before exposure and noise
  cv::Mat depth;     ///< CV_32F, z in the camera frame [m]; +inf where the ray hits no surface
  cv::Mat surface;   ///< CV_32S, index of the quad seen at each pixel; -1 for the sky
};

class Renderer {
 public:
  Renderer(const World& world, const CameraModel& camera, double near_m = 0.1);
  /** Renders the world seen by a camera at `T_world_camera` (camera: x right, y down, z fwd). */
  void render(const Eigen::Isometry3d& T_world_camera, const Lighting& light, RenderResult& out) const;
  const CameraModel& camera() const { return camera_; }
  const World& world() const { return world_; }

 private:
  void renderIdeal(const Eigen::Isometry3d& T_world_camera, const Lighting& light, int width, int height,
                   double cx, double cy, cv::Mat& radiance, cv::Mat& depth, cv::Mat& surface) const;
  const World& world_;
  CameraModel camera_;
  double near_;
  // Distortion: the ideal (pinhole) canvas and the map from output pixels into it.
  int ideal_width_ = 0, ideal_height_ = 0;
  double ideal_cx_ = 0, ideal_cy_ = 0;
  cv::Mat map_x_, map_y_;
};

}  // namespace orbis::sim
