/** \file G2o.h
 * The pose graph as a g2o file (VERTEX_SE3:QUAT / EDGE_SE3:QUAT, the format MRPT's `graph-slam
 * --3d` and g2o read): vertices are camera-to-world poses, numbered 0..N-1 in keyframe id order
 * (g2o ids are ints; the keyframe ids of the numbering are returned); an edge's information
 * matrix is the inverse of its covariance in g2o's (translation, quaternion vector) order.
 * Sim(3) edges are written with their rotation and translation (g2o's SE3 has no scale).
 */
#pragma once

#include <string>
#include <vector>

#include "orbis/backend/PoseGraph.h"

namespace orbis::backend {

/** Writes `graph` to `path` (core::Error when it cannot); returns the keyframe id of each vertex
 * number. */
std::vector<long> writeG2o(const PoseGraph& graph, const std::string& path);

}  // namespace orbis::backend
