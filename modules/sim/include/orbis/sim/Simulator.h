/** \file Simulator.h
 * `orbis simulate`: builds the world and route of a scenario from the INI and streams a rawlog
 * (camera frames as external PNGs, IMU, GNSS) in time order, plus exact ground truth: TUM for
 * camera and body, the true GNSS antenna track, the geo-origin and the true occupancy grid.
 */
#pragma once

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "orbis/sim/Random.h"
#include "orbis/sim/Renderer.h"
#include "orbis/sim/Route.h"
#include "orbis/sim/SimParams.h"
#include "orbis/sim/World.h"

namespace orbis::sim {

World buildWorld(const SimConfig& c);
Route buildRoute(const SimConfig& c);
/** Left (or mono) camera on the vehicle: T_body_camera. */
Eigen::Isometry3d cameraMount(const SimCameraParams& p);
CameraModel cameraModel(const SimCameraParams& p);
Lighting lighting(const SimPhotometryParams& p);

struct SimResult {
  std::string rawlog;
  size_t frames = 0, imu_samples = 0, gps_fixes = 0, lidar_scans = 0, odometry_samples = 0;
  double duration_s = 0, route_length_m = 0;
  std::vector<std::string> files;  ///< every file written besides the rawlog and its images
  bool interrupted = false;        ///< `stop` ended it early: a shorter log, complete up to duration_s
};

/** Writes `out_rawlog` and its companions (`<stem>_gt_camera.tum`, `<stem>_gt_body.tum`,
 * `<stem>_gps_truth.csv`, `<stem>_origin.txt`, `<stem>_grid.pgm/.yaml`). `progress` gets the
 * fraction done. When `stop` (may be null) turns true, the log ends there: every file is
 * still written and consistent (the ground truth covers the frames written). */
SimResult simulate(const SimConfig& config, const std::string& out_rawlog,
                   const std::function<void(double)>& progress = {}, const std::atomic<bool>* stop = nullptr);

/** Turns a radiance render into an 8-bit image: exposure gain, contrast, Gaussian noise. */
cv::Mat exposeImage(const cv::Mat& radiance, double gain, double contrast, double noise_sigma_dn, Random& rng);

}  // namespace orbis::sim
