/** \file TrackingParams.h
 * The tracker's parameters ([tracking], ORB-SLAM2 defaults) and what it may be told about a frame
 * from outside (FramePrior), shared by the tracker and its relocaliser.
 */
#pragma once

#include <Eigen/Geometry>

#include <optional>
#include <string>

#include "orbis/core/Params.h"

namespace orbis::tracking {

struct TrackingParams : core::ParamsBase<TrackingParams> {
  int init_min_stereo_points = 500;
  int min_frames_between_keyframes = 0;
  int max_frames_between_keyframes = 10;   ///< ORB-SLAM: the frame rate
  int close_tracked_min = 100, close_untracked_min = 70;
  double keyframe_inlier_ratio = 0.75;
  double keyframe_frame_gap_s = 4.0;       ///< a tracked frame this long after the previous one is a keyframe (photo surveys; 0 = off)
  int motion_min_matches = 20;
  double motion_search_radius_px = 7;
  int min_inliers_motion = 10;
  int min_inliers_local_map = 30;
  int weak_tracking_inliers = 100;
  int min_inliers_after_relocalisation = 50;
  double local_map_radius_factor = 1.0;
  int local_keyframes = 80;
  double lost_new_map_s = 5.0;   ///< lost this long...
  int lost_new_map_frames = 3;   ///< ...and this many frames: start a new map
  int relocalisation_candidates = 10;
  int pnp_fallback_keyframes = 5;            ///< when no prediction holds: BoW + PnP over this many recent keyframes (0 = off)
  bool two_view_fallback = false;            ///< monocular: the relative pose from the last keyframe's keypoints (two-view), scaled by its map points
  int two_view_fallback_min_matches = 50;    ///< ... matches it needs (the initialiser: init_min_matches)
  int two_view_fallback_min_points = 30;     ///< ... points its reconstruction must triangulate (the initialiser: init_min_triangulated)
  int ransac_seed = 42;
  double prior_consistency_factor = 2.0;    ///< tracked poses beyond this many prior radii are failures (0 = off)
  double far_disparity_weight = 0.25;       ///< right-residual weight of far stereo matches (optimizePose())
  // Monocular
  double mono_keyframe_inlier_ratio = 0.9;  ///< ORB-SLAM2's thRefRatio for monocular
  int init_min_matches = 100;
  double init_search_radius_px = 100;       ///< 0 = the whole image (wide baselines: UAV photos)
  double init_min_parallax_deg = 1.0;
  int init_min_triangulated = 50;
  bool init_nadir_plane = false;            ///< resolve the planar two-view ambiguity for a camera facing the ground
  int init_max_frames = 30;                 ///< a reference that has not initialised after this many frames is replaced
  double init_min_gps_baseline_m = 1.0;     ///< shorter GPS baselines leave the scale to the median depth
  double init_gps_baseline_sigmas = 3.0;    ///< ...and so do baselines under this many combined fix sigmas
  // A pose source other than the tracker (external odometry, CALC-CSLAM's ZED odometry).
  std::string pose_source = "tracker";      ///< tracker | file | odometry: frame poses from pose_file or the log's CObservationOdometry, chained from the reference keyframe
  std::string pose_file;                    ///< TUM poses of the vehicle (body) frame in the source's own world, e.g. <stem>_odometry.tum
  double pose_file_max_dt_s = 0.06;         ///< a frame without a pose within this of its time is not tracked
  double keyframe_distance_m = 2.0;         ///< pose_source = file: a keyframe after this much motion...
  double keyframe_angle_deg = 10.0;         ///< ...or this much rotation (or max_frames_between_keyframes)
  std::string section() const override { return "tracking"; }
  std::string description() const override { return "Stereo / monocular tracker and keyframe rules (ORB-SLAM2 defaults)"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override {
    if (pose_source == "file" && pose_file.empty()) problems.push_back("[tracking] pose_source = file needs pose_file (TUM poses of the vehicle)");
  }
};

/** Outside knowledge about one frame (GPS-SLAM): a predicted pose for reference-keyframe tracking
 * and as a back-up when the motion model fails, and a predicted position with a radius for
 * choosing relocalisation candidates and for refusing relocalised poses outside it. All optional. */
struct FramePrior {
  std::optional<Eigen::Isometry3d> T_cw;
  std::optional<Eigen::Vector3d> centre;  ///< camera centre, SLAM world frame
  double radius_m = 0;
  /** The frame's position in a metric frame of the outside source (GPS: ENU), without any SLAM
   * alignment: fixes the scale of a monocular map at initialisation. */
  std::optional<Eigen::Vector3d> position_m;
  /** Standard deviation of the outside position in metres (also the prior pose's: SLAM units are
   * metres for stereo and GPS-scaled monocular maps); widens the search window when tracking from
   * the prior pose. */
  double position_sigma_m = 0;
  /** The camera's rotation from the frame at `rotation_since_s` to this one (R_c_then_c_now), from
   * the gyro: the motion model's rotation when the last tracked frame is that frame. */
  std::optional<Eigen::Matrix3d> R_since;
  double rotation_since_s = 0;
  /** [tracking] pose_source = file: the rectified left camera's pose in the pose source's own
   * world at the frame's time (T_wc). The tracker chains it from its reference keyframe: the
   * frame's pose is that keyframe's current pose times the source's motion since it. */
  std::optional<Eigen::Isometry3d> external_T_wc;
};

}  // namespace orbis::tracking
