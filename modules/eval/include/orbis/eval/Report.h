/** \file Report.h
 * One evaluation of an estimate against ground truth, as `orbis eval` prints it: text table,
 * JSON for scripts and an optional PNG plot of the aligned trajectories.
 */
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>

#include "orbis/eval/Metrics.h"

namespace orbis::eval {

struct EvalReport {
  size_t gt_poses = 0, est_poses = 0;
  std::string align;
  ApeResult ape;
  RpeResult rpe_frames;
  std::optional<RpeResult> rpe_distance;  ///< when the path is longer than the delta
  std::optional<KittiResult> kitti;       ///< when the path is at least 100 m
  double path_length_m = 0;
  double end_point_drift_percent = 0;  ///< last aligned position error / path length
  /** Drift from the start pose, without alignment: the first estimated pose put on the first
   * true one (rigidly), then the last position's error, in metres and over the path length. */
  double start_pose_end_error_m = 0, start_pose_drift_percent = 0;
};

EvalReport evaluate(const io::Trajectory& gt, const io::Trajectory& est, const EvalParams& params);
nlohmann::json toJson(const EvalReport& report);
std::string toText(const EvalReport& report);
void plotReport(const EvalReport& report, const std::string& png_path);

}  // namespace orbis::eval
