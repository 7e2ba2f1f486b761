/** \file GnssAssist.h
 * GPS-SLAM inside `orbis run`: gnss::GpsSlamAssist decides (priors, alignment, when a monocular
 * map moves into ENU); this glue reads the map for it (keyframe snapshots under the Atlas's read
 * lock), applies its decisions through the Atlas (a whole-map PoseCorrection) and a
 * ConstraintSink (keyframe position priors), and turns its priors into tracking::FramePrior.
 */
#pragma once

#include <nlohmann/json.hpp>

#include <string>

#include "orbis/gnss/GpsSlam.h"
#include "orbis/io/Trajectory.h"
#include "orbis/map/Atlas.h"
#include "orbis/map/Constraints.h"
#include "orbis/tracking/Tracker.h"

namespace orbis::pipeline {

nlohmann::json alignmentJson(const gnss::Alignment& a);

/** The keyframes of a map as GPS assistance reads them. */
gnss::KeyFrames keyframeSamples(const tracking::Map& map);

class GnssAssist {
 public:
  /** `has_receiver`: the log has a GPS receiver (label scan); assistance runs from its first fix. */
  GnssAssist(const gnss::GnssParams& params, bool stereo, bool has_receiver = true) : policy_(params, stereo, has_receiver) {}
  void addFix(const io::GpsFix& fix, const Eigen::Vector3d& antenna_in_vehicle) { policy_.addFix(fix, antenna_in_vehicle); }
  void addImu(const inertial::ImuSample& sample) { policy_.addImu(sample); }
  void setCamera(const Eigen::Isometry3d& T_vehicle_left, const Eigen::Matrix3d& R_rect_left) {
    policy_.setCamera(T_vehicle_left, R_rect_left);
  }
  bool active() const { return policy_.active(); }
  bool hasFixes() const { return policy_.hasFixes(); }
  /** Where keyframe position priors go (local BA's KeyFramePriors; the back-end next). */
  void setConstraintSink(map::ConstraintSink* sink) { constraints_ = sink; }

  /** The prior for a frame at `time_s`, from the last tracked frame of the current map. */
  tracking::FramePrior prior(double time_s) const;
  /** After each tracked frame: re-aligns the map every few keyframes; a monocular map is moved
   * into ENU (scale and orientation) at its first alignment and rescaled when the alignment's
   * scale drifts from 1; keyframe position priors go to the constraint sink. */
  void update(const tracking::TrackResult& r, double time_s, map::Atlas& atlas, int map_id);
  /** Final alignment of a map from all its keyframes. */
  gnss::Alignment alignMap(const tracking::Map& map) const { return policy_.alignment(keyframeSamples(map)); }
  const gnss::GpsSlamAssist& policy() const { return policy_; }
  /** Localisation on a saved map: its alignment assists (gnss::GpsSlamAssist::adoptSaved). */
  void adoptSaved(const gnss::Alignment& a, int map_id) { policy_.adoptSaved(a, map_id); }
  nlohmann::json json() const;

 private:
  void sendPriors(int map_id, const gnss::KeyFrames& keyframes, bool all);
  gnss::GpsSlamAssist policy_;
  map::ConstraintSink* constraints_ = nullptr;
  bool last_valid_ = false;  ///< -v reports changes of the alignment's validity
  int last_valid_map_ = -1;
};

}  // namespace orbis::pipeline
