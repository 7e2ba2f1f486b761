#include "orbis/multiagent/LidarLinks.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "orbis/core/Stats.h"
#include "orbis/mapping/Cloud.h"
#include "orbis/mapping/Icp.h"

namespace orbis::multiagent {

nlohmann::json LidarLinkStats::json() const {
  return {{"proposed", proposed},     {"proposed_between_agents", between_attempts.size()},
          {"accepted", accepted},     {"between_agents", between_agents},
          {"same_agent", same_agent}, {"icp_failed", icp_failed},
          {"few_inliers", few_inliers}, {"degenerate", degenerate},
          {"gated", gated},           {"sequential_proposed", sequential_proposed},
          {"sequential", sequential}, {"ms", ms}};
}

std::vector<LidarLink> lidarLinks(const std::map<int, std::vector<pipeline::AnchoredScan>>& scans,
                                  const std::function<std::optional<Eigen::Isometry3d>(long)>& T_wc_of, const MultiAgentParams& p,
                                  LidarLinkStats& stats) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<LidarLink> out;
  // Every scan's sensor pose in the shared world now (nullopt: its keyframe is not in the graph).
  std::map<int, std::vector<std::optional<Eigen::Isometry3d>>> pose;
  for (const auto& [agent, list] : scans)
    for (const auto& sc : list) {
      const auto T = T_wc_of(sc.keyframe);
      pose[agent].push_back(T ? std::optional<Eigen::Isometry3d>(*T * sc.T_keyframe_sensor) : std::nullopt);
    }
  // A scan with lidar_submap_scans of its agent's scans on either side (same map), placed by the
  // current poses, in its own sensor frame.
  auto submap = [&](int agent, size_t i) {
    const auto& list = scans.at(agent);
    const auto& P = pose.at(agent);
    mapping::PointCloud c;
    const Eigen::Isometry3d T_i_w = P[i]->inverse();
    const size_t n = static_cast<size_t>(std::max(0, p.lidar_submap_scans));
    const size_t lo = i >= n ? i - n : 0;
    const size_t hi = std::min(list.size() - 1, i + n);
    for (size_t k = lo; k <= hi; ++k) {
      if (!P[k] || list[k].map != list[i].map) continue;
      const Eigen::Isometry3f T = (T_i_w * *P[k]).cast<float>();
      for (const auto& x : list[k].points) c.xyz.push_back(T * x);
    }
    return mapping::voxelDownsample(c, p.lidar_voxel_m).xyz;
  };
  mapping::IcpParams icp;
  icp.max_correspondence_start_m = p.lidar_icp_start_m;
  icp.max_correspondence_end_m = p.lidar_icp_end_m;
  // Registers scan j of agent `other` onto scan i of `agent`; an accepted link joins `out`.
  auto tryLink = [&](int agent, size_t i, int other, size_t j, bool sequential) {
    const auto& list = scans.at(agent);
    const auto& olist = scans.at(other);
    const auto& Pi = *pose.at(agent)[i];
    const auto& Pj = *pose.at(other)[j];
    ++stats.proposed;
    if (sequential) ++stats.sequential_proposed;
    LidarAttempt* attempt = nullptr;
    if (other != agent) {
      stats.between_attempts.push_back({agent, other, Pi.translation(), false});
      attempt = &stats.between_attempts.back();
    }
    const auto target = submap(agent, i);
    const auto source = submap(other, j);
    const Eigen::Isometry3d initial = Pi.inverse() * Pj;  // scan j's sensor in scan i's
    const mapping::IcpResult r = mapping::icpPointToPlane(source, target, initial, icp);
    if (!r.valid) {
      ++stats.icp_failed;
      return;
    }
    if (r.inlier_fraction < p.lidar_min_inliers) {
      ++stats.few_inliers;
      return;
    }
    if (r.translation_conditioning < p.lidar_min_conditioning) {
      ++stats.degenerate;
      return;
    }
    const Eigen::Isometry3d d = initial.inverse() * r.T_target_source;
    const double dm = d.translation().norm(), ddeg = Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI;
    if (dm > p.lidar_gate_m || ddeg > p.lidar_gate_deg) {
      ++stats.gated;
      return;
    }
    LidarLink l;
    l.agent_from = agent;
    l.agent_to = other;
    l.from = list[i].keyframe;
    l.to = olist[j].keyframe;
    l.time_from_s = list[i].time_s;
    l.time_to_s = olist[j].time_s;
    l.T_from_to = list[i].T_keyframe_sensor * r.T_target_source * olist[j].T_keyframe_sensor.inverse();
    l.inlier_fraction = r.inlier_fraction;
    l.conditioning = r.translation_conditioning;
    l.rmse_m = r.rmse_m;
    l.correction_m = dm;
    l.correction_deg = ddeg;
    l.sequential = sequential;
    out.push_back(l);
    if (attempt) attempt->accepted = true;
    ++stats.accepted;
    ++(sequential ? stats.sequential : other == agent ? stats.same_agent : stats.between_agents);
  };
  for (const auto& [agent, list] : scans) {
    const auto& P = pose.at(agent);
    std::optional<Eigen::Vector3d> last_query;
    for (size_t i = 0; i < list.size(); ++i) {
      if (!P[i]) continue;
      const Eigen::Vector3d c = P[i]->translation();
      if (last_query && (c - *last_query).norm() < p.lidar_link_spacing_m) continue;
      bool attempted = false;
      for (const auto& [other, olist] : scans) {
        if (other < agent) continue;
        // The nearest scan of that agent within the radius (the same agent: only older revisits).
        const auto& OP = pose.at(other);
        double best = p.lidar_link_radius_m;
        size_t best_j = std::numeric_limits<size_t>::max();
        for (size_t j = 0; j < olist.size(); ++j) {
          if (!OP[j]) continue;
          if (other == agent && !(list[i].time_s - olist[j].time_s >= p.lidar_min_time_gap_s)) continue;
          const double d = (OP[j]->translation() - c).norm();
          if (d < best) best = d, best_j = j;
        }
        if (best_j == std::numeric_limits<size_t>::max()) continue;
        attempted = true;
        tryLink(agent, i, other, best_j, false);
      }
      if (attempted) last_query = c;
    }
  }
  // Sequential links: a chain along each agent's travel (same map), one link per
  // lidar_sequential_m of it, measured on the current poses.
  if (p.lidar_sequential_m > 0)
    for (const auto& [agent, list] : scans) {
      const auto& P = pose.at(agent);
      size_t i = 0;
      while (i < list.size() && !P[i]) ++i;
      while (i < list.size()) {
        double travel = 0;
        size_t prev = i, next = list.size();
        for (size_t j = i + 1; j < list.size(); ++j) {
          if (!P[j]) continue;
          if (list[j].map != list[i].map) {  // a new map: the chain starts again there
            next = j;
            break;
          }
          travel += (P[j]->translation() - P[prev]->translation()).norm();
          prev = j;
          if (travel >= p.lidar_sequential_m) {
            tryLink(agent, i, agent, j, true);
            next = j;
            break;
          }
        }
        i = next;
      }
    }
  stats.ms += core::msSince(t0);
  return out;
}

}  // namespace orbis::multiagent
