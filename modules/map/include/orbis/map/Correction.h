/** \file Correction.h
 * Pose corrections: one batch type for everything that moves keyframes from outside the tracker
 * and local mapper (a loop closure, a pose-graph solution, GPS-SLAM's move of a monocular map
 * into ENU). The Atlas applies a batch in one pass: keyframes, the map points they are the
 * reference of, culled keyframes through their parents; then it bumps the map's generation and
 * posts PosesCorrected. The tracker re-anchors its last frame on its reference keyframe when it
 * sees the correction count change, so the motion model predicts from corrected poses.
 *
 * A batch is computed on the poses of `base_generation`. Each keyframe entry carries the pose it
 * was computed from and the corrected one; the Atlas applies the world change they imply
 * (W = T_new^-1 * scale * T_base) to the keyframe's current pose, so a batch whose base is older
 * than the map (local BA moved a keyframe meanwhile) is re-based, not applied over the newer
 * poses. Whole-map similarities do not depend on poses and apply as they are.
 */
#pragma once

#include <Eigen/Geometry>

#include <cstdint>
#include <map>
#include <string>

#include "orbis/core/Sim3.h"

namespace orbis::map {

struct PoseCorrection {
  enum class Kind { KeyFrames, WholeMap };
  struct Entry {
    Eigen::Isometry3d T_cw_base = Eigen::Isometry3d::Identity();  ///< the pose the correction was computed from
    Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();       ///< the corrected pose
    double scale = 1.0;  ///< camera-frame scale change (Sim3 loop correction of a monocular map); 1 for stereo
  };
  Kind kind = Kind::KeyFrames;
  int map = -1;
  uint64_t base_generation = 0;
  std::map<long, Entry> keyframes;  ///< Kind::KeyFrames
  core::Sim3 similarity;            ///< Kind::WholeMap: x' = s R x + t for every pose and point
  std::string source;               ///< who computed it: "gnss", "loop", "backend", ...

  static PoseCorrection wholeMap(int map, uint64_t base_generation, const core::Sim3& s, std::string source) {
    PoseCorrection c;
    c.kind = Kind::WholeMap;
    c.map = map;
    c.base_generation = base_generation;
    c.similarity = s;
    c.source = std::move(source);
    return c;
  }
  /** The world change of one entry: new world <- old world, as seen by that keyframe. */
  static core::Sim3 worldChange(const Entry& e) {
    return core::Sim3::fromIsometry(e.T_cw.inverse()) * core::Sim3(e.scale, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()) *
           core::Sim3::fromIsometry(e.T_cw_base);
  }
};

/** What applying a batch did. */
struct CorrectionResult {
  bool applied = false;
  bool rebased = false;        ///< the map's generation had moved past base_generation
  std::string reason;          ///< why not applied
  size_t keyframes = 0, points = 0, skipped_keyframes = 0;  ///< skipped: unknown or culled keyframes of the batch
  uint64_t generation = 0;     ///< the map's generation after it
};

}  // namespace orbis::map
