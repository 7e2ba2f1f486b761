/** \file Outputs.h
 * The last stage of a run: every file a run writes, from the frame records and the final maps.
 * trajectory_tum.txt / trajectory_kitti.txt (each frame relative to its reference keyframe's final
 * pose, in the original left camera frame), keyframes_tum.txt, frames.csv, map_points.csv, the
 * geo-referenced files with GPS (trajectory_geo.csv, keyframes_geo.csv, trajectory.kml,
 * trajectory.geojson) and summary.json (counts, the GPS-SLAM paper's metrics, timings).
 */
#pragma once

#include <Eigen/Geometry>
#include <optional>

#include <string>
#include <vector>

#include "orbis/pipeline/Run.h"
#include "orbis/pipeline/Localization.h"
#include "orbis/pipeline/SlamSystem.h"

namespace orbis::pipeline {

struct OutputContext {
  std::string rawlog, out_dir;
  bool monocular = false;
  std::string camera_label, gps_label, imu_label;
  std::string lidar_label;  ///< LiDAR scans of this label feed the dense maps ("" = none)
  std::optional<Eigen::Isometry3d> lidar_pose;  ///< [sensors] lidar_pose override of the scans' sensor pose
  gnss::GnssParams gnss;
  LocalizationParams localization;  ///< localisation runs: the success-rate segments
  double wall_s = 0;
  int threads = 0;
  bool interrupted = false;
  std::string error;  ///< the input error that ended the run early ("" when none)
};

/** Writes every output into ctx.out_dir; `system` is null when no frame was read. The maps are
 * read after SlamSystem::finish(). */
RunSummary writeOutputs(const OutputContext& ctx, const std::vector<FrameRecord>& records, SlamSystem* system);

}  // namespace orbis::pipeline
