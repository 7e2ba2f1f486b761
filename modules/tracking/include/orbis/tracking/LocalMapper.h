/** \file LocalMapper.h
 * ORB-SLAM's local mapping for each new keyframe, in its order: cull recent map points the
 * tracker rarely finds or few keyframes observe; triangulate new points against the best
 * covisible keyframes (bag-of-words matching under the epipolar constraint, parallax, depth,
 * reprojection and scale checks; stereo depth where it gives more parallax); fuse duplicated
 * points with the neighbours; local bundle adjustment; cull keyframes whose points are 90% seen
 * by at least three other keyframes at the same or a finer scale.
 *
 * A plain object with one call per keyframe: sequential mode calls it from the tracker.
 */
#pragma once

#include <functional>
#include <future>
#include <mutex>
#include <optional>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/tracking/Types.h"
#include "orbis/tracking/Optimizer.h"

namespace orbis::tracking {

struct LocalMappingParams : core::ParamsBase<LocalMappingParams> {
  bool local_bundle_adjustment = true;
  int ba_iterations = 5;               ///< ORB-SLAM2: 5, outlier removal, then 10 more
  bool triangulation = true;
  int triangulation_neighbours = 10;   ///< ORB-SLAM2: 10 for stereo, 20 for mono
  double min_parallax_deg = 1.15;      ///< ORB-SLAM2: cos 0.9998 for two monocular rays
  /** Where a new point that a keyframe sees in stereo gets its position. "parallax" (ORB-SLAM2,
   * the default): the two-view triangulation when the two rays' measured parallax beats the
   * stereo parallax, else the stereo depth. That choice keeps the triangulations whose noise
   * widened the parallax, so the new points sit too near (map points of the simulated city before
   * any BA: 0.4 % at 8-16 px of disparity, 1.4 % at 4-8, 3.6 % at 2-4). "stereo": the new
   * keyframe's stereo depth (the neighbour's where the new one has none), two-view triangulation
   * only for points that neither sees in stereo: no bias, but measured no better after local BA
   * (doc/tracking.md), so not the default. */
  std::string new_point_depth = "parallax";
  bool fuse = true;
  int fuse_neighbours = 10;
  double point_min_found_ratio = 0.25;
  bool keyframe_culling = true;
  double redundant_ratio = 0.9;
  int redundant_observers = 3;
  int ba_deferred_frames = 1;          ///< sequential mode: frames tracked while local BA solves (0: inside the keyframe's frame)
  /** Stereo disparity offset estimated in local BA (DisparityOffsetEstimate): each BA's prior
   * around the map's current offset (0: not estimated), the running mean's length, the largest
   * total. */
  double disparity_offset_sigma_px = 0.5;
  int disparity_offset_averaging = 200;
  double disparity_offset_max_px = 1.0;
  std::string section() const override { return "local_mapping"; }
  std::string description() const override { return "Local mapping per keyframe: point culling, triangulation, fusion, local BA, keyframe culling (ORB-SLAM2 defaults)"; }
  void describe(core::ParamTable& t) override;
};

struct LocalMappingStats {
  int culled_points = 0, triangulated = 0, fused = 0, culled_keyframes = 0;
  double ms_triangulation = 0, ms_fuse = 0, ms_bundle_adjustment = 0, ms_keyframe_culling = 0;
  LocalBAStats ba;
};

/** Adds the stats of a deferred BA's completion (complete()) to a frame's local mapping stats. */
void addCompletion(LocalMappingStats& into, const LocalMappingStats& done);

class LocalMapper {
 public:
  /** `far_disparity_weight`: how far stereo matches enter local BA (optimizePose()). */
  LocalMapper(const LocalMappingParams& params, const Camera& camera, const features::OrbExtractor& orb,
              double far_disparity_weight = 1.0);
  /** Sequential mode: all steps for a keyframe on a map the caller has locked. `recent_points`
   * are the points the tracker created with it, which the next keyframes check (culling). At
   * the end the keyframe is announced (KeyFrameInserted) and the keyframes local BA moved are
   * posted as KeyFramesRefined. */
  LocalMappingStats process(Map& map, long keyframe, const std::vector<long>& recent_points = {});
  /** Real-time mode: the same steps, each under its own write access to the map, with the BA
   * solve in between without the lock, so that a tracker on another thread can run meanwhile.
   * `interrupt_ba` ends the solve early when true. */
  LocalMappingStats processConcurrently(map::Atlas& atlas, int map, long keyframe, const std::vector<long>& recent_points,
                                        const std::function<bool()>& interrupt_ba = {});
  /** Sequential mode, deferred BA: the steps before local BA (culling, triangulation, fusion)
   * now, then the BA solve starts on a worker thread, on its own copy of the local keyframes and
   * points; complete() applies it. Meanwhile the caller may track frames on the map as it was
   * (reading it), but not change it. Deterministic: complete() waits for the solve, so the map
   * only changes where the caller calls it, never by the solve's timing. */
  LocalMappingStats begin(Map& map, long keyframe, const std::vector<long>& recent_points = {});
  /** The deferred solve's result written to the map, then keyframe culling, the covisibility
   * update and the keyframe's announcement (the steps process() ends with). No-op without one. */
  LocalMappingStats complete(Map& map);
  bool deferred() const { return deferred_.has_value(); }
  void reset() { recent_.clear(); }

 private:
  int cullPoints(Map& map, long keyframe);
  int triangulate(Map& map, long keyframe);
  int fuseNeighbours(Map& map, long keyframe);
  int cullKeyFrames(Map& map, long keyframe);
  /** The step sequence; `lock()` returns an object dereferencing to the map, holding it locked. */
  template <class Lock>
  LocalMappingStats run(const Lock& lock, long keyframe, const std::vector<long>& recent_points,
                        const std::function<bool()>& interrupt_ba);
  /** The steps before local BA; returns the BA problem when there is one to solve. */
  std::optional<LocalBAProblem> stepsBeforeBA(Map& map, long keyframe, LocalMappingStats& s);
  /** Applying the BA (if any) and the steps after it. */
  void stepsAfterBA(Map& map, long keyframe, std::optional<LocalBAProblem>& problem, LocalMappingStats& s);
  struct Deferred {
    Deferred() {}  // user-provided: clang cannot judge a defaulted one inside the enclosing class (optional::emplace)
    long keyframe = -1;
    std::optional<LocalBAProblem> problem;
    std::future<void> solving;
  };
  std::optional<Deferred> deferred_;

  LocalMappingParams params_;
  Camera cam_;
  const features::OrbExtractor& orb_;
  std::vector<double> inv_sigma2_;
  double far_disparity_weight_ = 1.0;
  std::vector<long> recent_;
};

}  // namespace orbis::tracking
