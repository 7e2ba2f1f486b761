/** \file Matcher.h
 * Descriptor matching between frames, keyframes and map points (ORB-SLAM's ORBmatcher):
 * projection searches in a window that grows with the predicted pyramid level, with a ratio
 * test; brute-force matching against a keyframe for the reference-keyframe and relocalisation
 * paths (ORB-SLAM uses a BoW vocabulary there; Orbis does not have one yet, see the note in
 * Tracker.h).
 */
#pragma once

#include <vector>

#include "orbis/tracking/Frame.h"
#include "orbis/tracking/Map.h"

namespace orbis::tracking {

constexpr int kThHigh = 100, kThLow = 50;

/** Projects the map points of `last` (with its pose) into `current` (with its predicted pose)
 * and associates them; returns the number of new associations. */
int searchByProjection(Frame& current, const Frame& last, const Map& map, const StereoCamera& cam,
                       const features::OrbExtractor& orb, double radius_px);

/** Projects `points` into `frame` (not yet associated there); ratio test when two candidates
 * share a level. Updates `visible` counters when `count_visible`. Returns new associations. */
int searchByProjection(Frame& frame, const std::vector<long>& points, Map& map, const StereoCamera& cam,
                       const features::OrbExtractor& orb, double radius_factor, bool count_visible);

/** Brute-force descriptor matches from the keyframe's map points to the frame's keypoints
 * (ratio 0.7, distance <= kThLow); fills frame.map_points; returns the count. */
int searchKeyFrame(Frame& frame, const KeyFrame& keyframe, const Map& map, double ratio = 0.7);

}  // namespace orbis::tracking
