#include "orbis/multiagent/Server.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include "orbis/appearance/Descriptor.h"
#include "orbis/backend/PoseGraph.h"
#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Process.h"
#include "orbis/core/Stats.h"
#include "orbis/mapping/MapBuilder.h"
#include "orbis/multiagent/LidarLinks.h"
#include "orbis/multiagent/MergedMap.h"
#include "orbis/pipeline/MapFile.h"
#include "orbis/pipeline/LogSession.h"
#include "orbis/pipeline/Outputs.h"
#include "orbis/pipeline/SlamSystem.h"

namespace fs = std::filesystem;

namespace orbis::multiagent {

using core::msSince;

namespace {
constexpr double kDeg = M_PI / 180.0;

double angleDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() / kDeg; }

nlohmann::json poseJson(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  return {{"t", {T.translation().x(), T.translation().y(), T.translation().z()}}, {"q_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}
}  // namespace

LoopServer::LoopServer(const MultiAgentParams& params, const backend::BackendParams& backend)
    : params_(params), backend_(backend), spec_(appearance::resolveDescriptor(params.spec())) {}  // an onnx model loaded and checked now

void LoopServer::addAgent(int agent, const std::string& name, map::Atlas& atlas, const map::Camera& camera, double scale_factor) {
  agents_[agent] = {name, &atlas, camera, scale_factor};
}

int LoopServer::root(int map) const {
  auto it = parent_.find(map);
  if (it == parent_.end()) return map;
  int r = root(it->second);
  it->second = r;
  return r;
}

int LoopServer::groupOf(int map) const { return root(map); }

map::Atlas& LoopServer::atlasOf(int map) const { return *agents_.at(map_agent_.at(map)).atlas; }

Eigen::Isometry3d LoopServer::poseOf(int map, long keyframe) const { return atlasOf(map).read(map)->keyFramePose(keyframe); }

size_t LoopServer::groupKeyFrames(int r) const {
  size_t n = 0;
  for (const auto& [m, a] : map_agent_)
    if (root(m) == r) n += atlasOf(m).read(m)->keyframes().size();
  return n;
}

void LoopServer::onEvent(int agent, const map::Event& e) {
  if (e.kind == map::EventKind::MapStarted) {
    map_agent_[e.map] = agent;
    return;
  }
  if (e.kind == map::EventKind::KeyFrameInserted && !e.keyframes.empty() && !e.left.empty()) keyFrameInserted(agent, e);
}

void LoopServer::keyFrameInserted(int agent, const map::Event& e) {
  map_agent_.emplace(e.map, agent);
  const long id = e.keyframes.front().id;
  const auto t0 = std::chrono::steady_clock::now();
  IndexEntry entry;
  entry.agent = agent;
  entry.map = e.map;
  entry.keyframe = id;
  entry.time_s = e.keyframes.front().time_s;
  entry.descriptor = appearance::describeImage(e.left, spec_);
  {
    const auto m = atlasOf(e.map).read(e.map);
    if (m->hasKeyFrame(id)) entry.bow = m->keyframe(id).bow;
  }
  ms_descriptor_ += msSince(t0);
  ++queries_;
  // Candidates from the other maps: holistic (with the early exit) or bag of words.
  const auto t1 = std::chrono::steady_clock::now();
  // With the reach check every candidate is ranked, so that one out of reach gives its place to the next.
  const size_t n_verify = static_cast<size_t>(params_.candidates);
  const size_t n_rank = params_.reach_check ? std::numeric_limits<size_t>::max() : n_verify;
  std::vector<Candidate> ranked;
  if (params_.detector == "holistic") {
    if (params_.centred && index_.meanCount() >= static_cast<size_t>(params_.centred_min_keyframes))
      ranked = index_.byCentredCosine(entry.descriptor, e.map, params_.min_centred_cosine, n_rank);
    else
      ranked = index_.byCosine(entry.descriptor, e.map, params_.min_cosine, n_rank, nullptr, {params_.min_z, static_cast<size_t>(params_.z_min_keyframes)});
    if (ranked.empty()) ++early_exits_;
  } else {
    ranked = index_.byBow(entry.bow, entry.descriptor, e.map, params_.bow_min_score, n_rank);
  }
  auto record = [&](const Candidate& c) {
    const IndexEntry& other = index_.entries()[c.entry];
    CandidateRecord r;
    r.query_agent = agent;
    r.query_map = e.map;
    r.query = id;
    r.query_time_s = entry.time_s;
    r.match_agent = other.agent;
    r.match_map = other.map;
    r.match = other.keyframe;
    r.match_time_s = other.time_s;
    r.cosine = c.cosine;
    r.z = c.z;
    r.score = c.score;
    if (!entry.bow.empty() && !other.bow.empty()) r.bow_score = features::Vocabulary::score(entry.bow, other.bow);
    return r;
  };
  // The reach check: between maps merged already, a candidate whose camera is farther from the
  // query's, in the merged frame, than two max_depth_m (the verification's points are within
  // max_depth_m of both cameras) plus loop_gate_m cannot give a loop the gate accepts.
  const double reach_m = 2 * params_.max_depth_m + params_.loop_gate_m;
  // Nor can one whose view shares no point with the query's (viewsCanShare).
  auto poseOf = [&](int m, long kf) -> std::optional<Eigen::Isometry3d> {
    const auto mr = atlasOf(m).read(m);
    if (!mr->hasKeyFrame(kf)) return std::nullopt;
    return mr->keyFramePose(kf).inverse();
  };
  std::vector<Candidate> candidates;
  const auto query_pose = params_.reach_check ? poseOf(e.map, id) : std::nullopt;
  for (size_t k = 0; k < ranked.size() && candidates.size() < n_verify; ++k) {
    const IndexEntry& other = index_.entries()[ranked[k].entry];
    if (query_pose && root(other.map) == root(e.map)) {
      const auto c = poseOf(other.map, other.keyframe);
      const char* why = nullptr;
      if (c && (c->translation() - query_pose->translation()).norm() > reach_m)
        why = "out of reach in the merged frame";
      else if (c && params_.reach_view_angle_deg > 0 &&
               !viewsCanShare(*query_pose, agents_.at(agent).camera, *c, agents_.at(other.agent).camera, params_.max_depth_m,
                              params_.reach_view_angle_deg, params_.loop_gate_m, params_.loop_gate_deg))
        why = "no view in common in the merged frame";
      if (why) {
        if (k < n_verify) {  // counted and recorded where it would have been matched without the check
          ++out_of_reach_;
          records_.push_back(record(ranked[k]));
          records_.back().verdict = why;
        }
        continue;
      }
    }
    candidates.push_back(ranked[k]);
  }
  ms_search_ += msSince(t1);
  // Verification of each, best first; the best accepted one (most inliers) is used.
  std::optional<size_t> chosen;
  Eigen::Isometry3d chosen_T = Eigen::Isometry3d::Identity();
  for (const auto& c : candidates) {
    const IndexEntry& other = index_.entries()[c.entry];
    CandidateRecord r = record(c);
    Verification v;
    {
      const auto mq = atlasOf(e.map).read(e.map);
      std::optional<map::Atlas::Reader> mc;
      if (other.map != e.map) mc.emplace(atlasOf(other.map).read(other.map));
      const map::Map& cm = mc ? **mc : *mq;
      if (!mq->hasKeyFrame(id) || !cm.hasKeyFrame(other.keyframe) || mq->keyframe(id).bad || cm.keyframe(other.keyframe).bad) {
        r.verdict = "keyframe culled";
        records_.push_back(r);
        continue;
      }
      KeyFrameView q{&mq->keyframe(id), agents_.at(agent).camera};
      KeyFrameView k{&cm.keyframe(other.keyframe), agents_.at(other.agent).camera};
      ++verifications_;
      // Between maps already merged the gate checks the loop against the merged poses too.
      MultiAgentParams vp = params_;
      if (root(e.map) == root(other.map)) vp.min_inliers = params_.loop_edge_min_inliers;
      v = verifyPair(q, k, vp, agents_.at(agent).scale_factor,
                     static_cast<unsigned>(params_.seed) * 2654435761u + static_cast<unsigned>(map::localIndex(id)));
    }
    ms_matching_ += v.ms_matching;
    ms_ransac_ += v.ms_ransac;
    r.orb_matches = v.orb_matches;
    r.inliers = v.ransac_inliers;
    r.verdict = v.verdict;
    records_.push_back(r);
    if (v.accepted) records_.back().verdict = "verified (not the best of its keyframe)";  // the chosen one is renamed below
    if (v.accepted && (!chosen || r.inliers > records_[*chosen].inliers)) {
      chosen = records_.size() - 1;
      chosen_T = v.T_query_candidate;
    }
  }
  index_.add(std::move(entry));
  if (chosen) {
    ++accepted_;
    handleAccepted(*chosen, chosen_T);
  }
}

void LoopServer::handleAccepted(size_t record, const Eigen::Isometry3d& T_q_c) {
  CandidateRecord& r = records_[record];
  const Eigen::Isometry3d Tq = poseOf(r.query_map, r.query), Tc = poseOf(r.match_map, r.match);
  const int rq = root(r.query_map), rc = root(r.match_map);
  if (rq == rc) {
    // Both maps share a frame already: a loop edge of the merged graph, when the merged poses
    // agree with it well enough (a wrong loop would bend both maps).
    const Eigen::Isometry3d predicted = Tq * Tc.inverse();  // candidate camera in the query camera, now
    const Eigen::Isometry3d diff = predicted.inverse() * T_q_c;
    r.correction_m = diff.translation().norm();
    r.correction_deg = angleDeg(diff.linear());
    if (r.correction_m > params_.loop_gate_m || r.correction_deg > params_.loop_gate_deg) {
      r.verdict = "inconsistent with the merged poses";
      return;
    }
    r.verdict = "accepted (loop edge)";
    edges_.push_back({r.query, r.match, T_q_c});
    return;
  }
  // The query map's world from the match map's: x_wq = Tq^-1 T_q_c Tc x_wc.
  Eigen::Isometry3d T_wq_wc = Tq.inverse() * T_q_c * Tc;
  // Estimates between the two groups, stored as lower root <- higher root.
  const int lo = std::min(rq, rc), hi = std::max(rq, rc);
  const Eigen::Isometry3d T_lo_hi = rq == lo ? T_wq_wc : T_wq_wc.inverse();
  auto& list = estimates_[{lo, hi}];
  int agreeing = 1;
  for (const auto& est : list) {
    if (est.query == r.query) continue;
    const Eigen::Isometry3d d = est.T.inverse() * T_lo_hi;
    if (d.translation().norm() <= params_.consistency_m && angleDeg(d.linear()) <= params_.consistency_deg) ++agreeing;
  }
  list.push_back({r.query, T_lo_hi, record});
  edges_.push_back({r.query, r.match, T_q_c});
  if (agreeing < params_.consistency) {
    r.verdict = "accepted (waiting for consistency " + std::to_string(agreeing) + "/" + std::to_string(params_.consistency) + ")";
    return;
  }
  r.verdict = "accepted (merge)";
  merge(lo, hi, T_lo_hi, record, r.query_time_s);
}

void LoopServer::merge(int lo, int hi, const Eigen::Isometry3d& T_lo_hi, size_t record, double time_s) {
  // The smaller group moves into the larger one's frame.
  const size_t n_lo = groupKeyFrames(lo), n_hi = groupKeyFrames(hi);
  const bool move_hi = n_hi <= n_lo;
  const int into = move_hi ? lo : hi, moved = move_hi ? hi : lo;
  const Eigen::Isometry3d T = move_hi ? T_lo_hi : T_lo_hi.inverse();  // into's world <- moved's world
  std::vector<int> maps;
  for (const auto& [m, a] : map_agent_)
    if (root(m) == moved) maps.push_back(m);
  for (int m : maps) {
    MergeRecord mr;
    mr.time_s = time_s;
    mr.into_map = into;
    mr.moved_map = m;
    mr.into_agent = map_agent_.at(into);
    mr.moved_agent = map_agent_.at(m);
    mr.T_into_moved = T;
    mr.loop = record;
    map::Atlas& atlas = atlasOf(m);
    uint64_t generation = 0;
    {
      const auto r = atlas.read(m);
      generation = r->generation();
      mr.moved_keyframes = r->keyframes().size();
    }
    const auto res = atlas.apply(map::PoseCorrection::wholeMap(m, generation, core::Sim3::fromIsometry(T), "merge"));
    if (!res.applied) throw core::Error("multi-agent merge of map " + std::to_string(m) + " into map " + std::to_string(into) + ": " + res.reason);
    merges_.push_back(mr);
    char line[256];
    std::snprintf(line, sizeof line, "t %.3f s: map %d of agent %s merged into map %d of agent %s (%zu keyframes moved %.2f m, %.1f deg)",
                  time_s, m, agents_.at(mr.moved_agent).name.c_str(), into, agents_.at(mr.into_agent).name.c_str(), mr.moved_keyframes,
                  T.translation().norm(), angleDeg(T.linear()));
    core::logInfo(line);
  }
  parent_[moved] = into;
  // Estimates between other groups and the moved one now refer to the merged group's frame: drop them.
  for (auto it = estimates_.begin(); it != estimates_.end();)
    it = (it->first.first == moved || it->first.second == moved) ? estimates_.erase(it) : std::next(it);
}

void LoopServer::finish() {
  joint_ = nlohmann::json::object();
  joint_["enabled"] = params_.joint_optimisation;
  nlohmann::json groups = nlohmann::json::array();
  std::map<int, std::vector<int>> members;
  for (const auto& [m, a] : map_agent_) members[root(m)].push_back(m);
  // Groups to solve; a merge undone below gives back its two maps as groups of their own.
  std::deque<std::pair<int, std::vector<int>>> work(members.begin(), members.end());
  while (!work.empty()) {
    const auto [r, maps] = work.front();
    work.pop_front();
    nlohmann::json g{{"root_map", r}, {"maps", maps}};
    // Loop edges inside this group.
    std::vector<const Edge*> loops;
    for (const auto& e : edges_)
      if (root(map::mapOf(e.from)) == r && root(map::mapOf(e.to)) == r) loops.push_back(&e);
    g["loop_edges"] = loops.size();
    // LiDAR scans of this group's maps, per agent.
    std::map<int, std::vector<pipeline::AnchoredScan>> scans;
    if (params_.lidar_links)
      for (const auto& [agent, list] : lidar_)
        for (const auto& sc : list)
          if (map_agent_.count(sc.map) && root(sc.map) == r) scans[agent].push_back(sc);
    // A map alone (an agent that met no other, or one whose merge was undone) only for its own
    // LiDAR revisits.
    if (maps.size() < 2 && (!params_.joint_optimisation || scans.empty())) continue;
    if (!params_.joint_optimisation || (loops.empty() && scans.empty())) {
      groups.push_back(g);
      continue;
    }
    std::map<int, std::map<long, Eigen::Isometry3d>> base;
    std::map<int, uint64_t> generation;
    size_t biggest = 0;
    long gauge = -1;
    for (int m : maps) {
      const auto mr = atlasOf(m).read(m);
      generation[m] = mr->generation();
      size_t good = 0;
      long first = -1;
      for (const auto& [id, kf] : mr->keyframes()) {
        if (kf.bad || !kf.T_cw.matrix().allFinite()) continue;
        base[m][id] = kf.T_cw;
        if (first < 0) first = id;
        ++good;
      }
      if (good > biggest) biggest = good, gauge = first;
    }
    auto sigmas = [&](backend::Edge& e, double factor) {
      const double len = e.T_from_to.t.norm();
      e.sigma_rot_rad = factor * (backend_.odometry_sigma_rot_deg + backend_.odometry_sigma_rot_deg_per_m * len) * kDeg;
      e.sigma_trans = factor * (backend_.odometry_sigma_trans_m + backend_.odometry_sigma_trans_ratio * len);
    };
    // The graph from the maps' poses, their odometry and the visual loops, plus `links`; each
    // LiDAR round builds it afresh with the links proposed from the previous round's poses.
    std::map<long, core::Sim3> base_T_wc;
    for (const auto& [m, kfs] : base)
      for (const auto& [id, T] : kfs) base_T_wc[id] = core::Sim3::fromIsometry(T.inverse());
    // `start`: the poses the solve starts from (null: the maps' own).
    auto build = [&](backend::PoseGraph& graph, const std::vector<LidarLink>& links, const backend::PoseGraph* start, size_t& odometry,
                     size_t& used) {
      for (const auto& [id, T] : base_T_wc) graph.addVertex(id, start && start->hasVertex(id) ? start->pose(id) : T, id == gauge);
      odometry = used = 0;
      // Maps held by sequential LiDAR links: their covisibility edges carry the pose source's
      // local scale error many times over (one per shared-point pair, all with the same bias)
      // and would outweigh the LiDAR; their spanning tree stays.
      std::set<int> lidar_held;
      if (params_.lidar_sequential_replaces_covisibility)
        for (const LidarLink& l : links)
          if (l.sequential) lidar_held.insert(map::mapOf(l.from));
      for (int m : maps) {
        const auto mr = atlasOf(m).read(m);
        const bool covisibility = backend_.covisibility_edges && !lidar_held.count(m);
        std::set<std::pair<long, long>> linked;
        auto rel = [&](long a, long b) { return base_T_wc.at(a).inverse() * base_T_wc.at(b); };
        for (const auto& [id, kf] : mr->keyframes()) {
          if (!graph.hasVertex(id)) continue;
          if (kf.parent >= 0 && graph.hasVertex(kf.parent)) {
            backend::Edge e;
            e.from = kf.parent;
            e.to = id;
            e.T_from_to = rel(kf.parent, id);
            e.kind = backend::EdgeKind::Odometry;
            sigmas(e, 1.0);
            graph.addEdge(e);
            linked.insert({std::min(e.from, e.to), std::max(e.from, e.to)});
            ++odometry;
          }
          if (!covisibility) continue;
          for (const auto& [other, shared] : kf.covisibility) {
            if (other <= id || shared < backend_.covisibility_min_points || !graph.hasVertex(other)) continue;
            if (!linked.insert({id, other}).second) continue;
            backend::Edge e;
            e.from = id;
            e.to = other;
            e.T_from_to = rel(id, other);
            e.kind = backend::EdgeKind::Covisibility;
            sigmas(e, std::sqrt(static_cast<double>(backend_.covisibility_min_points) / shared));
            graph.addEdge(e);
            ++odometry;
          }
        }
      }
      for (const Edge* l : loops) {
        if (!graph.hasVertex(l->from) || !graph.hasVertex(l->to)) continue;
        backend::Edge e;
        e.from = l->from;
        e.to = l->to;
        e.T_from_to = core::Sim3::fromIsometry(l->T_from_to);
        e.kind = backend::EdgeKind::Loop;
        e.sigma_rot_rad = backend_.loop_sigma_rot_deg * kDeg;
        e.sigma_trans = backend_.loop_sigma_trans_m;
        graph.addEdge(e);
        ++used;
      }
      for (const LidarLink& l : links) {
        if (!graph.hasVertex(l.from) || !graph.hasVertex(l.to) || l.from == l.to) continue;
        backend::Edge e;
        e.from = l.from;
        e.to = l.to;
        e.T_from_to = core::Sim3::fromIsometry(l.T_from_to);
        e.kind = backend::EdgeKind::Loop;
        e.sigma_rot_rad = (l.sequential ? params_.lidar_sequential_sigma_deg : params_.lidar_sigma_deg) * kDeg;
        e.sigma_trans = l.sequential ? params_.lidar_sequential_sigma_m : params_.lidar_sigma_m;
        graph.addEdge(e);
      }
    };
    backend::GraphOptions o;
    o.max_time_s = 0;  // deterministic: bounded by iterations only
    o.max_iterations = params_.joint_iterations;
    o.estimate_alignment = false;
    auto graph = std::make_unique<backend::PoseGraph>();
    size_t odometry = 0, used = 0;
    std::vector<LidarLink> links;
    build(*graph, links, nullptr, odometry, used);
    backend::GraphResult res;
    if (!loops.empty()) res = graph->optimise(o);
    else res.solved = true;  // nothing to solve yet: the LiDAR rounds start from the merged poses
    // The LiDAR check of each merge that formed this group, on the first round's pairs: those of
    // the merge loop's two agents tried within merge_check_radius_m of its two keyframes (where
    // the poses put them), and how many registered. Far from the merge, pairs that do not
    // register say more about drift than about the merge.
    struct MergeCheck {
      double time_s = 0;
      size_t pairs = 0, registered = 0;
      bool judged = false, suspect = false;
    };
    std::vector<MergeCheck> checks;
    auto checkMerges = [&](const LidarLinkStats& st, const backend::PoseGraph& poses) {
      std::set<size_t> seen;
      for (const auto& mr : merges_) {
        if (mr.undone || root(mr.into_map) != r || !seen.insert(mr.loop).second) continue;
        const CandidateRecord& lr = records_[mr.loop];
        MergeCheck c;
        c.time_s = mr.time_s;
        if (poses.hasVertex(lr.query) && poses.hasVertex(lr.match)) {
          const Eigen::Vector3d centre = 0.5 * (poses.pose(lr.query).isometry().translation() + poses.pose(lr.match).isometry().translation());
          for (const auto& a : st.between_attempts) {
            const bool these = (a.agent_from == lr.query_agent && a.agent_to == lr.match_agent) ||
                               (a.agent_from == lr.match_agent && a.agent_to == lr.query_agent);
            if (!these || (a.position - centre).norm() > params_.merge_check_radius_m) continue;
            ++c.pairs;
            if (a.accepted) ++c.registered;
          }
        }
        c.judged = c.pairs >= static_cast<size_t>(params_.merge_check_min_pairs);
        c.suspect = c.judged && static_cast<double>(c.registered) < params_.merge_check_min_share * static_cast<double>(c.pairs);
        checks.push_back(c);
      }
    };
    auto anySuspect = [&] { return std::any_of(checks.begin(), checks.end(), [](const MergeCheck& c) { return c.suspect; }); };
    double lidar_ms = 0;
    nlohmann::json rounds = nlohmann::json::array();
    if (res.solved && !scans.empty())
      for (int round = 0; round < params_.lidar_rounds; ++round) {
        const backend::PoseGraph& current = *graph;
        LidarLinkStats st;
        links = lidarLinks(scans, [&](long id) -> std::optional<Eigen::Isometry3d> {
          if (!current.hasVertex(id)) return std::nullopt;
          return current.pose(id).isometry();
        }, params_, st);
        if (round == 0) checkMerges(st, current);
        if (links.empty() && loops.empty()) break;
        auto next = std::make_unique<backend::PoseGraph>();
        build(*next, links, graph.get(), odometry, used);
        res = next->optimise(o);
        rounds.push_back(st.json());
        lidar_ms += st.ms;
        graph = std::move(next);
        if (!res.solved) break;
        if (round == 0 && params_.undo_suspect_merges && anySuspect()) break;  // the merge goes: no more rounds over it
      }
    g["vertices"] = graph->poses().size();
    g["odometry_edges"] = odometry;
    g["loop_edges_used"] = used;
    nlohmann::json link_list = nlohmann::json::array();
    auto keyFrameTime = [&](long id) {
      const int m = map::mapOf(id);
      if (!map_agent_.count(m)) return -1.0;
      const auto mr = atlasOf(m).read(m);
      return mr->hasKeyFrame(id) ? mr->keyframe(id).time_s : -1.0;
    };
    for (const LidarLink& l : links)
      link_list.push_back({{"from_agent", agents_.at(l.agent_from).name}, {"to_agent", agents_.at(l.agent_to).name},
                           {"from", l.from}, {"to", l.to},
                           {"from_keyframe_time_s", keyFrameTime(l.from)}, {"to_keyframe_time_s", keyFrameTime(l.to)},
                           {"from_scan_time_s", l.time_from_s}, {"to_scan_time_s", l.time_to_s}, {"T_from_to", poseJson(l.T_from_to)},
                           {"inlier_fraction", l.inlier_fraction}, {"conditioning", l.conditioning}, {"rmse_m", l.rmse_m},
                           {"correction_m", l.correction_m}, {"correction_deg", l.correction_deg},
                           {"kind", l.kind()}});
    // A check of the merge itself: where the merged frame puts two agents' scans together they
    // should register (the same street); a merge on a look-alike place leaves most pairs refused.
    nlohmann::json check = nlohmann::json::object(), check_list = nlohmann::json::array();
    for (const auto& c : checks) {
      nlohmann::json cj = {{"merge_time_s", c.time_s}, {"radius_m", params_.merge_check_radius_m}, {"pairs", c.pairs}, {"registered", c.registered}};
      if (c.judged) cj["share"] = static_cast<double>(c.registered) / static_cast<double>(c.pairs), cj["suspect"] = c.suspect;
      check_list.push_back(cj);
      // The group's check: its one merge's, else the worst judged one.
      if (check.empty() || (c.judged && (!check.contains("share") || cj["share"].get<double>() < check["share"].get<double>()))) check = cj;
    }
    if (checks.size() > 1) check["merges"] = check_list;
    if (anySuspect()) {
      core::logWarn("multi-agent: only " + std::to_string(check["registered"].get<size_t>()) + " of " + std::to_string(check["pairs"].get<size_t>()) +
                    " LiDAR pairs near the merge at t " + std::to_string(check["merge_time_s"].get<double>()) + " s (group " + std::to_string(r) +
                    ") registered where the merge put them together: it may join two different places (its loop: see summary.json candidates)");
      if (params_.undo_suspect_merges) {
        const std::string why = undoMerge(r);
        check["undone"] = why.empty();
        if (!why.empty()) {
          check["not_undone"] = why;
          core::logWarn("multi-agent: the suspect merge of group " + std::to_string(r) + " is kept: " + why);
        } else {
          // The maps are back in their own frames; this group's graph (built on the merge) is
          // not applied, and each map is solved again on its own.
          g["lidar_links"] = {{"enabled", params_.lidar_links}, {"agents_with_scans", scans.size()}, {"merge_check", check}, {"ms", lidar_ms}, {"rounds", rounds}};
          groups.push_back(g);
          for (int m : maps) work.push_back({m, {m}});
          continue;
        }
      }
    }
    // The graph's links are the last round's.
    std::map<std::string, size_t> of_kind;
    for (const LidarLink& l : links) ++of_kind[l.kind()];
    g["lidar_links"] = {{"enabled", params_.lidar_links}, {"agents_with_scans", scans.size()}, {"links_used", links.size()}, {"merge_check", check},
                        {"between_agents", of_kind["between agents"]}, {"same_agent", of_kind["revisit"]}, {"sequential", of_kind["sequential"]},
                        {"ms", lidar_ms}, {"rounds", rounds}, {"links", link_list}};
    g["solved"] = res.solved;
    g["initial_cost"] = res.initial_cost;
    g["final_cost"] = res.final_cost;
    g["iterations"] = res.iterations;
    g["ms"] = res.ms;
    if (!res.solved) {
      g["message"] = res.message;
      core::logWarn("multi-agent: the merged pose graph of map " + std::to_string(r) + " was not solved: " + res.message);
      groups.push_back(g);
      continue;
    }
    if (loops.empty() && links.empty()) {
      groups.push_back(g);
      continue;
    }
    double largest = 0;
    for (const auto& [m, kfs] : base) {
      map::PoseCorrection c;
      c.map = m;
      c.base_generation = generation[m];
      c.source = "multiagent";
      for (const auto& [id, T] : kfs) {
        map::PoseCorrection::Entry en;
        en.T_cw_base = T;
        en.T_cw = graph->pose(id).isometry().inverse();
        largest = std::max(largest, (en.T_cw.inverse().translation() - T.inverse().translation()).norm());
        c.keyframes[id] = en;
      }
      atlasOf(m).apply(c);
    }
    g["largest_move_m"] = largest;
    groups.push_back(g);
  }
  joint_["groups"] = groups;
}

std::string LoopServer::undoMerge(int r) {
  std::vector<size_t> recs;
  std::set<size_t> events;
  for (size_t i = 0; i < merges_.size(); ++i)
    if (!merges_[i].undone && root(merges_[i].into_map) == r) recs.push_back(i), events.insert(merges_[i].loop);
  if (events.size() != 1)
    return "the group was formed by " + std::to_string(events.size()) + " merges: undoing one would have to split the group where the others hold it (not done)";
  // One merge: one map moved into one other (a moved group of several maps took an earlier merge).
  std::set<int> moved, into;
  for (size_t i : recs) moved.insert(merges_[i].moved_map), into.insert(merges_[i].into_map);
  for (const auto& [m, a] : map_agent_)
    if (root(m) == r && !moved.count(m) && !into.count(m)) return "map " + std::to_string(m) + " joined the group otherwise";
  for (size_t i : recs) {
    MergeRecord& mr = merges_[i];
    map::Atlas& atlas = atlasOf(mr.moved_map);
    const uint64_t generation = atlas.read(mr.moved_map)->generation();
    const auto res = atlas.apply(map::PoseCorrection::wholeMap(mr.moved_map, generation, core::Sim3::fromIsometry(mr.T_into_moved.inverse()), "merge undone"));
    if (!res.applied) throw core::Error("multi-agent: undoing the merge of map " + std::to_string(mr.moved_map) + ": " + res.reason);
    mr.undone = true;
  }
  for (int m : moved) parent_.erase(m);
  // The loops between the two sides were made in the merged frame: none stands now.
  auto across = [&](int a, int b) { return (moved.count(a) && into.count(b)) || (moved.count(b) && into.count(a)); };
  edges_.erase(std::remove_if(edges_.begin(), edges_.end(), [&](const Edge& e) { return across(map::mapOf(e.from), map::mapOf(e.to)); }), edges_.end());
  for (size_t i : recs) records_[merges_[i].loop].verdict = "merge undone (LiDAR check)";
  for (auto& rec : records_)
    if (rec.verdict.rfind("accepted", 0) == 0 && across(rec.query_map, rec.match_map)) rec.verdict = "dropped (its merge was undone)";
  const MergeRecord& first = merges_[recs.front()];
  core::logWarn("multi-agent: the merge of agent " + agents_.at(first.moved_agent).name + "'s map " + std::to_string(first.moved_map) + " into agent " +
                agents_.at(first.into_agent).name + "'s map " + std::to_string(first.into_map) + " is undone: each goes back to its own frame");
  return "";
}

size_t LoopServer::mergesKept() const {
  return static_cast<size_t>(std::count_if(merges_.begin(), merges_.end(), [](const MergeRecord& m) { return !m.undone; }));
}

size_t LoopServer::acceptedCandidates() const {
  return static_cast<size_t>(std::count_if(records_.begin(), records_.end(), [](const CandidateRecord& r) { return r.verdict.rfind("accepted", 0) == 0; }));
}

nlohmann::json LoopServer::json() const {
  nlohmann::json j;
  j["detector"] = params_.detector;
  j["keyframes_queried"] = queries_;
  j["early_exits"] = early_exits_;
  j["orb_verifications"] = verifications_;
  j["out_of_reach"] = out_of_reach_;
  j["accepted"] = accepted_;
  j["accepted_records"] = acceptedCandidates();
  j["loop_edges"] = edges_.size();
  j["ms"] = {{"descriptor_total", ms_descriptor_},
             {"descriptor_per_keyframe", queries_ ? ms_descriptor_ / queries_ : 0.0},
             {"search_total", ms_search_},
             {"orb_matching_total", ms_matching_},
             {"ransac_total", ms_ransac_}};
  nlohmann::json c = nlohmann::json::array();
  for (const auto& r : records_)
    c.push_back({{"query_agent", agents_.at(r.query_agent).name}, {"query_map", r.query_map}, {"query", r.query}, {"query_time_s", r.query_time_s},
                 {"match_agent", agents_.at(r.match_agent).name}, {"match_map", r.match_map}, {"match", r.match}, {"match_time_s", r.match_time_s},
                 {"cosine", r.cosine}, {"z", r.z}, {"score", r.score}, {"bow_score", r.bow_score}, {"orb_matches", r.orb_matches}, {"inliers", r.inliers},
                 {"correction_m", r.correction_m}, {"correction_deg", r.correction_deg}, {"verdict", r.verdict}});
  j["candidates"] = c;
  nlohmann::json m = nlohmann::json::array();
  for (const auto& r : merges_)
    m.push_back({{"time_s", r.time_s}, {"into_map", r.into_map}, {"into_agent", agents_.at(r.into_agent).name}, {"moved_map", r.moved_map},
                 {"moved_agent", agents_.at(r.moved_agent).name}, {"moved_keyframes", r.moved_keyframes}, {"T_into_moved", poseJson(r.T_into_moved)},
                 {"candidate", r.loop}, {"undone", r.undone}});
  j["merges"] = m;
  nlohmann::json groups = nlohmann::json::object();
  for (const auto& [mp, a] : map_agent_) groups[std::to_string(mp)] = root(mp);
  j["group_of_map"] = groups;
  j["joint_optimisation"] = joint_;
  return j;
}

void LoopServer::writeKeyFrames(const std::string& path) const {
  std::ofstream f(path);
  if (!f) throw core::Error("cannot write " + path);
  f << "agent,map,group,keyframe,time_s,tx,ty,tz,qx,qy,qz,qw\n";
  f << std::fixed;
  f.precision(6);
  for (const auto& [m, a] : map_agent_) {
    const auto mr = atlasOf(m).read(m);
    for (const auto& [id, kf] : mr->keyframes()) {
      if (kf.bad) continue;
      const Eigen::Isometry3d T_wc = kf.T_cw.inverse();
      const Eigen::Quaterniond q(T_wc.linear());
      f << agents_.at(a).name << ',' << m << ',' << root(m) << ',' << id << ',' << kf.time_s << ',' << T_wc.translation().x() << ','
        << T_wc.translation().y() << ',' << T_wc.translation().z() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << q.w() << '\n';
    }
  }
}

void LoopServer::writeCandidates(const std::string& path) const {
  std::ofstream f(path);
  if (!f) throw core::Error("cannot write " + path);
  f << "query_agent,query_map,query,query_time_s,match_agent,match_map,match,match_time_s,cosine,bow_score,orb_matches,inliers,verdict,z\n";
  f << std::fixed;
  f.precision(6);
  for (const auto& r : records_)
    f << agents_.at(r.query_agent).name << ',' << r.query_map << ',' << r.query << ',' << r.query_time_s << ',' << agents_.at(r.match_agent).name << ','
      << r.match_map << ',' << r.match << ',' << r.match_time_s << ',' << r.cosine << ',' << r.bow_score << ',' << r.orb_matches << ',' << r.inliers
      << ",\"" << r.verdict << "\"," << r.z << '\n';
}

namespace {
/** The agents whose current map is in the merged group with the most keyframes (in agent order;
 * only agents with a map), or none. `with_maps`: only agents that build dense maps count. */
std::vector<size_t> largestGroup(const LoopServer& server, const std::vector<std::unique_ptr<pipeline::LogSession>>& sessions, bool with_maps,
                                 int* group_out = nullptr) {
  std::map<int, size_t> keyframes_of_group;
  std::vector<int> group_of(sessions.size(), -1);
  for (size_t k = 0; k < sessions.size(); ++k) {
    pipeline::SlamSystem* sys = sessions[k]->system();
    if (!sys || (with_maps && !sys->mapBuilder()) || sys->tracker().map().keyframes().empty()) continue;
    group_of[k] = server.groupOf(sys->tracker().map().id());
    keyframes_of_group[group_of[k]] += sys->tracker().map().keyframes().size();
  }
  if (keyframes_of_group.empty()) return {};
  int group = keyframes_of_group.begin()->first;
  for (const auto& [g, n] : keyframes_of_group)
    if (n > keyframes_of_group[group]) group = g;
  std::vector<size_t> out;
  for (size_t k = 0; k < sessions.size(); ++k)
    if (group_of[k] == group) out.push_back(k);
  if (group_out) *group_out = group;
  return out;
}

/** The merged dense maps (dir = <out>/map): every agent whose current map is in the merged group
 * with the most keyframes adds its keyframe clouds and LiDAR scans, placed by its final poses in
 * the group's common frame (the collaborative-SLAM paper's p' = T_CL^-1 T T_CL p); the map frame
 * is the first such agent's (its first keyframe's vehicle frame, levelled by its IMU). */
nlohmann::json writeMergedMaps(const LoopServer& server, const std::vector<std::unique_ptr<pipeline::LogSession>>& sessions,
                               const std::vector<std::string>& names, const std::string& dir) {
  int group = -1;
  const std::vector<size_t> members = largestGroup(server, sessions, true, &group);
  if (members.empty()) return {{"enabled", false}, {"note", "no agent has dense maps ([mapping] enabled, a stereo camera)"}};
  std::vector<mapping::MapBuilder::Part> parts;
  std::optional<mapping::MapFrame> frame;
  nlohmann::json agents = nlohmann::json::array();
  for (size_t k : members) {
    pipeline::SlamSystem& sys = *sessions[k]->system();
    const map::Map& m = sys.tracker().map();
    parts.push_back({sys.mapBuilder(), &m, names[k]});
    agents.push_back(names[k]);
    if (!frame) {
      const Eigen::Isometry3d T_vehicle_rect = sys.rectification().T_vehicle_rect();
      frame = mapping::mapFrame(m, T_vehicle_rect, std::nullopt, sys.mapBuilder()->upInWorld(m, T_vehicle_rect));
    }
  }
  try {
    nlohmann::json j = mapping::MapBuilder::writeMerged(parts, *frame, dir);
    j["group"] = group;
    j["agents"] = agents;
    j["frame_of"] = agents.front();
    return j;
  } catch (const std::exception& e) {  // the agents' outputs and the server's files are kept either way
    core::logWarn(std::string("merged maps not written: ") + e.what());
    return {{"enabled", true}, {"error", e.what()}};
  }
}
/** The merged group as one map file (`path`): see MergedMap.h. */
nlohmann::json writeMergedMapFile(const LoopServer& server, const std::vector<std::unique_ptr<pipeline::LogSession>>& sessions,
                                  const std::vector<std::string>& names, const pipeline::RunConfig& config, const MultiAgentParams& params,
                                  const std::vector<std::string>& logs, const std::string& path) {
  if (!params.merged_map) return {{"enabled", false}};
  int group = -1;
  const std::vector<size_t> members = largestGroup(server, sessions, false, &group);
  if (members.size() < 2) return {{"enabled", true}, {"written", false}, {"note", "no two agents were merged"}};
  const map::Camera camera = sessions[members.front()]->system()->rectification().camera;
  std::vector<MergedMapPart> parts;
  nlohmann::json agents = nlohmann::json::array();
  std::string rawlogs;
  for (size_t k : members) {
    const map::Camera& c = sessions[k]->system()->rectification().camera;
    if (c.fx != camera.fx || c.fy != camera.fy || c.cx != camera.cx || c.cy != camera.cy || c.baseline_m != camera.baseline_m ||
        c.width != camera.width || c.height != camera.height)
      return {{"enabled", true}, {"written", false},
              {"note", "agents " + names[members.front()] + " and " + names[k] + " have different cameras: a map file holds one"}};
    parts.push_back({names[k], &sessions[k]->system()->tracker().map()});
    agents.push_back(names[k]);
    rawlogs += (rawlogs.empty() ? "" : ", ") + logs[k];
  }
  try {
    const auto t0 = std::chrono::steady_clock::now();
    const features::OrbExtractor orb(config.orb);
    // The agents' own vocabulary (loaded once per log session, alive until the run returns).
    const features::Vocabulary* vocabulary = sessions[members.front()]->system()->tracker().vocabulary();
    map::Atlas atlas(static_cast<int>(sessions.size()) * kAgentMapStride);
    int map_id = -1;
    const MergedMapStats st = buildMergedMap(parts, camera, orb, params, atlas, map_id);
    pipeline::MapFileSource src;
    src.atlas = &atlas;
    src.current_map = map_id;
    src.camera = camera;
    src.monocular = camera.monocular();
    src.vocabulary = vocabulary && !vocabulary->empty() ? vocabulary : nullptr;
    src.vocabulary_path = config.vocabulary_path;
    src.rawlog = rawlogs;
    pipeline::saveMapFile(path, src);
    nlohmann::json j = st.json();
    j["enabled"] = true;
    j["written"] = true;
    j["file"] = fs::path(path).filename().string();
    j["map"] = map_id;
    j["group"] = group;
    j["agents"] = agents;
    j["ms"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    core::logInfo("merged map: " + std::to_string(st.keyframes) + " keyframes, " + std::to_string(st.points) + " points (" +
                  std::to_string(st.fused) + " fused across agents, " + std::to_string(st.covisibility_across) +
                  " covisibility links between agents) -> " + path);
    return j;
  } catch (const std::exception& e) {  // the agents' outputs and the server's files are kept either way
    core::logWarn(std::string("merged map file not written: ") + e.what());
    return {{"enabled", true}, {"written", false}, {"error", e.what()}};
  }
}

}  // namespace

MultiRunSummary runAgents(const pipeline::RunConfig& config, const MultiAgentParams& params, const std::vector<std::string>& logs,
                          const std::string& out_dir, const std::atomic<bool>* stop, const std::function<void(size_t, size_t)>& progress,
                          int threads) {
  if (logs.size() < 2) throw core::ConfigError("a multi-agent run needs two logs or more (-i a.rawlog -i b.rawlog)");
  if (params.detector == "bow" && config.vocabulary_path.empty())
    throw core::ConfigError("[multiagent] detector = bow needs the vocabulary ([run] vocabulary_file is none)");
  const auto names = params.agentNames(logs);
  const auto start = std::chrono::steady_clock::now();
  fs::create_directories(fs::path(out_dir) / "agents");
  for (const char* name : {"summary.json", "keyframes_merged.csv", "intermap_loops.csv", "merged.orbismap", "map/cloud.ply", "map/grid.pgm", "map/grid.yaml",
                           "map/grid.gridmap", "map/octomap.bt"})
    fs::remove(fs::path(out_dir) / name);
  pipeline::writeStatusSummary(out_dir, "running", logs.front());
  threads = std::min(threads, 1);

  LoopServer server(params, config.backend);
  std::vector<std::unique_ptr<pipeline::RunConfig>> configs;
  std::vector<std::unique_ptr<pipeline::LogSession>> sessions;
  MultiRunSummary out;
  size_t total = 0;
  for (size_t k = 0; k < logs.size(); ++k) {
    auto c = std::make_unique<pipeline::RunConfig>(config);
    if (const auto label = params.stereoLabel(k); !label.empty()) c->sensors.stereo = label;
    if (const auto file = params.poseFile(k); !file.empty()) {
      c->tracking.pose_source = "file";
      c->tracking.pose_file = file;
    }
    AgentRun a;
    a.name = names[k];
    a.rawlog = logs[k];
    a.out_dir = (fs::path(out_dir) / "agents" / names[k]).string();
    fs::create_directories(a.out_dir);
    pipeline::removeEarlierOutputs(a.out_dir);
    pipeline::writeStatusSummary(a.out_dir, "running", logs[k]);
    pipeline::RunOptions o;
    o.first_map_id = static_cast<int>(k) * kAgentMapStride;
    const int agent = static_cast<int>(k);
    const std::string name = names[k];
    const double scale_factor = config.orb.scale_factor;
    auto attach = [&server, agent, name, scale_factor](pipeline::SlamSystem& s) {
      server.addAgent(agent, name, s.atlas(), s.rectification().camera, scale_factor);
      s.atlas().subscribe([&server, agent](const map::Event& e) { server.onEvent(agent, e); });
    };
    try {
      sessions.push_back(std::make_unique<pipeline::LogSession>(*c, logs[k], a.out_dir, threads, attach, o, stop));
    } catch (const std::exception& e) {
      pipeline::writeStatusSummary(a.out_dir, "failed", logs[k], e.what());
      throw core::InputError("agent " + names[k] + " (" + logs[k] + "): " + e.what());
    }
    configs.push_back(std::move(c));
    total += sessions.back()->totalFrames();
    out.agents.push_back(a);
    core::logInfo("agent " + names[k] + ": " + logs[k] + ", map ids from " + std::to_string(o.first_map_id));
  }
  // Interleaved in time order: the agent whose next frame is earliest goes next (ties: the first).
  size_t done = 0;
  std::vector<bool> ended(sessions.size(), false);
  while (!(stop && stop->load())) {
    int next = -1;
    double t_next = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < sessions.size(); ++k) {
      if (ended[k]) continue;
      const auto t = sessions[k]->nextTime();
      if (!t) {
        ended[k] = true;
        continue;
      }
      if (*t < t_next) t_next = *t, next = static_cast<int>(k);
    }
    if (next < 0) break;
    if (!sessions[static_cast<size_t>(next)]->step()) ended[static_cast<size_t>(next)] = true;
    ++done;
    if (progress) progress(done, total);
  }
  for (auto& s : sessions) s->endSlam();
  if (params.lidar_links && params.joint_optimisation)
    for (size_t k = 0; k < sessions.size(); ++k) server.setLidarScans(static_cast<int>(k), sessions[k]->anchoredLidarScans(params.lidar_voxel_m, params.lidar_scan_spacing_m));
  server.finish();
  // Outputs: each agent's folder (its error after its outputs), then the server's.
  std::vector<std::string> errors;
  for (size_t k = 0; k < sessions.size(); ++k) {
    try {
      out.agents[k].summary = sessions[k]->finish();
    } catch (const core::InputError& e) {
      out.agents[k].summary = sessions[k]->summary();  // written before the error was thrown
      out.agents[k].error = e.what();
      errors.push_back("agent " + names[k] + " (" + logs[k] + "): " + e.what());
    }
  }
  nlohmann::json j;
  j["status"] = stop && stop->load() ? "interrupted" : errors.empty() ? "ok" : "input_error";
  j["multiagent"] = server.json();
  j["maps"] = writeMergedMaps(server, sessions, names, (fs::path(out_dir) / "map").string());
  j["merged_map"] = writeMergedMapFile(server, sessions, names, config, params, logs, (fs::path(out_dir) / "merged.orbismap").string());
  nlohmann::json agents = nlohmann::json::array();
  for (size_t k = 0; k < out.agents.size(); ++k) {
    const auto& a = out.agents[k];
    const auto& s = a.summary;
    out.frames += s.frames;
    out.tracked += s.tracked;
    out.keyframes += s.keyframes;
    std::vector<int> maps;
    if (auto* sys = sessions[k]->system()) maps = sys->atlas().mapIds();
    nlohmann::json groups = nlohmann::json::array();
    for (int m : maps) groups.push_back({{"map", m}, {"group", server.groupOf(m)}});
    agents.push_back({{"name", a.name}, {"rawlog", a.rawlog}, {"folder", fs::relative(a.out_dir, out_dir).string()},
                      {"first_map_id", static_cast<int>(k) * kAgentMapStride}, {"frames", s.frames}, {"tracked", s.tracked},
                      {"keyframes", s.keyframes}, {"map_points", s.map_points}, {"losses", s.losses}, {"maps", groups},
                      {"error", a.error}});
  }
  j["agents"] = agents;
  out.merges = server.mergesKept();
  out.loops = server.acceptedCandidates();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double rss = core::residentMegabytes();
  j["wall_s"] = wall;
  j["frames"] = out.frames;
  j["keyframes"] = out.keyframes;
  j["rss_mb"] = rss;
  j["ms_per_keyframe"] = out.keyframes ? 1000.0 * wall / static_cast<double>(out.keyframes) : 0.0;
  j["rss_mb_per_keyframe"] = out.keyframes ? rss / static_cast<double>(out.keyframes) : 0.0;
  if (!errors.empty()) j["errors"] = errors;
  server.writeKeyFrames((fs::path(out_dir) / "keyframes_merged.csv").string());
  server.writeCandidates((fs::path(out_dir) / "intermap_loops.csv").string());
  {
    const std::string path = (fs::path(out_dir) / "summary.json").string();
    std::ofstream f(path);
    if (!f) throw core::Error("cannot write " + path);
    f << j.dump(2) << '\n';
  }
  out.json = std::move(j);
  if (!errors.empty()) {
    std::string all;
    for (const auto& e : errors) all += (all.empty() ? "" : "; ") + e;
    throw core::InputError(all);
  }
  return out;
}

}  // namespace orbis::multiagent
