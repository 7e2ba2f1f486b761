/** \file SlamSystem.h
 * The SLAM core of a run, wired from the INI: the Atlas (owner of every map), the tracker with
 * its local mapper, GPS assistance, the pose-graph back-end and the constraint sinks. Capabilities
 * to come (the dense mapper, appearance maps) plug in as Atlas subscribers and constraint sinks
 * here, as the back-end does, not inside the tracker. Sequential (`threads` < 2: deterministic, events delivered
 * directly) or real-time (local mapping on its own thread, events through the Atlas's
 * dispatcher).
 */
#pragma once

#include <functional>
#include <memory>

#include "orbis/backend/Backend.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/io/Trajectory.h"
#include "orbis/map/Atlas.h"
#include "orbis/map/Constraints.h"
#include "orbis/pipeline/Run.h"
#include "orbis/pipeline/SensorSync.h"
#include "orbis/tracking/Tracker.h"

namespace orbis::pipeline {

class AppearanceAssist;
class GnssAssist;
class ImuAssist;
class MapFile;

/** One frame's outcome, as the outputs need it. */
struct FrameRecord {
  long index = -1;
  double time_s = 0;
  tracking::TrackResult result;
  size_t features = 0, stereo = 0, close_stereo = 0;
  double ms_extract = 0, ms_stereo = 0, ms_total = 0;
  double ms_dense_maps = 0;  ///< dense stereo of the frame's keyframe (sequential: inside ms_total, not tracking)
  double rss_mb = 0;         ///< the process's resident memory after the frame (soak runs: is it flat?)
};

class SlamSystem {
 public:
  /** `has_gps`: the log has a GPS receiver (from the label scan). `attach(*this)` runs before
   * the tracker opens its first map (so subscribers see its MapStarted): there the back-end,
   * the mapper or a test subscribes to atlas() and adds itself to constraints().
   *
   * Localisation (`localise_on`, `orbis localize`): the Atlas holds the file's maps, the tracker
   * localises on `localisation_map` (tracking::Tracker's localisation mode), GPS assistance uses
   * the map's saved alignment and ENU origin, and there is no back-end and no dense mapping. */
  SlamSystem(const RunConfig& config, const Rectification& rect, const features::OrbExtractor& orb,
             const features::Vocabulary* vocabulary, bool has_gps, int threads,
             const std::function<void(SlamSystem&)>& attach = {}, bool has_imu = false,
             const MapFile* localise_on = nullptr, int localisation_map = -1, int first_map_id = 0);
  ~SlamSystem();
  /** Feeds the frame's GPS and IMU observations to GPS assistance, tracks the frame with its
   * prior and lets GPS assistance re-align the map. */
  FrameRecord process(SyncedFrame&& frame);
  /** Ends local mapping and delivers every event (before reading the maps for outputs). */
  void finish();
  /** [tracking] pose_source other than tracker: each frame's pose from `vehicle_poses` (the
   * vehicle frame in the source's own world, sorted by time; the nearest within `max_dt_s`),
   * before the first frame. `what` names the source in the log. The constructor calls it for
   * pose_source = file; the log session for pose_source = odometry (the log's own). */
  void setPoseSource(io::Trajectory vehicle_poses, double max_dt_s, const std::string& what);

  map::Atlas& atlas() { return atlas_; }
  tracking::Tracker& tracker() { return *tracker_; }
  const tracking::Tracker& tracker() const { return *tracker_; }
  GnssAssist& gnss() { return *assist_; }
  const ImuAssist& imu() const { return *imu_; }
  const Rectification& rectification() const { return rect_; }
  /** Where constraints go: local BA's keyframe priors and the back-end. */
  map::ConstraintHub& constraints() { return hub_; }
  /** The pose-graph back-end (null when [backend] enabled = false). */
  const backend::Backend* backend() const { return backend_.get(); }
  /** The dense map builder (null when [mapping] enabled = false or the camera is monocular). */
  const mapping::MapBuilder* mapBuilder() const { return mapper_.get(); }
  mapping::MapBuilder* mapBuilder() { return mapper_.get(); }
  /** Appearance-map assistance (null without [appearance] map_file). */
  const AppearanceAssist* appearance() const { return appearance_.get(); }
  /** The map file localised on (null in a mapping run). */
  const MapFile* localisationMap() const { return localise_on_; }

 private:
  Rectification rect_;
  map::Atlas atlas_;
  std::unique_ptr<GnssAssist> assist_;
  std::unique_ptr<ImuAssist> imu_;
  std::unique_ptr<tracking::Tracker> tracker_;
  map::KeyFramePriors local_ba_priors_;
  map::ConstraintHub hub_;
  std::unique_ptr<backend::Backend> backend_;
  std::unique_ptr<mapping::MapBuilder> mapper_;
  std::unique_ptr<AppearanceAssist> appearance_;
  bool gps_frame_offered_ = false;
  Eigen::Vector3d antenna_camera_ = Eigen::Vector3d::Zero();
  const MapFile* localise_on_ = nullptr;
  bool threaded_ = false, finished_ = false;
  /** [tracking] pose_source = file: the source's vehicle poses, and the camera on the vehicle. */
  io::Trajectory pose_source_;
  double pose_source_max_dt_s_ = 0;
  /** -v: a line for each map started, loss and relocalisation. */
  void reportTransitions(const FrameRecord& rec);
  int last_map_ = -1;
  tracking::TrackingState last_state_ = tracking::TrackingState::NotInitialized;
};

}  // namespace orbis::pipeline
