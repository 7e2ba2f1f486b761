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
#include <memory>
#include <optional>
#include <thread>
#include <string>
#include <vector>

#include "orbis/core/BoundedQueue.h"
#include "orbis/core/Params.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/tracking/Types.h"
#include "orbis/tracking/LocalMapper.h"

namespace orbis::tracking {

struct TrackingParams : core::ParamsBase<TrackingParams> {
  int init_min_stereo_points = 500;
  int min_frames_between_keyframes = 0;
  int max_frames_between_keyframes = 10;   ///< ORB-SLAM: the frame rate
  int close_tracked_min = 100, close_untracked_min = 70;
  double keyframe_inlier_ratio = 0.75;
  int motion_min_matches = 20;
  double motion_search_radius_px = 7;
  int min_inliers_motion = 10;
  int min_inliers_local_map = 30;
  int weak_tracking_inliers = 100;
  int min_inliers_after_relocalisation = 50;
  double local_map_radius_factor = 1.0;
  int local_keyframes = 80;
  double lost_new_map_s = 5.0;   ///< lost this long: start a new map
  int relocalisation_candidates = 10;
  int ransac_seed = 42;
  double prior_consistency_factor = 2.0;    ///< tracked poses beyond this many prior radii are failures (0 = off)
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
  std::string section() const override { return "tracking"; }
  std::string description() const override { return "Stereo / monocular tracker and keyframe rules (ORB-SLAM2 defaults)"; }
  void describe(core::ParamTable& t) override;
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
};

/** How a map was started (one per map; monocular maps report the two-view model). */
struct Initialisation {
  int map_index = 0;
  long frame1 = -1, frame2 = -1;
  double time_s = 0;
  std::string model = "stereo";  ///< stereo | homography | fundamental
  int points = 0;
  double parallax_deg = 0, ratio_h = 0;
  std::string scale_from = "stereo";  ///< stereo | gps | median_depth
  double gps_baseline_m = 0;
};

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
   * live in `atlas` (which must outlive the tracker); without one the tracker keeps its own. */
  Tracker(const TrackingParams& params, const Camera& camera, const features::OrbExtractor& orb,
          const features::Vocabulary* vocabulary = nullptr, const LocalMappingParams& mapping = {},
          Atlas* atlas = nullptr);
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
  int currentMapId() const { return map_id_; }
  Atlas& atlas() { return *atlas_; }
  TrackingState state() const { return state_; }
  const std::vector<Initialisation>& initialisations() const { return initialisations_; }
  /** Why the last monocular initialisation attempt failed ("" when none failed). */
  const std::string& lastInitialisationFailure() const { return init_failure_; }
  /** Relocalisations refused because the pose was outside the prior's radius. */
  int rejectedRelocalisations() const { return rejected_relocalisations_; }
  /** Tracked poses rejected for lying too far from the prior position. */
  int posesInconsistentWithPrior() const { return inconsistent_with_prior_; }

 private:
  TrackResult trackLocked(Frame frame);
  bool initialise(Frame& f);
  bool initialiseMonocular(Frame& f);
  bool trackMotionModel(Frame& f, int& matches);
  bool trackFromPrior(Frame& f, int& matches);
  bool trackReferenceKeyFrame(Frame& f, int& matches);
  int trackLocalMap(Frame& f);
  bool relocalise(Frame& f, bool& near_prior);
  bool needKeyFrame(const Frame& f, int inliers) const;
  void insertKeyFrame(Frame& f);
  void startNewMap();
  void openMap();
  /** Re-anchors the last frame (and the motion model) after corrections of the map. */
  void followCorrections();
  /** Local mapping of the keyframe just inserted: now (sequential) or queued (real-time). */
  LocalMappingStats mapKeyFrame();

  TrackingParams params_;
  Camera cam_;
  const features::OrbExtractor& orb_;
  const features::Vocabulary* voc_;
  LocalMapper mapper_;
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
  std::thread mapper_thread_;
  size_t queue_capacity_ = 0;
  bool new_map_requested_ = false;
  std::optional<KeyFrameJob> pending_push_;
  std::exception_ptr mapper_error_;
  std::atomic<bool> mapper_failed_{false};
  void launchMapper();
  Frame last_;
  bool have_last_ = false, have_velocity_ = false;
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();
  double velocity_dt_s_ = 0;
  long reference_kf_ = -1, last_kf_ = -1, last_kf_frame_ = -1, last_reloc_frame_ = -1000;
  double lost_since_ = -1;
  int map_index_ = 0;
  std::optional<Frame> init_ref_;  ///< monocular: the first view of the two-view initialisation
  FramePrior init_ref_prior_;
  std::string init_failure_;
  std::vector<Initialisation> initialisations_;
  int rejected_relocalisations_ = 0, inconsistent_with_prior_ = 0;
};

}  // namespace orbis::tracking
