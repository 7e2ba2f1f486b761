/** \file Optimizer.h
 * Pose-only optimisation of a frame against its associated map points (as ORB-SLAM's
 * PoseOptimization: four rounds, Huber kernel, chi-square outlier classification at 95%), and
 * local bundle adjustment of a keyframe's covisible neighbourhood with outer keyframes fixed
 * (and the keyframes' position priors, when set, as robust residuals).
 */
#pragma once

#include <functional>
#include <memory>
#include <set>
#include <vector>

#include "orbis/tracking/Types.h"

namespace orbis::tracking {

/** 1 / sigma^2 of each pyramid level: the information of a keypoint's reprojection error. */
std::vector<double> inverseLevelSigma2(const features::OrbExtractor& orb);

/** Forgets the associations the last pose optimisation classified as outliers. */
void dropOutliers(Frame& frame);

/** Optimises frame.T_cw; marks frame.outlier; returns the number of inliers.
 *
 * `far_disparity_weight`, here and in bundle adjustment: the weight of a far stereo match's
 * right-image residual (a match beyond the close threshold, Frame::close false). 1 is ORB-SLAM2's
 * full stereo observation; 0 makes it a monocular observation (a bearing), as ORB-SLAM2's paper
 * treats far points: at 40+ baselines a pixel of disparity is metres of depth. */
int optimizePose(Frame& frame, const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                 double far_disparity_weight = 1.0);

struct LocalBAStats {
  size_t keyframes = 0, fixed_keyframes = 0, points = 0, observations = 0, outliers_removed = 0, position_priors = 0, gravity_priors = 0;
  bool dropped_stale = false;  ///< not applied: a correction moved the map after build()
  bool disparity_offset_estimated = false;
  double disparity_offset_step_px = 0;  ///< the change of the map's disparity offset this BA made
  double disparity_offset_window_px = 0;  ///< this BA's own estimate
};

/** Estimating the stereo disparity offset in local BA: one parameter, added to every stereo
 * observation's measured disparity, with a Gaussian prior of `sigma_px` around the map's current
 * offset. The map takes the running mean of the BAs' estimates (Map::disparityOffsetEstimates):
 * over the first `averaging` BAs of the map all count alike, then the mean follows the last
 * `averaging` or so (an exponential average); the total stays within +-max_px. */
struct DisparityOffsetEstimate {
  double sigma_px = 0;  ///< 0: not estimated
  int averaging = 200;
  double max_px = 1.0;
};

/** Bundle adjustment of a keyframe and its covisible keyframes and their points; keyframes that
 * see those points but are not covisible stay fixed; outlier observations are removed.
 * In three steps, so that a concurrent mapper holds the map's lock only to build and
 * to apply: build() copies poses, points and observations out of the map; solve() needs no
 * lock; apply() writes back what still exists and removes outlier observations. */
class LocalBAProblem {
 public:
  static LocalBAProblem build(long keyframe, const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                              double far_disparity_weight = 1.0, const DisparityOffsetEstimate& offset = {});
  /** Global bundle adjustment (ORB-SLAM's after a loop): every good keyframe and point, the map's
   * first keyframe fixed; solved with a sparse Schur complement. */
  static LocalBAProblem buildGlobal(const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                                    double far_disparity_weight = 1.0);
  /** `stop` (optional) is asked after every iteration; true ends the solve with the current
   * iterate (ORB-SLAM interrupts local BA when a new keyframe arrives). */
  void solve(int iterations, const std::function<bool()>& stop = {});
  LocalBAStats apply(Map& map, const features::OrbExtractor& orb);
  ~LocalBAProblem();
  LocalBAProblem(LocalBAProblem&&) noexcept;
  LocalBAProblem& operator=(LocalBAProblem&&) noexcept;

 private:
  LocalBAProblem();
  static LocalBAProblem buildOver(const std::set<long>& local, const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                                  bool global, double far_disparity_weight, const DisparityOffsetEstimate& offset = {});
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace orbis::tracking
