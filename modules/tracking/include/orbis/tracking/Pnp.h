/** \file Pnp.h
 * Camera pose from 3D-2D correspondences by RANSAC over EPnP minimal sets (OpenCV), seeded so
 * that runs are deterministic; used by relocalisation.
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <vector>

#include "orbis/tracking/Types.h"

namespace orbis::tracking {

struct PnpResult {
  bool ok = false;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  std::vector<int> inliers;  ///< indices into the correspondences
};

/** `world[i]` is seen at pixel `image[i]` by a pinhole camera `cam` (no distortion). */
PnpResult solvePnpRansac(const std::vector<Eigen::Vector3d>& world, const std::vector<cv::Point2f>& image,
                         const Camera& cam, int seed, double max_error_px = 4.0, int iterations = 300);

/** PnP RANSAC on the frame's associations (its keypoints to the map points of frame.map_points).
 * With at least `min_inliers` inliers: sets frame.T_cw, keeps only the inliers' associations and
 * returns true; otherwise leaves the frame as it was. */
bool poseFromAssociations(Frame& frame, const Map& map, const Camera& cam, int seed, int min_inliers, double max_error_px = 4.0,
                          int iterations = 300);

}  // namespace orbis::tracking
