/** \file Matcher.h
 * Descriptor matching between frames, keyframes and map points (ORB-SLAM's ORBmatcher):
 * projection searches in a window that grows with the predicted pyramid level, with a ratio
 * test; bag-of-words matching against a keyframe (only descriptors under the same vocabulary
 * node are compared) for the reference-keyframe and relocalisation paths, with a brute-force
 * fallback when no vocabulary is loaded; epipolar-constrained matching between keyframes for
 * triangulation, and fusion of duplicated map points.
 */
#pragma once

#include <vector>

#include "orbis/tracking/Types.h"

namespace orbis::tracking {

constexpr int kThHigh = 100, kThLow = 50;

/** Projects the map points of `last` (with its pose) into `current` (with its predicted pose)
 * and associates them; returns the number of new associations. */
int searchByProjection(Frame& current, const Frame& last, const Map& map, const Camera& cam,
                       const features::OrbExtractor& orb, double radius_px);

/** Projects `points` into `frame` (not yet associated there); ratio test when two candidates
 * share a level. Updates `visible` counters when `count_visible`. Returns new associations. */
int searchByProjection(Frame& frame, const std::vector<long>& points, Map& map, const Camera& cam,
                       const features::OrbExtractor& orb, double radius_factor, bool count_visible);

/** Matches from the keyframe's map points to the frame's keypoints under the same vocabulary node
 * (both feature vectors must be computed; ratio test, distance <= kThLow, rotation check); fills
 * frame.map_points; returns the count. */
int searchByBoW(Frame& frame, const KeyFrame& keyframe, const Map& map, double ratio = 0.7);

/** Keypoint pairs (index in kf1, index in kf2) with no map point in either keyframe, under the
 * same vocabulary node, with distance <= kThLow and within `epipolar_chi2` sigma^2 of
 * the epipolar line given by the fundamental matrix F12 (x1^T F12 x2 = 0). */
std::vector<std::pair<int, int>> searchForTriangulation(const KeyFrame& kf1, const KeyFrame& kf2, const Eigen::Matrix3d& F12,
                                                        const features::OrbExtractor& orb, const Camera& cam);

/** Projects `points` into keyframe `target` and merges duplicates: where the matching keypoint
 * already has a point, the one with fewer observations is replaced; otherwise an observation is
 * added. Returns the number of fused points. */
int fuse(long target, const std::vector<long>& points, Map& map, const Camera& cam,
         const features::OrbExtractor& orb, const std::vector<double>& inv_sigma2, double radius_px = 3.0);

/** Mutual best matches between `points` and the frame's keypoints over the whole image (no pose,
 * no vocabulary): distance <= `max_distance`, best < `ratio` x second best both ways. For a
 * frame that no prediction reaches, with PnP RANSAC after it (wide baselines, self-similar
 * terrain where bag-of-words nodes and a strict ratio leave too few). Fills frame.map_points. */
int searchMutualBest(Frame& frame, const std::vector<long>& points, const Map& map, double ratio = 0.9,
                     int max_distance = kThHigh);

/** Brute-force descriptor matches from the keyframe's map points to the frame's keypoints
 * (ratio 0.7, distance <= kThLow); fills frame.map_points; returns the count. */
int searchKeyFrame(Frame& frame, const KeyFrame& keyframe, const Map& map, double ratio = 0.7);

}  // namespace orbis::tracking
