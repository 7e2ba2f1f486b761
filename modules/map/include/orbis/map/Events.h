/** \file Events.h
 * What the Atlas tells its subscribers (back-end, mapper, appearance maps, outputs) about the
 * maps it owns. Events are posted while the map is locked and delivered after the lock is
 * released: a subscriber may read the map (Atlas::read) or apply a correction from inside its
 * callback. A new keyframe is announced once local mapping has handled it (its pose refined by its
 * first local bundle adjustment), with the images and sensor data of its frame; later changes of
 * its pose come as KeyFramesRefined (local BA) or PosesCorrected (a correction batch).
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "orbis/map/Frame.h"

namespace orbis::map {

enum class EventKind {
  MapStarted,        ///< `map` was created (tracking starts a new map after a long loss)
  MapMerged,         ///< `map` was merged into `into_map` (multi-agent / map merging; no producer yet)
  KeyFrameInserted,  ///< a keyframe after local mapping: pose, images, sensor data
  KeyFramesRefined,  ///< local bundle adjustment moved these keyframes
  KeyFrameCulled,    ///< the local mapper culled a redundant keyframe (its pose follows its parent)
  PosesCorrected,    ///< a correction batch (loop, GPS, whole-map similarity) moved these keyframes
};
std::string toString(EventKind kind);

/** One keyframe's identity and pose in an event. */
struct KeyFramePose {
  long id = -1;
  long frame_id = -1;
  double time_s = 0;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
};

struct Event {
  EventKind kind = EventKind::MapStarted;
  uint64_t sequence = 0;    ///< order of posting, over all maps of the Atlas
  int map = -1;
  int into_map = -1;        ///< MapMerged
  uint64_t generation = 0;  ///< Map::generation() when posted
  /** KeyFrameInserted / KeyFrameCulled: the one keyframe; KeyFramesRefined / PosesCorrected:
   * every keyframe that moved, with its new pose. */
  std::vector<KeyFramePose> keyframes;
  /** KeyFrameInserted: the keyframe's (rectified) images (right empty for a monocular camera)
   * and the GPS/IMU data of its frame. The images share their pixels with the frame's. */
  cv::Mat left, right;
  FrameSensors sensors;
  long parent = -1;           ///< KeyFrameInserted: spanning-tree parent; KeyFrameCulled: the new one
  std::vector<long> covisible;  ///< KeyFrameInserted: covisible keyframes, strongest first
  int map_points = 0;         ///< KeyFrameInserted: good map points it observes
  double disparity_offset_px = 0;  ///< KeyFrameInserted: the map's stereo disparity offset (Map::disparityOffset)
  std::string source;         ///< PosesCorrected: who asked ("gnss", "loop", ...)
};

}  // namespace orbis::map
