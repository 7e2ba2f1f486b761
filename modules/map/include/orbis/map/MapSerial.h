/** \file MapSerial.h
 * One Map to and from bytes, for the .orbismap map file (pipeline/MapFile.h): every keyframe
 * (pose, ORB keypoints and descriptors, stereo matches, map-point associations, bag of words and
 * feature vector, keypoint grid, covisibility, spanning-tree parent, culled state, position and
 * gravity priors), every map point (position, descriptor, observations, normal, scale range,
 * counters), the keyframe database's inverted file, the id counters and the generation. Images
 * and per-frame sensor data are not stored. Reading checks every cross-reference (a map point's
 * keyframes, a keyframe's points, parents, covisible keyframes, database entries) and throws
 * core::InputError naming the keyframe or point and the byte offset when one does not hold.
 */
#pragma once

#include <string>

#include "orbis/core/Binary.h"
#include "orbis/map/Map.h"

namespace orbis::map {

struct MapSerial {
  static void write(core::BinaryWriter& w, const Map& m);
  /** Fills `m`, which must be empty and carry the saved map's id (Atlas::createMap on an Atlas
   * whose first map id is the saved one's). */
  static void read(core::BinaryReader& r, Map& m);
  /** "" when the two maps hold the same keyframes, points (poses, positions, descriptors,
   * observations), bags of words, covisibility, spanning tree and database; else the first
   * difference found, in words. */
  static std::string difference(const Map& a, const Map& b);
};

}  // namespace orbis::map
