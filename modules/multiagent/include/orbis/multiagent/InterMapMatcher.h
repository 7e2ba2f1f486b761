/** \file InterMapMatcher.h
 * Geometric verification of an inter-map loop candidate: two keyframes of different maps (and
 * possibly different agents and cameras). The cascade of CALC-CSLAM after the holistic
 * prefilter: ORB matching by Hamming distance with Lowe's ratio test and the orientation
 * histogram (the three dominant rotation bins kept), then SE3 RANSAC on the matched keypoints'
 * stereo points (Umeyama on 3-point samples; inliers by their reprojection error in both
 * keyframes), refined on every inlier.
 */
#pragma once

#include <Eigen/Geometry>

#include <string>

#include "orbis/map/Frame.h"
#include "orbis/map/Map.h"
#include "orbis/multiagent/MultiAgentParams.h"

namespace orbis::multiagent {

struct Verification {
  int orb_matches = 0;   ///< after the ratio test and the orientation histogram
  int ransac_inliers = 0;
  bool accepted = false;
  std::string verdict;   ///< "accepted", or why not
  /** Accepted: the candidate camera's frame in the query camera's (x_query = T * x_candidate). */
  Eigen::Isometry3d T_query_candidate = Eigen::Isometry3d::Identity();
  double ms_matching = 0, ms_ransac = 0;
};

/** One keyframe as the verification sees it: its features, stereo depths and camera. */
struct KeyFrameView {
  const map::KeyFrame* keyframe = nullptr;
  map::Camera camera;
};

/** Matches `query` against `candidate`; `scale_factor`: the ORB pyramid's (level sigma^2 =
 * scale_factor^(2 level)). Deterministic for a given `seed`. */
Verification verifyPair(const KeyFrameView& query, const KeyFrameView& candidate, const MultiAgentParams& params, double scale_factor,
                        unsigned seed);

/** Whether two cameras (T_wc, camera to world) can see a point in common: some point within
 * `max_depth_m` of both, inside both fields of view, whose two viewing rays differ by at most
 * `max_view_angle_deg` (ORB-SLAM predicts a map point visible within 60 deg of its viewing
 * direction). The poses may be off by `slack_m` and `slack_deg`: the fields of view widen by
 * slack_deg + atan(slack_m / distance), the range and the angle limit by as much. Sampled: a 7 x 5
 * grid of pixels of each camera at ten depths up to max_depth_m, tested in the other. */
bool viewsCanShare(const Eigen::Isometry3d& T_wc_a, const map::Camera& camera_a, const Eigen::Isometry3d& T_wc_b, const map::Camera& camera_b,
                   double max_depth_m, double max_view_angle_deg, double slack_m, double slack_deg);

}  // namespace orbis::multiagent
