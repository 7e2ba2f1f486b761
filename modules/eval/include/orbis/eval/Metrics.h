/** \file Metrics.h
 * Trajectory evaluation as evo computes it: time association with a tolerance, Umeyama
 * alignment (SE(3), Sim(3) or none), APE and RPE statistics, and the KITTI odometry benchmark's
 * relative errors over 100..800 m sub-sequences.
 */
#pragma once

#include "orbis/core/Sim3.h"

#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/io/Trajectory.h"

namespace orbis::eval {

struct EvalParams : core::ParamsBase<EvalParams> {
  double max_time_difference_s = 0.01;
  std::string align = "se3";
  int rpe_delta_frames = 1;
  double rpe_delta_m = 10.0;
  double kitti_step_frames = 10;
  std::string section() const override { return "eval"; }
  std::string description() const override { return "Trajectory evaluation (orbis eval)"; }
  void describe(core::ParamTable& t) override;
};

/** Matched (gt index, est index) pairs. */
using Matches = std::vector<std::pair<size_t, size_t>>;

/** For each estimated pose, the ground-truth pose nearest in time within `max_dt` (each ground
 * truth pose used once; ties go to the earlier one). Both inputs must be sorted by time. */
Matches associate(const io::Trajectory& gt, const io::Trajectory& est, double max_dt);

/** The alignment of a trajectory: the project's one similarity type. */
using Similarity = core::Sim3;

/** Least-squares similarity dst ~ s R src + t (Umeyama 1991): core::umeyama, the one the SLAM-to-
 * ENU alignment uses too. Needs >= 3 non-collinear points for a unique rotation; throws
 * core::Error with fewer than 2 points. */
using core::umeyama;

struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, sse = 0;
};
/** Statistics as numpy computes them (population std, median of the middle two). */
ErrorStats computeStats(std::vector<double> values);

struct ApeResult {
  ErrorStats translation_m;
  ErrorStats rotation_deg;
  Similarity alignment;
  size_t matched = 0;
  std::vector<double> times_s;          ///< matched estimate times
  std::vector<size_t> part;             ///< computeJointApe: the trajectory each matched pose belongs to
  std::vector<double> errors_m;         ///< per matched pose
  std::vector<Eigen::Vector3d> gt_xyz, est_xyz_aligned;
  /** The ground-truth positions are nearly on a line (their second principal standard deviation
   * under 2 % of the first): a position alignment leaves the rotation about that line free, so
   * it was taken from the orientations instead (the mean residual rotation's twist about the
   * line), and `warning` says so. */
  bool degenerate = false;
  double extent_m = 0, lateral_m = 0;  ///< first and second principal standard deviations of the ground truth
  std::string warning;
};

/** `align`: "se3", "sim3" or "none". */
ApeResult computeApe(const io::Trajectory& gt, const io::Trajectory& est, const Matches& matches,
                     const std::string& align);

/** One alignment for several trajectories of one world (a multi-agent run: every agent in the
 * merged frame): each estimate is associated with its own ground truth, then all matched pairs
 * are aligned together, so an agent placed wrongly in the merged frame shows as error. The
 * result's times are each agent's time plus k x 1e7 s; `part` says which trajectory each
 * matched pose is from. */
ApeResult computeJointApe(const std::vector<io::Trajectory>& gts, const std::vector<io::Trajectory>& ests, double max_dt,
                          const std::string& align);

struct RpeResult {
  ErrorStats translation_m;
  ErrorStats rotation_deg;
  size_t pairs = 0;
  std::string delta;  ///< e.g. "1 frames" or "10 m"
};

/** RPE between matched poses i and j = i + delta_frames (in matched-pose index). */
RpeResult computeRpeFrames(const io::Trajectory& gt, const io::Trajectory& est,
                           const Matches& matches, int delta_frames);
/** RPE between matched poses i and the first j whose ground-truth path length from i reaches
 * delta_m. */
RpeResult computeRpeDistance(const io::Trajectory& gt, const io::Trajectory& est,
                             const Matches& matches, double delta_m);

struct KittiResult {
  size_t segments = 0;
  double translation_percent = 0;    ///< mean t_err / length * 100
  double rotation_deg_per_100m = 0;  ///< mean r_err / length, in deg per 100 m
  std::vector<std::pair<double, double>> per_length;  ///< (length, translation_percent)
};
/** KITTI devkit evaluation over lengths 100..800 m, first frames every `step` matched poses. */
KittiResult computeKitti(const io::Trajectory& gt, const io::Trajectory& est,
                         const Matches& matches, int step);

/** Ground-truth path length over matched poses. */
double pathLength(const io::Trajectory& gt, const Matches& matches);

}  // namespace orbis::eval
