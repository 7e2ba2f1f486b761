/** \file Tracker.h
 * ORB-SLAM-style stereo and monocular tracking: constant-velocity motion model with a projection search,
 * reference-keyframe tracking when it fails, local-map tracking, pose-only optimisation, the
 * stereo keyframe rules, OK / RECENTLY_LOST / LOST with relocalisation by PnP RANSAC, and a new
 * map when lost for long (the old one is kept). Sequential and deterministic: the local mapper
 * runs inside track() when a keyframe is inserted.
 *
 * Monocular (a camera with zero baseline): the map starts from two views (TwoView.h: homography
 * or fundamental matrix, chosen as ORB-SLAM does), with a two-view bundle adjustment; its scale
 * is the GPS distance between the two views when both frames carry a position prior far enough
 * apart (GPS-SLAM's CreateInitialMapMonocular), else the median depth is set to 1. New points
 * come only from the local mapper's triangulation; the keyframe rule is ORB-SLAM's monocular one.
 *
 * With a vocabulary, reference-keyframe tracking and relocalisation match by bag of words and
 * relocalisation candidates come from the keyframe database; without one (tests, or
 * `vocabulary_file = none`) they fall back to brute-force matching against the recent and
 * covisible keyframes, and the local mapper does not triangulate.
 */
#pragma once

#include <atomic>
#include <exception>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <thread>
#include <string>
#include <vector>

#include "orbis/core/BoundedQueue.h"
#include "orbis/core/Params.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/tracking/Types.h"
#include "orbis/tracking/Initialiser.h"
#include "orbis/tracking/LocalMapper.h"
#include "orbis/tracking/Relocaliser.h"
#include "orbis/tracking/TrackingParams.h"

namespace orbis::tracking {

enum class TrackingState { NotInitialized, Ok, RecentlyLost, Lost };
std::string toString(TrackingState s);

struct TrackResult {
  TrackingState state = TrackingState::NotInitialized;
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  bool has_pose = false;
  bool keyframe = false;
  bool relocalised = false;
  bool used_reference_keyframe = false;  ///< TrackReferenceKeyFrame was called
  bool used_prior_pose = false;          ///< a FramePrior pose seeded tracking
  bool used_pnp_fallback = false;        ///< the recent keyframes by BoW and PnP were tried (nothing else held)
  bool prior_relocalisation = false;     ///< relocalised on a candidate near the prior position
  bool prior_inconsistent = false;       ///< tracked, but too far from the prior position: rejected
  int map_index = 0;                ///< the Atlas id of the frame's map (increments when a new map is started)
  long reference_keyframe = -1;     ///< for re-expressing the pose after later map corrections
  Eigen::Isometry3d T_ref_c = Eigen::Isometry3d::Identity();  ///< camera in the reference keyframe
  int map_corrections = 0;          ///< Map::corrections() when tracked: T_ref_c scales by Map::scaleSince()
  int matches = 0, inliers = 0;
  double ms_motion = 0, ms_local_map = 0, ms_mapping = 0, ms_relocalisation = 0;
  LocalMappingStats mapping;        ///< when a keyframe was inserted
};

class Tracker {
 public:
  /** `vocabulary` may be null (brute-force matching); it must outlive the tracker. The maps
   * live in `atlas` (which must outlive the tracker); without one the tracker keeps its own.
   *
   * Localisation mode (`localisation_map` >= 0, an existing map of `atlas`, as ORB-SLAM's
   * localisation mode): the tracker starts lost on that map and relocalises on it (bag of words,
   * keyframes near the GPS prior first), then tracks it with the motion model, the reference
   * keyframe and the local map; it never inserts a keyframe, never maps, and never starts a new
   * map: while lost it keeps relocalising. */
  Tracker(const TrackingParams& params, const Camera& camera, const features::OrbExtractor& orb,
          const features::Vocabulary* vocabulary = nullptr, const LocalMappingParams& mapping = {},
          Atlas* atlas = nullptr, int localisation_map = -1);
  TrackResult track(Frame frame, const FramePrior& prior = {});
  /** Real-time mode: local mapping on its own thread, fed through a bounded queue of keyframes;
   * a keyframe is not inserted while the queue is full (ORB-SLAM's AcceptKeyFrames). The mapper
   * takes its own write accesses to the map through the Atlas; results are no longer
   * deterministic. Call before the first frame. */
  void startConcurrentMapping(size_t queue_capacity = 3);
  /** Waits for the mapper thread to process its queue and stops it (before reading the map). */
  void finishMapping();
  ~Tracker();
  /** The map being tracked, without a lock: for sequential use (tests) or after finishMapping();
   * everything else reads it through atlas().read(currentMapId()). */
  const Map& map() const { return *map_; }
  /** The vocabulary it matches with (null: brute-force matching). */
  const features::Vocabulary* vocabulary() const { return voc_; }
  int currentMapId() const { return map_id_; }
  Atlas& atlas() { return *atlas_; }
  TrackingState state() const { return state_; }
  const std::vector<Initialisation>& initialisations() const { return initialisations_; }
  /** Why the last monocular initialisation attempt failed ("" when none failed). */
  const std::string& lastInitialisationFailure() const { return initialiser_.lastFailure(); }
  /** Motion-model predictions that took their rotation from the gyro (FramePrior::R_since). */
  int gyroPredictions() const { return gyro_predictions_; }
  /** Relocalisations refused because the pose was outside the prior's radius. */
  int rejectedRelocalisations() const { return relocaliser_.refusedByPrior(); }
  /** Tracked poses rejected for lying too far from the prior position. */
  int posesInconsistentWithPrior() const { return inconsistent_with_prior_; }

