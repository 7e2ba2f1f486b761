/** \file MergedMap.h
 * One map of a merged group (CALC-CSLAM's map merging, after ORB-SLAM Atlas's MergeLocal): every
 * agent's keyframes and map points copied into a single map::Map in the group's common frame
 * (after the merge transform and the joint pose graph), then the duplicate points fused across
 * agents: each keyframe's points are projected into the nearby keyframes of the agents before it
 * (cameras within fuse_radius_m, optical axes within fuse_angle_deg) and the other way round, a
 * match merging the two points (tracking::fuse: the one with fewer observations is replaced) or
 * adding an observation. The covisibility graph and spanning tree are rebuilt from the shared
 * points, so keyframes of different agents become covisible ("welded"). The result is saved as a
 * map file that `orbis localize` tracks against and `orbis inspect` describes.
 */
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "orbis/features/OrbExtractor.h"
#include "orbis/map/Atlas.h"
#include "orbis/multiagent/MultiAgentParams.h"

namespace orbis::multiagent {

struct MergedMapPart {
  std::string name;
  const map::Map* map = nullptr;  ///< read after the run (no lock needed)
};

struct MergedMapStats {
  size_t keyframes = 0;
  size_t points_copied = 0;        ///< good points of every part
  size_t points = 0;               ///< good points of the merged map
  size_t fused = 0;                ///< points merged into another agent's point, or observations added across agents
  size_t keyframe_pairs = 0;       ///< keyframe pairs of different agents that were fused
  size_t covisibility_across = 0;  ///< covisibility links between keyframes of different agents
  size_t covisibility_links = 0;   ///< every covisibility link
  nlohmann::json json() const;
};

/** Builds the merged map as a new map of `out` (its id returned through `map_id`); the parts'
 * good keyframes and points get new ids there, part 0's first keyframe first (the root of the
 * spanning tree). */
MergedMapStats buildMergedMap(const std::vector<MergedMapPart>& parts, const map::Camera& camera, const features::OrbExtractor& orb,
                              const MultiAgentParams& params, map::Atlas& out, int& map_id);

}  // namespace orbis::multiagent
