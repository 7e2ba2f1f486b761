/** \file Backend.h
 * The pose-graph back-end of a run: an Atlas subscriber and a ConstraintSink.
 *
 * At every KeyFrameInserted it records the keyframe's GPS fix (ENU, from the event), searches a
 * loop (LoopDetector) and, after an accepted loop or every optimise_every_keyframes keyframes
 * while GPS priors exist, builds the map's pose graph from the map under a read lock (spanning
 * tree and strong covisibility edges measured on the current poses, the map's verified loops,
 * GPS priors through the map's SLAM-to-ENU alignment, gravity priors), solves it without any lock
 * and hands the result to the Atlas as one PoseCorrection (map points follow their reference
 * keyframes; the tracker re-anchors at its next frame). Loops the optimiser rejects are dropped
 * and counted. After a loop correction the duplicated points of the two sides are fused.
 *
 * Sequential mode handles each event inside the Atlas's delivery (deterministic); threaded mode
 * queues events to its own thread (MOLA's BackEndBase: the callback returns at once).
 */
#pragma once

#include <Eigen/Geometry>

#include <map>
#include <memory>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "orbis/backend/LoopClosing.h"
#include "orbis/backend/PoseGraph.h"
#include "orbis/core/Params.h"
#include "orbis/map/Atlas.h"
#include "orbis/map/Constraints.h"

namespace orbis::backend {

struct BackendParams : core::ParamsBase<BackendParams> {
  bool enabled = true;
  int optimise_every_keyframes = 0;      ///< with priors: also solve every this many keyframes (0: after loops and at the end only)
  double max_time_s = 0.5;               ///< solver time bound per solve
  int max_iterations = 30;
  double odometry_sigma_rot_deg = 0.05;  ///< spanning-tree edge: rotation sigma ...
  double odometry_sigma_rot_deg_per_m = 0.05;  ///< ... plus this per metre of edge length
  double odometry_sigma_trans_m = 0.01;  ///< translation sigma ...
  double odometry_sigma_trans_ratio = 0.01;    ///< ... plus this share of the edge length
  double odometry_sigma_log_scale = 0.01;      ///< monocular (Sim(3)) edges: log-scale sigma
  bool covisibility_edges = true;        ///< covisibility edges besides the spanning tree (ORB-SLAM's essential graph)
  int covisibility_min_points = 100;     ///< covisibility edges between keyframes sharing this many points
  double loop_sigma_rot_deg = 0.2;
  double loop_sigma_trans_m = 0.05;
  double loop_sigma_log_scale = 0.02;
  double loop_max_chi2 = 16.81;          ///< a new loop raising the solved graph's whitened error more is rejected
  bool gps_priors = true;                ///< GPS fixes of the keyframes as priors (when the log has GPS)
  double gps_vertical_sigma_factor = 2;  ///< vertical sigma = this x the fix's horizontal sigma
  double gps_min_sigma_m = 0.05;
  double gps_huber_sigmas = 3;           ///< robust loss on GPS priors
  int gps_min_keyframes = 5;             ///< keyframes with a fix before the alignment is estimated
  double gps_min_spread_m = 10;          ///< ... spread over at least this distance
  double gps_min_lateral_m = 2;          ///< ... and this much across the main direction
  bool global_bundle_adjustment = true;  ///< after each accepted loop (sequential runs; a real-time run drops it when tracking moved the map meanwhile)
  int global_ba_iterations = 10;
  std::string section() const override { return "backend"; }
  std::string description() const override {
    return "Pose-graph back-end: spanning-tree, covisibility and loop edges, GPS position priors, gravity priors (Ceres)";
  }
  void describe(core::ParamTable& t) override;
};

/** One solve of a map's graph. */
struct OptimisationRecord {
  int map = -1;
  std::string reason;  ///< "loop", "gps", "final"
  long at_keyframe = -1;
  size_t vertices = 0, edges = 0, loops = 0, gps_priors = 0, gravity_priors = 0;
  double ms_build = 0, ms_solve = 0, ms_apply = 0;
  int iterations = 0;
  bool applied = false;
  std::vector<int> rejected_loops;
  double gps_rmse_m = 0, gps_horizontal_rmse_m = 0;
  double loop_chi2_rise = 0;
  size_t fused_points = 0;
  size_t enu_priors = 0;  ///< appearance-map terms in the graph
  double initial_cost = 0, final_cost = 0;
  bool rejected_solution = false;  ///< solved, but not a plausible solution (not applied)
  double ms_global_ba = 0;
  bool global_ba_applied = false;
};

struct BackendStats {
  std::vector<LoopCandidateRecord> candidates;  ///< every verified candidate with its verdict
  std::vector<OptimisationRecord> optimisations;
  std::vector<double> ms_loop_detection;        ///< per keyframe
  size_t keyframes = 0, loops_accepted = 0, loops_rejected_by_optimiser = 0;
  std::map<int, core::Sim3> alignments;         ///< per map: world -> ENU as last estimated
};

class Backend : public map::ConstraintSink {
 public:
  /** `threaded`: events are handled on the back-end's own thread. `use_gps`: the keyframes'
   * GPS fixes become priors (GPS assistance is on and [backend] gps_priors). */
  Backend(const BackendParams& params, const LoopClosingParams& loops, map::Atlas& atlas, const map::Camera& camera,
          const features::OrbExtractor& orb, bool threaded, bool use_gps, double far_disparity_weight = 1.0);
  ~Backend() override;
  Backend(const Backend&) = delete;
  Backend& operator=(const Backend&) = delete;

