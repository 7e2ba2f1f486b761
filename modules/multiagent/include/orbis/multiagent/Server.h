/** \file Server.h
 * The multi-agent run (CALC-CSLAM): several logs, each an agent with its own SLAM system
 * (tracker, local mapper, back-end for its own loops) and its own range of map ids, processed
 * interleaved in time order as a server receiving from its clients would; the LoopServer
 * watches every agent's keyframes for inter-map loops and merges maps.
 *
 * Merging: a verified inter-map loop gives the transform between the two maps' world frames;
 * once `consistency` loops between the same two maps agree on it, the smaller map (by
 * keyframes, with every map merged into it before) is moved into the larger one's frame by a
 * whole-map correction through its own Atlas (its tracker re-anchors and goes on in the merged
 * frame). Later loops between merged maps become edges of the merged pose graph, which is solved
 * at the end and applied to each map as a keyframe correction. The maps stay in their agents'
 * Atlases: map points are not fused across agents and no agent tracks against another's points
 * (see doc/multiagent.md).
 */
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "orbis/backend/Backend.h"
#include "orbis/map/Atlas.h"
#include "orbis/multiagent/HolisticIndex.h"
#include "orbis/multiagent/InterMapMatcher.h"
#include "orbis/multiagent/MultiAgentParams.h"
#include "orbis/pipeline/LogSession.h"
#include "orbis/pipeline/Run.h"

namespace orbis::multiagent {

/** Map ids of agent k start at k x kAgentMapStride. */
constexpr int kAgentMapStride = 1000;

/** One inter-map candidate that was verified (or refused before), for summary.json. */
struct CandidateRecord {
  int query_agent = -1, query_map = -1, match_agent = -1, match_map = -1;
  long query = -1, match = -1;
  double query_time_s = 0, match_time_s = 0;
  double cosine = 0, bow_score = 0;
  double z = 0;      ///< holistic: the cosine's standard score (0: not computed)
  double score = 0;  ///< the ranking score: the cosine, the centred cosine ([multiagent] centred) or the bag-of-words score
  int orb_matches = 0, inliers = 0;
  double correction_m = -1, correction_deg = -1;  ///< loops between merged maps: disagreement with the merged poses
  std::string verdict;
};

struct MergeRecord {
  double time_s = 0;  ///< the query keyframe's time
  int into_map = -1, moved_map = -1;  ///< the larger group's root map, and each map moved (one record per moved map)
  int into_agent = -1, moved_agent = -1;
  size_t moved_keyframes = 0;
  Eigen::Isometry3d T_into_moved = Eigen::Isometry3d::Identity();
  size_t loop = 0;  ///< index in the candidate records
  bool undone = false;  ///< undone at the end by the LiDAR check of the merge ([multiagent] undo_suspect_merges)
};

/** Used on one thread: every agent's events are delivered sequentially (runAgents keeps SLAM
 * sequential); a merge applies a correction to another agent's Atlas from inside a callback. */
class LoopServer {
 public:
  LoopServer(const MultiAgentParams& params, const backend::BackendParams& backend);
  /** Registers agent `agent`'s Atlas (before its first map starts). */
  void addAgent(int agent, const std::string& name, map::Atlas& atlas, const map::Camera& camera, double scale_factor);
  /** Every event of agent `agent`'s Atlas (its subscriber). */
  void onEvent(int agent, const map::Event& e);
  /** Agent `agent`'s LiDAR scans for the LiDAR links of the merged pose graph (before finish()). */
  void setLidarScans(int agent, std::vector<pipeline::AnchoredScan> scans) { lidar_[agent] = std::move(scans); }
  /** The merged pose graph of each group of merged maps, solved and applied (after every
   * agent's SLAM system has finished): the inter-map loops and, with `lidar_links`, the LiDAR
   * links of the group's scans (LidarLinks.h). */
  void finish();

