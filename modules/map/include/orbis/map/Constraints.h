/** \file Constraints.h
 * The one way outside knowledge becomes constraints on keyframes: GPS position priors, IMU
 * gravity priors and loop constraints are sent to a ConstraintSink, never written into the map
 * by their producers. Local bundle adjustment's sink (KeyFramePriors) keeps position priors on
 * the keyframes, where local BA reads them; the pose-graph back-end is the next sink, and a new
 * source (appearance-map constraints) is a new struct here and a new method, not a new branch in
 * the tracker. ConstraintHub fans each batch out to every sink.
 */
#pragma once

#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "orbis/core/Sim3.h"

namespace orbis::map {

class Atlas;

/** The point `lever_camera` of keyframe `keyframe`'s camera frame (a GPS antenna) should be at
 * `position` (the map's world frame), with standard deviation `sigma` (world units). */
struct PositionPrior {
  long keyframe = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d lever_camera = Eigen::Vector3d::Zero();
  double sigma = 1.0;
  std::string source = "gnss";
};

/** Gravity measured by the IMU at a keyframe: roll and pitch (not yaw) of its camera, as
 * RTAB-Map's gravity links. `down_camera` is the unit gravity direction in the camera frame. */
struct GravityPrior {
  long keyframe = -1;
  Eigen::Vector3d down_camera = Eigen::Vector3d::UnitY();
  double sigma_rad = 0.05;
};

/** A verified loop: keyframe `to`'s pose relative to keyframe `from` (a Sim3 for monocular maps),
 * with the number of inlier matches that support it. */
struct LoopConstraint {
  long from = -1, to = -1;
  core::Sim3 T_from_to;
  int inliers = 0;
  std::string source = "loop";
};

/** What a sink did with a batch: how many it took (the rest were not for it, or their keyframes
 * no longer exist). */
struct ConstraintResult {
  size_t accepted = 0, ignored = 0;
};

class ConstraintSink {
 public:
  virtual ~ConstraintSink() = default;
  virtual ConstraintResult addPositionPriors(int map, const std::vector<PositionPrior>& priors) = 0;
  /** The position priors of these keyframes no longer hold (their fix is gone). */
  virtual ConstraintResult removePositionPriors(int map, const std::vector<long>& keyframes) = 0;
  virtual ConstraintResult addGravityPriors(int map, const std::vector<GravityPrior>& priors) = 0;
  virtual ConstraintResult addLoops(int map, const std::vector<LoopConstraint>& loops) = 0;
};

/** Local bundle adjustment's sink: position and gravity priors on the keyframes
 * (KeyFrame::prior_*), set under the map's write lock. Loops are not local BA's (ignored: the
 * back-end takes them). */
class KeyFramePriors : public ConstraintSink {
 public:
  explicit KeyFramePriors(Atlas& atlas) : atlas_(atlas) {}
  ConstraintResult addPositionPriors(int map, const std::vector<PositionPrior>& priors) override;
  ConstraintResult removePositionPriors(int map, const std::vector<long>& keyframes) override;
  ConstraintResult addGravityPriors(int map, const std::vector<GravityPrior>& priors) override;
  ConstraintResult addLoops(int, const std::vector<LoopConstraint>& l) override { return {0, l.size()}; }

 private:
  Atlas& atlas_;
};

/** Sends every batch to each of its sinks; a result adds theirs up. */
class ConstraintHub : public ConstraintSink {
 public:
  void add(ConstraintSink* sink) { sinks_.push_back(sink); }
  size_t sinks() const { return sinks_.size(); }
  ConstraintResult addPositionPriors(int map, const std::vector<PositionPrior>& p) override;
  ConstraintResult removePositionPriors(int map, const std::vector<long>& k) override;
  ConstraintResult addGravityPriors(int map, const std::vector<GravityPrior>& p) override;
  ConstraintResult addLoops(int map, const std::vector<LoopConstraint>& l) override;

 private:
  std::vector<ConstraintSink*> sinks_;
};

}  // namespace orbis::map