  /** The GPS antenna in the (rectified left) camera frame, metres. */
  void setAntennaInCamera(const Eigen::Vector3d& lever_m);
  /** Atlas subscriber. */
  void onEvent(const map::Event& event);
  /** Handles every queued event, stops the thread, and solves once more every map with GPS
   * priors that got keyframes since its last solve. Rethrows an error of the back-end thread. */
  void finish();

  /** The pose graph of a map as the back-end would solve it now (for pose_graph.g2o). */
  PoseGraph graph(int map) const;
  BackendStats stats() const;
  /** A map's SLAM-to-ENU alignment as last solved (none before its first solve with priors). */
  std::optional<core::Sim3> alignment(int map) const;
  /** Solve time of the solves that had ENU (appearance) priors, ms. */
  double msEnuSolves() const;

  // ConstraintSink: loops and gravity from other sources; GPS position priors in a map's world
  // frame (GPS assistance) are not taken: the back-end builds its GPS priors in ENU from the
  // keyframes' own fixes and estimates the alignment itself.
  map::ConstraintResult addPositionPriors(int map, const std::vector<map::PositionPrior>& p) override;
  map::ConstraintResult removePositionPriors(int map, const std::vector<long>& k) override;
  map::ConstraintResult addGravityPriors(int map, const std::vector<map::GravityPrior>& p) override;
  map::ConstraintResult addLoops(int map, const std::vector<map::LoopConstraint>& l) override;
  /** Appearance-map positions: priors in ENU through the map's alignment (the batch's guess
   * until the map has one); a solve at the next keyframe when the batch asks for it. */
  map::ConstraintResult addEnuPriors(int map, const map::EnuPriorBatch& batch) override;

 private:
  struct KeyFrameInfo {
    double time_s = 0;
    std::optional<gnss::EnuFix> gps;
  };
  struct MapState {
    std::map<long, KeyFrameInfo> keyframes;
    std::vector<map::LoopConstraint> loops;
    std::map<long, map::GravityPrior> gravity;
    std::map<long, map::PositionPrior> world_priors;  ///< non-GPS sources
    std::map<long, map::EnuPrior> enu_priors;         ///< appearance maps
    std::optional<core::Sim3> enu_guess;              ///< their source's alignment, until the map has one
    double odometry_weight = 1.0;                     ///< lambda_2 once the map has ENU priors
    bool enu_scale = false;                           ///< ... and its alignment's scale free
    bool solve_requested = false;
    std::optional<core::Sim3> alignment;
    int since_solve = 0;
  };
  void handle(const map::Event& event);
  void keyFrameInserted(const map::Event& event);
  /** Builds the graph of `map` (read lock held by the caller through `m`). */
  PoseGraph buildGraph(const map::Map& m, const MapState& state, std::optional<core::Sim3>* alignment) const;
  void optimise(int map, const std::string& reason, long at_keyframe, const std::optional<LoopCandidateRecord>& loop);
  size_t fuseLoop(int map, const LoopCandidateRecord& loop);
  MapState& state(int map);
  GraphOptions options(bool monocular) const;

  BackendParams params_;
  LoopClosingParams loop_params_;
  map::Atlas& atlas_;
  map::Camera camera_;
  const features::OrbExtractor& orb_;
  double far_disparity_weight_ = 1.0;  ///< global BA: as the tracker ([tracking] far_disparity_weight)
  Eigen::Vector3d antenna_camera_ = Eigen::Vector3d::Zero();
  bool use_gps_ = false;
  /** Guards states_ and stats_: held to read or update them, not while a graph is solved (the
   * constraint sinks are called from other threads). */
  mutable std::mutex mutex_;
  std::map<int, MapState> states_;
  std::map<int, std::unique_ptr<LoopDetector>> detectors_;  ///< used by the handling thread only
  BackendStats stats_;
  bool threaded_ = false, finished_ = false;
  // Threaded mode: events without their images, unbounded (the dispatcher must never wait for
  // the back-end, which may itself wait for the dispatcher while applying a correction).
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<map::Event> queue_;
  bool closing_ = false;
  std::thread worker_;
  std::exception_ptr worker_error_;
};

}  // namespace orbis::backend