  /** The group (root map id) a map belongs to. */
  int groupOf(int map) const;
  const std::vector<CandidateRecord>& candidates() const { return records_; }
  const std::vector<MergeRecord>& merges() const { return merges_; }
  /** Merges that stand (not undone by the LiDAR check). */
  size_t mergesKept() const;
  /** Candidates whose verdict is one of the "accepted (...)" ones (merge, loop edge, waiting). */
  size_t acceptedCandidates() const;
  nlohmann::json json() const;
  /** keyframes_merged.csv: every keyframe of every agent with its map, group and pose. */
  void writeKeyFrames(const std::string& path) const;
  /** intermap_loops.csv: the candidate records. */
  void writeCandidates(const std::string& path) const;

 private:
  struct Agent {
    std::string name;
    map::Atlas* atlas = nullptr;
    map::Camera camera;
    double scale_factor = 1.2;
  };
  struct Edge {
    long from = -1, to = -1;  ///< query keyframe, match keyframe
    Eigen::Isometry3d T_from_to;
  };
  struct Estimate {
    long query = -1;
    Eigen::Isometry3d T;  ///< world of the lower root map <- world of the higher
    size_t record = 0;
  };
  void keyFrameInserted(int agent, const map::Event& e);
  void handleAccepted(size_t record, const Eigen::Isometry3d& T_q_c);
  void merge(int root_a, int root_b, const Eigen::Isometry3d& T_a_b, size_t record, double time_s);
  /** Undoes the merge that formed group `root` (the moved map back to its own frame, the loops
   * between the two dropped); "" when done, else why not. */
  std::string undoMerge(int root);
  int root(int map) const;
  size_t groupKeyFrames(int root) const;
  map::Atlas& atlasOf(int map) const;
  Eigen::Isometry3d poseOf(int map, long keyframe) const;  ///< T_cw now

  MultiAgentParams params_;
  backend::BackendParams backend_;
  appearance::DescriptorSpec spec_;
  std::map<int, Agent> agents_;
  std::map<int, int> map_agent_;
  mutable std::map<int, int> parent_;
  HolisticIndex index_;
  std::vector<CandidateRecord> records_;
  std::vector<MergeRecord> merges_;
  std::vector<Edge> edges_;
  std::map<int, std::vector<pipeline::AnchoredScan>> lidar_;
  std::map<std::pair<int, int>, std::vector<Estimate>> estimates_;
  // Statistics.
  size_t queries_ = 0, early_exits_ = 0, verifications_ = 0, accepted_ = 0, out_of_reach_ = 0;
  double ms_descriptor_ = 0, ms_search_ = 0, ms_matching_ = 0, ms_ransac_ = 0;
  nlohmann::json joint_;
};

struct AgentRun {
  std::string name, rawlog, out_dir;
  pipeline::RunSummary summary;
  std::string error;  ///< the input error that ended this agent's log early ("" when none)
};

struct MultiRunSummary {
  std::vector<AgentRun> agents;
  size_t frames = 0, tracked = 0, keyframes = 0, merges = 0, loops = 0;
  nlohmann::json json;
};

/** Runs every log as an agent into `out_dir/agents/<name>/` (each folder as `orbis run` writes
 * it, in the merged frame once merged), plus `out_dir/summary.json` (agents, every inter-map
 * candidate with its scores and verdict, each merge and its time, the joint solve, timings),
 * keyframes_merged.csv and intermap_loops.csv. `threads` > 1 is clamped to 1 (each agent's log
 * is read ahead; SLAM stays sequential, so runs are deterministic). An agent's input error ends
 * that agent only; after every output is written it is thrown as one core::InputError naming
 * each failed log. */
MultiRunSummary runAgents(const pipeline::RunConfig& config, const MultiAgentParams& params, const std::vector<std::string>& logs,
                          const std::string& out_dir, const std::atomic<bool>* stop = nullptr,
                          const std::function<void(size_t, size_t)>& progress = {}, int threads = 1);

}  // namespace orbis::multiagent
