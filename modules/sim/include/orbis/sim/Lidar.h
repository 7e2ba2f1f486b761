/** \file Lidar.h
 * A spinning multi-beam LiDAR ray-cast against the world: four 90-degree depth renders around the
 * sensor give the range along every beam (range = depth / cos of the beam to the optical axis).
 */
#pragma once

#include <Eigen/Geometry>

#include <memory>
#include <vector>

#include "orbis/sim/Random.h"
#include "orbis/sim/Renderer.h"
#include "orbis/sim/SimParams.h"

namespace orbis::sim {

class LidarModel {
 public:
  LidarModel(const World& world, const SimLidarParams& p);
  /** Points in the sensor frame (x forward, y left, z up) for a sensor at T_world_sensor. */
  std::vector<Eigen::Vector3f> scan(const Eigen::Isometry3d& T_world_sensor, Random& rng) const;
  /** Sensor on the vehicle: T_body_sensor. */
  Eigen::Isometry3d mount() const;

 private:
  SimLidarParams p_;
  CameraModel face_;
  std::unique_ptr<Renderer> renderer_;
};

}  // namespace orbis::sim
