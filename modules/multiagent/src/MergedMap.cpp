#include "orbis/multiagent/MergedMap.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "orbis/core/Error.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"

namespace orbis::multiagent {

nlohmann::json MergedMapStats::json() const {
  return {{"keyframes", keyframes},
          {"points_copied", points_copied},
          {"points", points},
          {"fused", fused},
          {"keyframe_pairs_fused", keyframe_pairs},
          {"covisibility_links", covisibility_links},
          {"covisibility_links_across_agents", covisibility_across}};
}

MergedMapStats buildMergedMap(const std::vector<MergedMapPart>& parts, const map::Camera& camera, const features::OrbExtractor& orb,
                              const MultiAgentParams& params, map::Atlas& out, int& map_id) {
  MergedMapStats st;
  map_id = out.createMap();
  auto w = out.write(map_id);
  map::Map& m = *w;
  // Copy: keyframes (features, stereo, bag of words, poses), then every good point with its
  // observations of good keyframes; the part each new keyframe came from.
  std::map<long, size_t> part_of;
  std::vector<std::vector<long>> keyframes_of(parts.size());
  for (size_t k = 0; k < parts.size(); ++k) {
    const map::Map& src = *parts[k].map;
    std::map<long, long> new_id;
    for (const auto& [id, kf] : src.keyframes()) {
      if (kf.bad) continue;
      map::Frame f = kf.asFrame();
      f.map_points.assign(f.size(), -1);
      // Each agent's stereo as its own run corrected it: no disparity shift between parts.
      f.disparity_offset_px = m.keyframes().empty() ? src.disparityOffset() : m.disparityOffset();
      const long nid = m.addKeyFrame(f);
      // What asFrame() leaves out: the close-stereo flags, the bag of words, the priors.
      map::KeyFrame& nk = m.keyframe(nid);
      nk.close = kf.close;
      nk.bow = kf.bow;
      nk.fv = kf.fv;
      nk.has_position_prior = kf.has_position_prior;
      nk.prior_position = kf.prior_position;
      nk.prior_lever = kf.prior_lever;
      nk.prior_sigma = kf.prior_sigma;
      nk.has_gravity_prior = kf.has_gravity_prior;
      nk.prior_down_camera = kf.prior_down_camera;
      nk.prior_gravity_sigma_rad = kf.prior_gravity_sigma_rad;
      nk.announced = true;
      new_id[id] = nid;
      part_of[nid] = k;
      keyframes_of[k].push_back(nid);
    }
    for (const auto& [pid, p] : src.points()) {
      if (p.bad) continue;
      long ref = -1;
      int ref_kp = -1;
      std::vector<std::pair<long, int>> obs;
      for (const auto& [kf, idx] : p.observations) {
        auto it = new_id.find(kf);
        if (it == new_id.end()) continue;
        obs.emplace_back(it->second, idx);
        if (kf == p.reference_keyframe || ref < 0) ref = it->second, ref_kp = idx;
      }
      if (obs.empty()) continue;
      const long np = m.addMapPoint(p.position, ref, ref_kp);
      for (const auto& [kf, idx] : obs)
        if (kf != ref) m.addObservation(np, kf, idx);
      map::MapPoint& q = m.point(np);
      q.descriptor = p.descriptor.clone();
      q.normal = p.normal;
      q.min_distance = p.min_distance;
      q.max_distance = p.max_distance;
      q.visible = p.visible;
      q.found = p.found;
      ++st.points_copied;
    }
  }
  st.keyframes = part_of.size();
  // Fuse across agents: each keyframe of part k against the nearest keyframes of the parts before
  // it (cameras close, looking alike), both ways, as the local mapper fuses a new keyframe.
  const std::vector<double> inv_sigma2 = tracking::inverseLevelSigma2(orb);
  const double cos_max = std::cos(params.fuse_angle_deg * M_PI / 180);
  auto axis = [&](long kf) { return Eigen::Vector3d(m.keyFramePose(kf).inverse().linear().col(2)); };
  for (size_t k = 1; k < parts.size(); ++k) {
    for (long kb : keyframes_of[k]) {
      const Eigen::Vector3d cb = m.keyframe(kb).centre(), ab = axis(kb);
      std::vector<std::pair<double, long>> near;
      for (size_t j = 0; j < k; ++j)
        for (long ka : keyframes_of[j]) {
          const double d = (m.keyframe(ka).centre() - cb).norm();
          if (d <= params.fuse_radius_m && axis(ka).dot(ab) >= cos_max) near.emplace_back(d, ka);
        }
      std::sort(near.begin(), near.end());
      if (near.size() > static_cast<size_t>(params.fuse_neighbours)) near.resize(static_cast<size_t>(params.fuse_neighbours));
      std::vector<long> targets;
      for (const auto& [d, ka] : near) targets.push_back(ka);
      if (targets.empty()) continue;
      st.keyframe_pairs += targets.size();
      for (long ka : targets) st.fused += static_cast<size_t>(tracking::fuse(ka, m.pointsOf({kb}), m, camera, orb, inv_sigma2));
      st.fused += static_cast<size_t>(tracking::fuse(kb, m.pointsOf(targets), m, camera, orb, inv_sigma2));
    }
  }
  // Points and the graph from the shared observations (the first keyframe stays the root).
  for (const auto& [pid, p] : m.points())
    if (!p.bad) m.updatePoint(pid, orb);
  for (const auto& [id, kf] : m.keyframes()) m.updateConnections(id);
  // The spanning tree: each keyframe's parent is its strongest covisible keyframe among those
  // before it (part 0 first, each part in time order), so it stays a tree; a keyframe with no
  // covisible one before it (a part's first, not welded) hangs on the nearest earlier one.
  std::vector<long> ids;
  for (const auto& [id, kf] : m.keyframes()) ids.push_back(id);
  for (size_t i = 0; i < ids.size(); ++i) {
    map::KeyFrame& kf = m.keyframe(ids[i]);
    kf.parent = -1;
    if (i == 0) continue;
    int best = 0;
    for (const auto& [other, n] : kf.covisibility)
      if (other < ids[i] && n > best) best = n, kf.parent = other;
    if (kf.parent >= 0) continue;
    double nearest = INFINITY;
    for (size_t j = 0; j < i; ++j) {
      const double d = (m.keyframe(ids[j]).centre() - kf.centre()).norm();
      if (d < nearest) nearest = d, kf.parent = ids[j];
    }
  }
  for (const auto& [id, kf] : m.keyframes()) {
    m.addToDatabase(id);
    for (const auto& [other, n] : kf.covisibility) {
      if (other < id) continue;
      ++st.covisibility_links;
      if (part_of[other] != part_of[id]) ++st.covisibility_across;
    }
  }
  st.points = m.goodPoints();
  m.bumpGeneration();
  return st;
}

}  // namespace orbis::multiagent
