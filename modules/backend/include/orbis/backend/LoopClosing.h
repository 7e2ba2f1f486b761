/** \file LoopClosing.h
 * Loop detection and geometric verification for one new keyframe, after ORB-SLAM2's LoopClosing:
 *  1. candidates from the keyframe database (bag of words) scoring at least as well as the
 *     query's own covisible keyframes, neither neighbours nor recent (min_time_gap_s), within
 *     the distance odometry can have drifted over the path between them (the drift gate below,
 *     on the current poses), optionally within gps_gate_m of the query's GPS fix (RTAB-Map's
 *     LoopGPS);
 *  2. covisibility consistency: a candidate group must be seen again in `consistency`
 *     consecutive keyframes;
 *  3. verification: bag-of-words matches between the query and the candidate, 3D-3D RANSAC
 *     (rigid for stereo, similarity for monocular; Umeyama on 3-point samples, inliers by their
 *     reprojection error in both keyframes), a guided search of the candidate's covisible
 *     points, and at least min_inliers supporting matches;
 *  4. plausibility: the correction the loop implies must be within what odometry can drift over
 *     the path between the two keyframes (max_drift_ratio of it plus max_drift_floor_m), so a
 *     place that looks and is built like another one far away is refused by geometry alone.
 * Every candidate that reaches verification is recorded with its verdict.
 */
#pragma once

#include <Eigen/Geometry>

#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/core/Sim3.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/map/Map.h"

namespace orbis::backend {

struct LoopClosingParams : core::ParamsBase<LoopClosingParams> {
  bool enabled = true;
  int min_keyframes = 12;           ///< keyframes a map needs before loops are searched
  double min_time_gap_s = 15;       ///< candidates at least this much older than the query
  int consistency = 3;              ///< ORB-SLAM2: 3 consecutive consistent keyframes
  int min_bow_matches = 20;         ///< ORB-SLAM2: 20
  int window_keyframes = 0;         ///< the candidate's best covisible keyframes matched with it (ORB-SLAM3's window); 0: the candidate alone (ORB-SLAM2)
  int ransac_iterations = 200;
  int ransac_min_inliers = 20;
  double ransac_chi2 = 9.21;        ///< reprojection error bound (2 DoF, 99%), times the level's sigma^2
  int min_inliers = 40;             ///< ORB-SLAM2: 40 after the guided search
  double guided_radius_px = 10;     ///< guided search window at level 0 (grows with the level)
  double max_drift_ratio = 0.03;    ///< correction allowed per metre of path between the keyframes (stereo VO drifts ~1%)
  double max_drift_floor_m = 2.0;
  double max_drift_deg = 15;        ///< rotation correction allowed
  double gps_gate_m = 0;            ///< > 0: candidates within this distance of the query's GPS fix only
  int keyframes_after_loop = 5;     ///< keyframes without detection after an accepted loop
  int max_verified = 3;             ///< consistent candidates verified per keyframe, best score first
  bool fuse_points = true;          ///< merge the loop's duplicated map points after the correction
  int seed = 1;
  std::string section() const override { return "loop_closing"; }
  std::string description() const override {
    return "Loop detection (bag of words + covisibility consistency, optional GPS gate) and geometric verification";
  }
  void describe(core::ParamTable& t) override;
};

/** One candidate that reached verification, and what became of it. */
struct LoopCandidateRecord {
  long query = -1, match = -1;
  double query_time_s = 0, match_time_s = 0;
  double score = 0;  ///< bag-of-words similarity
  int bow_matches = 0, ransac_inliers = 0, inliers = 0;
  double correction_m = 0, correction_deg = 0, path_m = 0;
  std::string verdict;  ///< "accepted", or why not
  core::Sim3 T_match_query;  ///< accepted: the query's pose in the match's camera frame
};

/** What the loop closer needs to know about keyframes beyond the map: their GPS positions (ENU)
 * and the path length travelled between two keyframes. */
struct LoopContext {
  std::function<std::optional<Eigen::Vector3d>(long)> gps;  ///< may be empty
  std::function<double(long, long)> path_m;                 ///< path between two keyframes (world units)
  /** The current camera centre of a keyframe (for the drift gate); may be empty. */
  std::function<Eigen::Vector3d(long)> centre;
};

class LoopDetector {
 public:
  LoopDetector(const LoopClosingParams& params, const map::Camera& camera, const features::OrbExtractor& orb);
  /** Detection and verification for `query` (read access to its map). Every verified candidate is
   * appended to `records`; returns the accepted one. */
  std::optional<LoopCandidateRecord> process(const map::Map& map, long query, const LoopContext& context,
                                             std::vector<LoopCandidateRecord>& records);
  /** Geometric verification of one pair (also for tests). */
  LoopCandidateRecord verify(const map::Map& map, long query, long candidate, const LoopContext& context) const;
  /** An accepted loop was closed at `query`: detection pauses for keyframes_after_loop. */
  void loopClosed(long query);
  /** Forget consistency state (a new map). */
  void reset();
  int candidatesSeen() const { return candidates_seen_; }

 private:
  struct Group {
    std::set<long> members;
    int consistency = 0;
  };
  LoopClosingParams params_;
  map::Camera camera_;
  const features::OrbExtractor& orb_;
  std::vector<double> inv_sigma2_;
  std::vector<Group> consistent_groups_;
  int pause_ = 0;
  int candidates_seen_ = 0;
};

}  // namespace orbis::backend
