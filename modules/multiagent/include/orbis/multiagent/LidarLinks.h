/** \file LidarLinks.h
 * LiDAR links of the merged pose graph (RTAB-Map's proximity detection refined by ICP): once two
 * agents share a frame, their LiDAR scans whose sensors lie near each other in it are registered
 * by point-to-plane ICP and become loop edges between the scans' keyframes. A spinning LiDAR sees
 * a street the same way in both directions of travel, where the forward cameras of two vehicles
 * passing each other see nothing in common; an agent's own revisits (older than
 * `lidar_min_time_gap_s`) are linked too.
 */
#pragma once

#include <Eigen/Geometry>

#include <functional>
#include <map>
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

#include "orbis/multiagent/MultiAgentParams.h"
#include "orbis/pipeline/LogSession.h"

namespace orbis::multiagent {

struct LidarLink {
  int agent_from = -1, agent_to = -1;
  long from = -1, to = -1;  ///< keyframes the two scans are tied to
  double time_from_s = 0, time_to_s = 0;
  Eigen::Isometry3d T_from_to = Eigen::Isometry3d::Identity();  ///< keyframe `to`'s camera in keyframe `from`'s
  double inlier_fraction = 0, conditioning = 0, rmse_m = 0;
  double correction_m = 0, correction_deg = 0;  ///< ICP against the poses it started from
  bool sequential = false;  ///< one agent's scan and its own scan lidar_sequential_m further on
  /** "sequential", "revisit" (one agent's own, lidar_min_time_gap_s apart) or "between agents"
   * (summary.json's `kind` of a link). */
  const char* kind() const { return sequential ? "sequential" : agent_from == agent_to ? "revisit" : "between agents"; }
};

/** One pair of two agents' scans that was registered (accepted or not): what checks a merge. */
struct LidarAttempt {
  int agent_from = -1, agent_to = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< the querying scan's sensor, shared world
  bool accepted = false;
};

struct LidarLinkStats {
  size_t proposed = 0, accepted = 0, between_agents = 0, same_agent = 0;  ///< same_agent: revisits
  size_t sequential_proposed = 0, sequential = 0;
  std::vector<LidarAttempt> between_attempts;  ///< every pair of two agents tried, in order
  size_t icp_failed = 0, few_inliers = 0, degenerate = 0, gated = 0;
  double ms = 0;
  nlohmann::json json() const;
};

/** Scans of each agent (time order), the current pose (T_wc, camera in the shared world) of any
 * keyframe (nullopt: not in the graph); returns the accepted links (deterministic). Agent X's
 * scans, one per `lidar_link_spacing_m` of its travel, are paired with the nearest scan of each
 * agent after X within `lidar_link_radius_m`, and with X's own nearest one at least
 * `lidar_min_time_gap_s` older; and, where `lidar_sequential_m` > 0, each agent's scans in a chain
 * along its travel, each with its own first scan of the same map that lies `lidar_sequential_m`
 * of travel further on. Each scan is registered as a submap: itself and `lidar_submap_scans` of
 * its agent's scans on either side, placed by the current poses. */
std::vector<LidarLink> lidarLinks(const std::map<int, std::vector<pipeline::AnchoredScan>>& scans,
                                  const std::function<std::optional<Eigen::Isometry3d>(long keyframe)>& T_wc_of, const MultiAgentParams& params,
                                  LidarLinkStats& stats);

}  // namespace orbis::multiagent
