/** \file MapPoints.h
 * False map points against a simulated world (the GPS-SLAM paper's "percentage of false map
 * points"): each point of map_points.csv is carried into the simulator's world through its
 * reference keyframe, whose true pose the simulator knows, and is false when it lies farther
 * from every surface of the world than a tolerance that grows with its depth. Going through the
 * reference keyframe measures the point itself, not the drift of the trajectory up to it; the
 * keyframe's scale comes from its neighbours (Sim3 of the nearest 11 keyframes), so that a
 * monocular map's scale drift is not counted as false depth either.
 */
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "orbis/core/Sim3.h"
#include "orbis/io/Trajectory.h"
#include "orbis/sim/World.h"

namespace orbis::eval {

struct MapPointRecord {
  long id = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  size_t observations = 0;
  double reference_time_s = 0;
};

/** Reads map_points.csv as `orbis run` writes it; throws core::InputError naming the line. */
std::vector<MapPointRecord> readMapPoints(const std::string& path);

struct FalsePointOptions {
  double min_tolerance_m = 0.3;    ///< least distance from a surface that makes a point false
  double depth_tolerance = 0.02;   ///< ... or this share of its depth in the reference keyframe
  double max_dt_s = 0.02;          ///< keyframe to ground-truth association
};

struct FalsePointResult {
  size_t points = 0;    ///< evaluated (their reference keyframe has ground truth)
  size_t false_points = 0;
  size_t unmatched = 0; ///< no keyframe / ground truth at their reference time
  double scale = 1.0;   ///< SLAM-to-world scale of the whole map (Sim3 of the keyframes; ~1 for stereo or GPS-scaled maps)
  double median_distance_m = 0;
  double percent() const { return points ? 100.0 * static_cast<double>(false_points) / static_cast<double>(points) : 0.0; }
};

/** `keyframes`: estimated keyframe poses (keyframes_tum.txt, the same world as the points);
 * `gt_camera`: the simulator's true camera poses (<stem>_gt_camera.tum). */
FalsePointResult falseMapPoints(const std::vector<MapPointRecord>& points, const io::Trajectory& keyframes,
                                const io::Trajectory& gt_camera, const sim::World& world,
                                const FalsePointOptions& options = {});

/** A dense map against the simulated world: the distance of each point (a deterministic even
 * subsample of at most `max_points`) to the nearest surface of the world, after `T_world_cloud`
 * (a similarity: e.g. the trajectory alignment composed with the map frame) carries it into
 * the world. */
struct SurfaceDistance {
  size_t points = 0;  ///< evaluated
  double median_m = 0, p90_m = 0, mean_m = 0;
  double within_0_05_percent = 0;  ///< share of points within 5 cm of a surface
};
SurfaceDistance cloudToSurface(const std::vector<Eigen::Vector3f>& cloud, const core::Sim3& T_world_cloud, const sim::World& world,
                               size_t max_points = 20000);

}  // namespace orbis::eval
