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

#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "orbis/pipeline/FrameSource.h"
#include "orbis/pipeline/Run.h"
#include "orbis/pipeline/Localization.h"
#include "orbis/pipeline/SlamSystem.h"

namespace orbis::pipeline {

struct OutputContext {
  std::string rawlog, out_dir;
  bool monocular = false;
  std::string camera_label, gps_label, imu_label;
  std::string right_label;  ///< a stereo pair of two cameras: the right one's label (camera_label is the left's)
  std::string vocabulary;   ///< the vocabulary file used ("" = none)
  std::string lidar_label;  ///< LiDAR scans of this label feed the dense maps ("" = none)
  std::optional<Eigen::Isometry3d> lidar_pose;  ///< [sensors] lidar_pose override of the scans' sensor pose
  gnss::GnssParams gnss;
  LocalizationParams localization;  ///< localisation runs: the success-rate segments
  double wall_s = 0;
  int threads = 0;
  bool interrupted = false;
  std::string error;  ///< the input error that ended the run early ("" when none)
  SkippedFrames skipped;  ///< frames the source left out (missing image files, time stamps out of order)
};

/** A tracked frame's final pose T_wc (rectified camera): its pose relative to its reference
 * keyframe, rescaled by the map's corrections since, on that keyframe's final pose; nullopt for
 * a frame without a pose or whose reference keyframe (or map) is gone. */
std::optional<Eigen::Isometry3d> finalFramePose(const map::Atlas& atlas, const FrameRecord& record);

struct InterpolatedPose {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  size_t lo = 0, hi = 0;  ///< the samples it lies between (equal: one sample's own time)
};
/** The pose at `t` from time-sorted `samples`: a sample's own at its time, else slerp and linear
 * between the two around `t` when they are at most `max_gap_s` apart; nullopt outside them. */
std::optional<InterpolatedPose> interpolatePose(const std::vector<std::pair<double, Eigen::Isometry3d>>& samples, double t, double max_gap_s);

/** Calls `f(time_s, T_vehicle_sensor, points_sensor)` for every LiDAR scan of `label` in the log
 * (CObservationPointCloud or CObservation3DRangeScan with points), in log order; the sensor pose
 * is `pose_override` when given, else the observation's own. A log that ends in a corrupt record
 * gives the scans before it (a warning names the log). Nothing for an empty label. */
void forEachLidarScan(const std::string& rawlog, const std::string& label, const std::optional<Eigen::Isometry3d>& pose_override,
                      const std::function<void(double, const Eigen::Isometry3d&, const std::vector<Eigen::Vector3f>&)>& f);

/** Every file a run or a localisation writes into its folder (besides config_effective.ini),
 * "map/..." for those of its dense-map folder. */
const std::vector<std::string>& runOutputNames();

/** Removes the outputs of an earlier run from `out_dir` (runOutputNames(): a second run into one
 * folder must not leave the first one's geo files beside its own). Returns the names removed. */
std::vector<std::string> removeEarlierOutputs(const std::string& out_dir);

/** summary.json for a run that has not (yet) written its outputs: status "running" (as the run
 * starts) or "failed" (an error before any output), with the error. */
void writeStatusSummary(const std::string& out_dir, const std::string& status, const std::string& rawlog,
                        const std::string& error = {});

/** frames.csv's header line and one frame's row. */
std::string frameCsvHeader();
std::string frameCsvRow(const FrameRecord& r);

/** Outputs written as the run goes, so that a run killed without a chance to finish (SIGKILL, out
 * of memory, a power cut) keeps every frame processed before: frames.csv gets one flushed row
 * per frame and trajectory_tum.txt each tracked frame's pose as it was tracked (before the later
 * corrections of local BA, loops and GPS). writeOutputs replaces both at the end. */
class LiveOutputs {
 public:
  explicit LiveOutputs(const std::string& out_dir);
  /** `T_rect_left`: the rectified to the original left camera (Rectification::R_rect_left). */
  void add(const FrameRecord& r, const Eigen::Isometry3d& T_rect_left);
  /** Closes both files (before writeOutputs rewrites them). */
  void close();

 private:
  std::ofstream frames_, trajectory_;
};

/** Writes every output into ctx.out_dir; `system` is null when no frame was read. The maps are
 * read after SlamSystem::finish(). */
RunSummary writeOutputs(const OutputContext& ctx, const std::vector<FrameRecord>& records, SlamSystem* system);

}  // namespace orbis::pipeline
