/** \file GnssAssist.h
 * GPS-SLAM inside `orbis run`: the filtered GNSS track of the log, the antenna lever arm in the
 * (rectified) camera frame, the SLAM-to-ENU alignment of each map (re-estimated every few
 * keyframes), the per-frame prior for the tracker, the keyframes' GPS position priors for local
 * bundle adjustment (monocular maps by default: they keep the scale from drifting), and the
 * geo-referenced outputs.
 *
 * Fixes and IMU samples arrive as the log streams; SensorSync holds each frame back until the
 * fixes after it have arrived, so a frame's fix is interpolated between the fixes before and after
 * it. Gyro integration is the inertial module's (GyroIntegrator); map changes go through pose
 * corrections (Atlas::apply) and position priors through a ConstraintSink.
 */
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "orbis/gnss/Alignment.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/inertial/Imu.h"
#include "orbis/io/Trajectory.h"
#include "orbis/map/Constraints.h"
#include "orbis/tracking/Tracker.h"

namespace orbis::pipeline {

nlohmann::json alignmentJson(const gnss::Alignment& a);

class GnssAssist {
 public:
  /** `has_receiver`: the log has a GPS receiver (label scan); assistance runs from its first fix. */
  GnssAssist(const gnss::GnssParams& params, bool stereo, bool has_receiver = true);
  /** Every GPS observation of the receiver's label, in log order. */
  void addFix(const io::GpsFix& fix, const Eigen::Vector3d& antenna_in_vehicle);
  /** Every IMU observation of the IMU's label (its gyro rates feed the prior's attitude). */
  void addImu(const inertial::ImuSample& sample);
  /** The camera's pose on the vehicle and the rectification rotation (X_rect = R X_left). */
  void setCamera(const Eigen::Isometry3d& T_vehicle_left, const Eigen::Matrix3d& R_rect_left);
  /** Enabled and the log has a receiver (per frame; a fix may still be to come). */
  bool active() const { return params_.enabled && has_receiver_; }
  /** Enabled and at least one fix was accepted (the geo-referenced outputs). */
  bool hasFixes() const { return params_.enabled && !track_.empty(); }

  /** The prior for a frame at `time_s`, from the last tracked frame of the current map. */
  tracking::FramePrior prior(double time_s) const;
  /** After each tracked frame: remembers it and re-aligns the map every few keyframes. */
  /** Monocular maps are moved into the ENU frame (scale and orientation) at their first alignment
   * and rescaled when the alignment's scale drifts from 1. */
  void update(const tracking::TrackResult& r, double time_s, map::Atlas& atlas, int map_id);
  /** Where keyframe position priors go (local BA's KeyFramePriors; the back-end next). */
  void setConstraintSink(map::ConstraintSink* sink) { constraints_ = sink; }

  /** Final alignment of a map from all its keyframes. */
  gnss::Alignment alignMap(const tracking::Map& map) const;
  /** Keyframe antenna positions (SLAM) and their fixes (ENU). */
  void pairs(const tracking::Map& map, std::vector<Eigen::Vector3d>& slam, std::vector<Eigen::Vector3d>& enu,
             std::vector<double>* sigmas = nullptr) const;
  /** Writes <dir>/trajectory_geo.csv|kml|geojson and keyframes_geo.csv for the frames of map
   * `map_index` (rectified camera poses `traj`); returns the alignment used. */
  gnss::Alignment writeGeo(const std::string& dir, const io::Trajectory& traj, const io::Trajectory& keyframes,
                           const tracking::Map& map) const;
  nlohmann::json json() const;
  int framesWithPrior() const { return frames_with_prior_; }
  const gnss::GpsTrack& track() const { return track_; }

 private:
  gnss::AlignmentOptions options() const;
  bool bundleAdjustmentPriors() const;
  /** ENU position at `t` averaged over [t - w/2, t + w/2] (prior_smoothing_s); nullopt without a fix at t. */
  std::optional<Eigen::Vector3d> smoothedEnu(double t) const;
  /** Sets the keyframes' GPS position priors from the current alignment (all, or those without one). */
  void setPriors(map::Atlas& atlas, int map_id, bool all);
  map::ConstraintSink* constraints_ = nullptr;
  int keyframes_with_prior_ = 0;
  /** Monocular: moves the map (and the tracker) by the alignment into ENU, or by the scale alone
   * when the path is still straight; true when it moved. */
  bool georeferenceMap(map::Atlas& atlas, int map_id, const gnss::Alignment& a);
  /** A least-squares similarity of all pairs, with the ENU path's principal direction and mean,
   * once the path spans align_min_spread_m: the scale and the line of a path still too straight
   * for gnss::align(). */
  struct LineFit {
    gnss::Alignment fit;
    Eigen::Vector3d direction, mean;
  };
  std::optional<LineFit> lineFit(const tracking::Map& map) const;
  int map_transforms_ = 0;
  bool map_in_enu_ = false;
  gnss::GnssParams params_;
  bool stereo_, has_receiver_;
  bool camera_set_ = false;
  Eigen::Isometry3d T_vehicle_left_ = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d R_rect_left_ = Eigen::Matrix3d::Identity();
  gnss::FixFilter filter_;
  gnss::GpsTrack track_;
  Eigen::Vector3d antenna_vehicle_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d antenna_cam_ = Eigen::Vector3d::Zero();  ///< in the rectified camera frame
  Eigen::Matrix3d R_cam_vehicle_ = Eigen::Matrix3d::Identity();  ///< rectified camera <- vehicle
  inertial::GyroIntegrator gyro_;
  mutable int frames_with_gyro_ = 0;
  gnss::Alignment alignment_;  ///< of the current map
  /** While the path is straight: a least-squares similarity that maps the line (not the rotation
   * about it); priors from it only for motion along the line. */
  gnss::Alignment provisional_;
  Eigen::Vector3d line_direction_enu_ = Eigen::Vector3d::UnitX(), provisional_line_point_ = Eigen::Vector3d::Zero();
  int map_index_ = 0, keyframes_since_align_ = 0;
  struct Tracked {
    double time_s;
    Eigen::Isometry3d T_wc;
  };
  std::vector<Tracked> last_;  ///< last two tracked frames of the current map
  mutable int frames_with_prior_ = 0;
  int alignments_ = 0;
};

}  // namespace orbis::pipeline
