/** \file StereoMatcher.h
 * Stereo matching of ORB keypoints on rectified pairs, as ORB-SLAM2 does it: candidates on the
 * same rows (a band that grows with the keypoint's octave), best descriptor distance, then SAD
 * block matching on the keypoint's pyramid level with a parabola fit for sub-pixel disparity, and
 * rejection of matches whose SAD exceeds 1.5 x 1.4 x the median. Points closer than
 * `close_depth_baselines` baselines are "close" (reliable depth) for the tracker.
 */
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "orbis/core/Params.h"
#include "orbis/features/OrbExtractor.h"

namespace orbis::features {

struct StereoParams : core::ParamsBase<StereoParams> {
  int max_descriptor_distance = 100;  ///< ORB-SLAM2 TH_HIGH
  int sad_window_px = 5;              ///< half-size of the SAD window (11x11)
  int sad_search_px = 5;              ///< SAD search range around the descriptor match
  double close_depth_baselines = 40;  ///< ORB-SLAM2 ThDepth (KITTI 35-40, EuRoC 35)
  double min_depth_m = 0.1;
  /** Added to every measured disparity, in pixels: a rectification residual (the right image's
   * principal point off its calibrated value), known beforehand; local BA can estimate the rest
   * ([local_mapping] estimate_disparity_offset). */
  double disparity_offset_px = 0;
  std::string section() const override { return "stereo"; }
  std::string description() const override { return "Stereo matching of ORB keypoints (rectified pairs)"; }
  void describe(core::ParamTable& t) override;
};

struct StereoMatch {
  int left = -1, right = -1;  ///< keypoint indices
  double disparity_px = 0;    ///< sub-pixel, > 0
  double depth_m = 0;
  double u_right = 0;         ///< sub-pixel right x coordinate
  bool close = false;
};

class StereoMatcher {
 public:
  StereoMatcher(const StereoParams& params, const OrbExtractor& extractor);
  /** `fx_px` and `baseline_m` of the rectified pair; pyramids from OrbExtractor::pyramid(). */
  std::vector<StereoMatch> match(const OrbFeatures& left, const OrbFeatures& right,
                                 const std::vector<cv::Mat>& left_pyramid, const std::vector<cv::Mat>& right_pyramid,
                                 double fx_px, double baseline_m) const;
  const StereoParams& params() const { return params_; }

 private:
  StereoParams params_;
  const OrbExtractor& extractor_;
};

}  // namespace orbis::features
