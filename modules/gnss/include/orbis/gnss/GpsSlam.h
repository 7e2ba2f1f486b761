/** \file GpsSlam.h
 * GPS-SLAM's policy (Kiss-Illes et al., Sensors 2019), with no map in sight: the filtered GNSS
 * track, the antenna lever arm in the (rectified) camera frame, the SLAM-to-ENU alignment of the
 * current map and its schedule (every few keyframes), the prior of each frame (a predicted pose
 * from the GPS displacement and the gyro, a position and radius for relocalisation, the metric
 * position for a monocular map's first baseline), the keyframes' GPS position priors, and the
 * decision to move a monocular map into ENU. It reads keyframes as snapshots and returns what the
 * map should do (a whole-map similarity, priors); the caller applies that through the Atlas's
 * corrections and a constraint sink (pipeline::GnssAssist).
 *
 * Fixes and IMU samples arrive as the log streams; a frame's fix is interpolated between the fixes
 * before and after it, which the caller's synchroniser makes sure have arrived.
 */
#pragma once

#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <vector>

#include "orbis/core/Sim3.h"
#include "orbis/gnss/Alignment.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/inertial/Imu.h"

namespace orbis::gnss {

/** A keyframe as the policy needs it (taken from the map under its read lock). */
struct KeyFrameSample {
  long id = -1;
  double time_s = 0;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  bool bad = false;
  bool has_position_prior = false;
};
using KeyFrames = std::vector<KeyFrameSample>;  ///< in the map's keyframe order

/** The prior of one frame (tracking::FramePrior has the same meaning, field by field). */
struct PosePrior {
  std::optional<Eigen::Isometry3d> T_cw;
  std::optional<Eigen::Vector3d> centre;
  double radius_m = 0;
  std::optional<Eigen::Vector3d> position_m;
  double position_sigma_m = 0;
};

/** A keyframe's GPS position prior in the map's world frame (map::PositionPrior). */
struct KeyFramePrior {
  long keyframe = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero(), lever_camera = Eigen::Vector3d::Zero();
  double sigma = 1.0;
};

/** What tracking did with a frame. */
struct FrameOutcome {
  bool has_pose = false, keyframe = false;
  int map_index = 0;
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
};

class GpsSlamAssist {
 public:
  /** `has_receiver`: the log has a GPS receiver (label scan); assistance runs from its first fix. */
  GpsSlamAssist(const GnssParams& params, bool stereo, bool has_receiver = true);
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
  PosePrior prior(double time_s) const;

  /** After each tracked frame: what the caller does next. Realign: alignment() on the current
   * keyframes, georeference() (and, when it moves the map, alignment() again on the moved
   * keyframes), adopt(), then keyframePriors(all) when bundleAdjustmentPriors() and the
   * alignment is valid. NewKeyFramePriors: keyframePriors(only the new ones). */
  enum class Step { Nothing, Realign, NewKeyFramePriors };
  Step frame(const FrameOutcome& outcome, double time_s);
  /** SLAM-to-ENU alignment of these keyframes (RANSAC + Umeyama, with the degeneracy checks). */
  Alignment alignment(const KeyFrames& keyframes) const;
  /** Monocular maps: the similarity that moves the map into ENU (or rescales it while the path is
   * straight); nullopt when the map stays. The tracked frames kept here move with it. */
  std::optional<core::Sim3> georeference(const Alignment& a, const KeyFrames& keyframes);
  /** Takes the alignment for the next frames' priors (or the provisional along-line fit). */
  void adopt(const Alignment& a, const KeyFrames& keyframes);
  /** Localisation on a saved map: its alignment (in the ENU frame of the map's origin, which the
   * fix filter must share: [gnss] origin) is the current one, and before the first tracked
   * frame a frame's prior is the position of its fix alone (relocalisation candidates near it). */
  void adoptSaved(const Alignment& a, int map_index);
  /** Position priors for the keyframes (all, or the newest until one that has its prior), from
   * the current alignment; `without_fix` gets those whose prior no longer holds. */
  std::vector<KeyFramePrior> keyframePriors(const KeyFrames& keyframes, bool all, std::vector<long>& without_fix);
  bool bundleAdjustmentPriors() const;

  const GpsTrack& track() const { return track_; }
  const FixFilter& filter() const { return filter_; }
  const GnssParams& params() const { return params_; }
  const Eigen::Vector3d& antennaInCamera() const { return antenna_cam_; }
  int currentMap() const { return map_index_; }
  struct Stats {
    int frames_with_prior = 0, frames_with_gyro_attitude = 0, alignments = 0, keyframes_with_prior = 0, map_transforms = 0;
    size_t gyro_samples = 0;
  };
  Stats stats() const;

 private:
  AlignmentOptions options() const;
  void pairs(const KeyFrames& keyframes, std::vector<Eigen::Vector3d>& slam, std::vector<Eigen::Vector3d>& enu,
             std::vector<double>* sigmas = nullptr) const;
  /** ENU position at `t` averaged over [t - w/2, t + w/2] (prior_smoothing_s); nullopt without a fix at t. */
  std::optional<Eigen::Vector3d> smoothedEnu(double t) const;
  /** A least-squares similarity of all pairs, with the ENU path's principal direction and mean,
   * once the path spans align_min_spread_m: the scale and the line of a path still too straight
   * for align(). */
  struct LineFit {
    Alignment fit;
    Eigen::Vector3d direction, mean;
  };
  std::optional<LineFit> lineFit(const KeyFrames& keyframes) const;

  GnssParams params_;
  bool stereo_, has_receiver_;
  bool camera_set_ = false;
  Eigen::Isometry3d T_vehicle_left_ = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d R_rect_left_ = Eigen::Matrix3d::Identity();
  FixFilter filter_;
  GpsTrack track_;
  Eigen::Vector3d antenna_vehicle_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d antenna_cam_ = Eigen::Vector3d::Zero();        ///< in the rectified camera frame
  Eigen::Matrix3d R_cam_vehicle_ = Eigen::Matrix3d::Identity();  ///< rectified camera <- vehicle
  inertial::GyroIntegrator gyro_;
  mutable int frames_with_gyro_ = 0;
  Alignment alignment_;  ///< of the current map
  /** While the path is straight: a least-squares similarity that maps the line (not the rotation
   * about it); priors from it only for motion along the line. */
  Alignment provisional_;
  Eigen::Vector3d line_direction_enu_ = Eigen::Vector3d::UnitX(), provisional_line_point_ = Eigen::Vector3d::Zero();
  int map_index_ = 0, keyframes_since_align_ = 0;
  bool map_in_enu_ = false;
  bool saved_alignment_ = false;
  int map_transforms_ = 0;
  struct Tracked {
    double time_s;
    Eigen::Isometry3d T_wc;
  };
  std::vector<Tracked> last_;  ///< last two tracked frames of the current map
  mutable int frames_with_prior_ = 0;
  int alignments_ = 0;
  int keyframes_with_prior_ = 0;
};

}  // namespace orbis::gnss