 private:
  TrackResult trackLocked(Frame frame);
  bool initialise(Frame& f);
  bool trackMotionModel(Frame& f, int& matches);
  bool trackFromPrior(Frame& f, int& matches);
  bool trackReferenceKeyFrame(Frame& f, int& matches);
  bool trackRecentKeyFramesPnp(Frame& f, int& matches);
  /** Monocular photos whose ground three views share little: the relative pose to the last
   * keyframe from their own keypoints (two-view geometry, as the initialisation), its scale from
   * the keyframe's map points among the matches (depth ratio, median), then the map points of
   * the matched keyframe keypoints as associations. */
  bool trackTwoViewFromKeyFrame(Frame& f, int& matches);
  /** Pose of `f` from its associations by PnP RANSAC, then optimised; keeps the RANSAC inliers
   * (outliers of the optimisation marked); returns the optimised inliers (0 when PnP failed). */
  int poseFromPnp(Frame& f, int iterations) const;
  /** `optimise` false: the local map's points associated at the frame's pose, which stays. */
  int trackLocalMap(Frame& f, bool optimise = true);
  /** [tracking] pose_source = file: the frame's pose from the outside source, chained from the
   * reference keyframe; associations with the local map; keyframes by motion, rotation or frame count. */
  TrackResult trackExternal(Frame f, TrackResult r);
  bool relocalise(Frame& f, bool& near_prior);
  bool needKeyFrame(const Frame& f, int inliers) const;
  void insertKeyFrame(Frame& f);
  /** A keyframe from `f` (after a deferred BA in keyframe order) and its local mapping, into `r`;
   * `external_pose`: the pose source's pose of the frame (pose_source = file). */
  void insertAndMapKeyFrame(Frame& f, TrackResult& r, const Eigen::Isometry3d* external_pose = nullptr);
  void startNewMap();
  void openMap();
  /** Re-anchors the last frame (and the motion model) after corrections of the map. */
  void followCorrections();
  /** Local mapping of the keyframe just inserted: now (sequential), with its BA deferred to the
   * next frames ([local_mapping] ba_deferred_frames, when `may_defer`), or queued (real-time). */
  LocalMappingStats mapKeyFrame(bool may_defer = true);
  /** Sequential, deferred BA: applies it now (the map locked by the caller); its stats. */
  LocalMappingStats completeDeferredBA();
  void stopMapperThread();
  int ba_deferred_frames_ = 0;
  int deferred_frames_left_ = 0;
  bool deferred_started_ = false;  ///< the deferral began in the frame being tracked

  TrackingParams params_;
  Camera cam_;
  const features::OrbExtractor& orb_;
  const features::Vocabulary* voc_;
  LocalMapper mapper_;
  Initialiser initialiser_;
  Relocaliser relocaliser_;
  std::vector<double> inv_sigma2_;
  std::unique_ptr<Atlas> own_atlas_;
  Atlas* atlas_ = nullptr;
  int map_id_ = -1;
  Map* map_ = nullptr;  ///< the current map's slot in the Atlas (locked by track())
  int seen_corrections_ = 0;
  TrackingState state_ = TrackingState::NotInitialized;
  FramePrior prior_;  ///< of the frame being tracked
  /** A keyframe for the mapper with the points the tracker created with it (the mapper's recent
   * points: handed over with the keyframe, never shared between threads). */
  struct KeyFrameJob {
    long keyframe = -1;
    std::vector<long> recent_points;
  };
  std::unique_ptr<core::BoundedQueue<KeyFrameJob>> kf_queue_;
  std::vector<long> pending_recent_;
  std::map<long, Eigen::Vector3d> keyframe_gps_m_;  ///< the outside (GPS) position of each keyframe's frame: two-view scale
  std::thread mapper_thread_;
  size_t queue_capacity_ = 0;
  bool new_map_requested_ = false;
  std::optional<KeyFrameJob> pending_push_;
  std::exception_ptr mapper_error_;
  std::atomic<bool> mapper_failed_{false};
  void launchMapper();
  Frame last_;
  double disparity_offset_px_ = 0;  ///< the one frames are brought to (the map's; see trackLocked)
  bool offset_seen_ = false;
  bool have_last_ = false, have_velocity_ = false;
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();
  double velocity_dt_s_ = 0;
  long reference_kf_ = -1, last_kf_ = -1, last_kf_frame_ = -1, last_reloc_frame_ = -1000;
  double lost_since_ = -1, last_reloc_time_s_ = -1e300;
  int lost_frames_ = 0;  ///< frames that failed since tracking was lost
  std::vector<Initialisation> initialisations_;
  int inconsistent_with_prior_ = 0;
  int gyro_predictions_ = 0;
  bool localisation_ = false;
  /** pose_source = file: the source's camera pose (its own world) at each keyframe's frame. */
  std::map<long, Eigen::Isometry3d> external_at_kf_;
};

}  // namespace orbis::tracking
