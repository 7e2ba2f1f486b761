#include "orbis/backend/LoopClosing.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "orbis/core/SplitMix.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"

namespace orbis::backend {

void LoopClosingParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "search loops at every new keyframe");
  t.add("min_keyframes", min_keyframes, "keyframes a map needs before loops are searched").min(3);
  t.add("min_time_gap_s", min_time_gap_s, "candidates must be at least this much older than the query").min(0);
  t.add("consistency", consistency, "consecutive keyframes that must see the same candidate group (ORB-SLAM2: 3)").min(1);
  t.add("min_bow_matches", min_bow_matches, "bag-of-words matches to try a candidate (ORB-SLAM2: 20)").min(3);
  t.add("window_keyframes", window_keyframes,
        "the candidate's best covisible keyframes whose map points are matched to the query with the candidate's own (ORB-SLAM3's "
        "window: a revisit some metres off the first pass shares more with the neighbourhood than with one keyframe); 0 = the "
        "candidate alone (ORB-SLAM2)")
      .min(0);
  t.add("ransac_iterations", ransac_iterations, "3D-3D RANSAC iterations per candidate").min(1);
  t.add("ransac_min_inliers", ransac_min_inliers, "RANSAC inliers to go on to the guided search").min(3);
  t.add("ransac_chi2", ransac_chi2, "inlier bound on the reprojection error in both keyframes (times the level's sigma^2)").min(0.1);
  t.add("min_inliers", min_inliers, "supporting matches after the guided search to accept a loop (ORB-SLAM2: 40)").min(3);
  t.add("guided_radius_px", guided_radius_px, "guided search window at pyramid level 0").min(1);
  t.add("max_drift_ratio", max_drift_ratio, "largest correction a loop may imply, per unit of path between its keyframes").min(0);
  t.add("max_drift_floor_m", max_drift_floor_m, "... plus this much (world units)").min(0);
  t.add("max_drift_deg", max_drift_deg, "largest rotation correction a loop may imply").range(0, 180);
  t.add("gps_gate_m", gps_gate_m, "> 0: candidates only within this distance of the query's GPS fix (RTAB-Map's LoopGPS); 0 = off").min(0);
  t.add("keyframes_after_loop", keyframes_after_loop, "keyframes without detection after an accepted loop").min(0);
  t.add("max_verified", max_verified, "consistent candidates verified per keyframe, best bag-of-words score first").min(1);
  t.add("fuse_points", fuse_points, "merge the duplicated map points of the two sides after a loop correction");
  t.add("seed", seed, "RANSAC seed (deterministic runs)").min(0);
}

LoopDetector::LoopDetector(const LoopClosingParams& params, const map::Camera& camera, const features::OrbExtractor& orb)
    : params_(params), camera_(camera), orb_(orb), inv_sigma2_(tracking::inverseLevelSigma2(orb)) {}

void LoopDetector::reset() {
  consistent_groups_.clear();
  pause_ = 0;
}

void LoopDetector::loopClosed(long) {
  pause_ = params_.keyframes_after_loop;
  consistent_groups_.clear();
}

std::optional<LoopCandidateRecord> LoopDetector::process(const map::Map& map, long query, const LoopContext& ctx,
                                                         std::vector<LoopCandidateRecord>& records) {
  if (!params_.enabled || !map.hasKeyFrame(query)) return std::nullopt;
  const map::KeyFrame& q = map.keyframe(query);
  if (q.bad || q.bow.empty()) return std::nullopt;
  if (pause_ > 0) {
    --pause_;
    return std::nullopt;
  }
  if (static_cast<int>(map.keyframes().size()) < params_.min_keyframes) return std::nullopt;
  // The lowest score against the query's own neighbours: a loop candidate must do as well.
  const std::vector<long> neighbours = map.bestCovisible(query, q.covisibility.size());
  double min_score = 1;
  for (long n : neighbours) {
    const auto& kf = map.keyframe(n);
    if (kf.bad || kf.bow.empty()) continue;
    min_score = std::min(min_score, features::Vocabulary::score(q.bow, kf.bow));
  }
  if (neighbours.empty()) min_score = 0;
  const std::set<long> connected(neighbours.begin(), neighbours.end());
  const auto query_gps = ctx.gps ? ctx.gps(query) : std::nullopt;
  auto exclude = [&](long kf) {
    if (kf == query || connected.count(kf)) return true;
    if (q.time_s - map.keyframe(kf).time_s < params_.min_time_gap_s) return true;
    // The drift gate: a loop cannot move the query further than odometry can have drifted.
    if (ctx.centre && ctx.path_m &&
        (ctx.centre(kf) - ctx.centre(query)).norm() > params_.max_drift_floor_m + params_.max_drift_ratio * ctx.path_m(kf, query))
      return true;
    if (params_.gps_gate_m > 0 && query_gps && ctx.gps) {
      const auto g = ctx.gps(kf);
      if (g && (*g - *query_gps).norm() > params_.gps_gate_m) return true;
    }
    return false;
  };
  const std::vector<long> candidates = map.database().loopCandidates(q.bow, map, min_score, exclude);
  // Covisibility consistency (ORB-SLAM2's DetectLoop): each candidate's group (itself and its
  // neighbours) continues a group of the previous keyframe when they share a keyframe.
  std::vector<Group> current;
  std::vector<long> consistent_candidates;
  std::vector<bool> continued(consistent_groups_.size(), false);
  for (long c : candidates) {
    Group g;
    g.members.insert(c);
    for (long n : map.bestCovisible(c, map.keyframe(c).covisibility.size())) g.members.insert(n);
    bool enough = false, any = false;
    for (size_t k = 0; k < consistent_groups_.size(); ++k) {
      bool shares = false;
      for (long m : g.members)
        if (consistent_groups_[k].members.count(m)) {
          shares = true;
          break;
        }
      if (!shares) continue;
      any = true;
      const int consistency = consistent_groups_[k].consistency + 1;
      if (!continued[k]) {
        Group next = g;
        next.consistency = consistency;
        current.push_back(std::move(next));
        continued[k] = true;
      }
      if (consistency >= params_.consistency && !enough) {
        consistent_candidates.push_back(c);
        enough = true;
      }
    }
    if (!any) {
      g.consistency = 0;
      current.push_back(std::move(g));
    }
  }
  consistent_groups_ = std::move(current);
  candidates_seen_ += static_cast<int>(candidates.size());
  std::stable_sort(consistent_candidates.begin(), consistent_candidates.end(), [&](long a, long b) {
    return features::Vocabulary::score(q.bow, map.keyframe(a).bow) > features::Vocabulary::score(q.bow, map.keyframe(b).bow);
  });
  if (static_cast<int>(consistent_candidates.size()) > params_.max_verified) consistent_candidates.resize(static_cast<size_t>(params_.max_verified));
  for (long c : consistent_candidates) {
    LoopCandidateRecord r = verify(map, query, c, ctx);
    records.push_back(r);
    if (r.verdict == "accepted") return r;
  }
  return std::nullopt;
}

namespace {

struct Pair {
  int query_kp = -1, match_kp = -1;
  Eigen::Vector3d p_query, p_match;  ///< camera frames (p_match in the candidate's)
  int window = 0;                    ///< the window keyframe whose keypoint match_kp is (0: the candidate)
};

/** Reprojection error test of a camera-frame point against a keypoint. */
bool reprojects(const map::Camera& cam, const Eigen::Vector3d& p, const cv::KeyPoint& kp, double bound) {
  if (p.z() <= 0) return false;
  const double u = cam.fx * p.x() / p.z() + cam.cx, v = cam.fy * p.y() / p.z() + cam.cy;
  const double du = u - kp.pt.x, dv = v - kp.pt.y;
  return du * du + dv * dv <= bound;
}

}  // namespace

LoopCandidateRecord LoopDetector::verify(const map::Map& map, long query, long candidate, const LoopContext& ctx) const {
  LoopCandidateRecord rec;
  rec.query = query;
  rec.match = candidate;
  const map::KeyFrame& q = map.keyframe(query);
  const map::KeyFrame& c = map.keyframe(candidate);
  rec.query_time_s = q.time_s;
  rec.match_time_s = c.time_s;
  rec.score = features::Vocabulary::score(q.bow, c.bow);
  const bool with_scale = camera_.monocular();
  // 1. Bag-of-words matches from the map points of the candidate and of its best covisible
  //    keyframes (ORB-SLAM3's window: a revisit some metres off the first pass shares more with
  //    the neighbourhood than with one keyframe) to the query's keypoints; each query keypoint
  //    and each point matched once, the candidate's own matches first.
  map::Frame f = q.asFrame();
  f.fv = q.fv;
  std::vector<long> window{candidate};
  if (params_.window_keyframes > 0)
    for (long k : map.bestCovisible(candidate, static_cast<size_t>(params_.window_keyframes)))
      if (!map.keyframe(k).bad && k != query && q.time_s - map.keyframe(k).time_s >= params_.min_time_gap_s) window.push_back(k);
  std::vector<long> pooled(f.map_points.size(), -1);
  std::vector<int> pooled_window(f.map_points.size(), -1);
  std::set<long> pooled_points;
  rec.bow_matches = 0;
  for (size_t w = 0; w < window.size(); ++w) {
    f.map_points.assign(f.map_points.size(), -1);
    tracking::searchByBoW(f, map.keyframe(window[w]), map, 0.75);
    for (size_t i = 0; i < f.map_points.size(); ++i) {
      const long pc = f.map_points[i];
      if (pc < 0 || pooled[i] >= 0 || !pooled_points.insert(pc).second) continue;
      pooled[i] = pc;
      pooled_window[i] = static_cast<int>(w);
      ++rec.bow_matches;
    }
  }
  f.map_points = pooled;
  if (rec.bow_matches < params_.min_bow_matches) {
    rec.verdict = "too few bag-of-words matches";
    return rec;
  }
  // Each window keyframe's camera from the candidate's, for the reprojection test on its side.
  std::vector<Eigen::Isometry3d> T_window_candidate;
  for (long k : window) T_window_candidate.push_back(map.keyframe(k).T_cw * c.T_cw.inverse());
  std::vector<Pair> pairs;
  for (size_t i = 0; i < f.map_points.size(); ++i) {
    const long pc = f.map_points[i];
    if (pc < 0 || !map.pointIsGood(pc)) continue;
    const auto& point = map.point(pc);
    const int w = pooled_window[i];
    auto obs = point.observations.find(window[static_cast<size_t>(w)]);
    if (obs == point.observations.end()) continue;
    Pair p;
    p.query_kp = static_cast<int>(i);
    p.match_kp = obs->second;
    p.window = w;
    p.p_match = c.T_cw * point.position;
    const long own = q.map_points[i];
    if (own >= 0 && map.pointIsGood(own)) p.p_query = q.T_cw * map.point(own).position;
    else if (q.stereo(static_cast<int>(i))) p.p_query = f.unprojectCamera(static_cast<int>(i), camera_);
    else continue;
    pairs.push_back(p);
  }
  if (static_cast<int>(pairs.size()) < params_.ransac_min_inliers) {
    rec.verdict = "too few 3D-3D pairs";
    return rec;
  }
  // 2. RANSAC on 3-point samples; S maps query camera coordinates into the candidate's.
  auto inliersOf = [&](const core::Sim3& S, std::vector<int>* out) {
    const core::Sim3 Si = S.inverse();
    int n = 0;
    for (size_t k = 0; k < pairs.size(); ++k) {
      const auto& p = pairs[k];
      const auto& kq = q.features.keypoints[static_cast<size_t>(p.query_kp)];
      const auto& kc = map.keyframe(window[static_cast<size_t>(p.window)]).features.keypoints[static_cast<size_t>(p.match_kp)];
      const double bq = params_.ransac_chi2 / inv_sigma2_[static_cast<size_t>(kq.octave)];
      const double bc = params_.ransac_chi2 / inv_sigma2_[static_cast<size_t>(kc.octave)];
      const Eigen::Vector3d in_match = p.window == 0 ? S.apply(p.p_query) : Eigen::Vector3d(T_window_candidate[static_cast<size_t>(p.window)] * S.apply(p.p_query));
      if (reprojects(camera_, in_match, kc, bc) && reprojects(camera_, Si.apply(p.p_match), kq, bq)) {
        ++n;
        if (out) out->push_back(static_cast<int>(k));
      }
    }
    return n;
  };
  auto fit = [&](const std::vector<int>& idx) {
    std::vector<Eigen::Vector3d> src, dst;
    for (int k : idx) {
      src.push_back(pairs[static_cast<size_t>(k)].p_query);
      dst.push_back(pairs[static_cast<size_t>(k)].p_match);
    }
    return core::umeyama(src, dst, with_scale);
  };
  uint64_t state = static_cast<uint64_t>(params_.seed) * 0x9e3779b97f4a7c15ULL ^ (static_cast<uint64_t>(query) * 1000003ULL + static_cast<uint64_t>(candidate));
  const size_t n = pairs.size();
  int best = -1;
  core::Sim3 best_S;
  for (int it = 0; it < params_.ransac_iterations; ++it) {
    size_t a = core::splitMix64(state) % n, b = core::splitMix64(state) % n, d = core::splitMix64(state) % n;
    if (a == b || a == d || b == d) continue;
    const Eigen::Vector3d e1 = pairs[b].p_query - pairs[a].p_query, e2 = pairs[d].p_query - pairs[a].p_query;
    if (e1.cross(e2).norm() < 1e-6 * e1.norm() * e2.norm() + 1e-12) continue;  // collinear
    const core::Sim3 S = fit({static_cast<int>(a), static_cast<int>(b), static_cast<int>(d)});
    if (!std::isfinite(S.scale) || S.scale <= 0) continue;
    const int m = inliersOf(S, nullptr);
    if (m > best) best = m, best_S = S;
  }
  std::vector<int> inliers;
  if (best >= 3) {
    inliersOf(best_S, &inliers);
    for (int refit = 0; refit < 2 && inliers.size() >= 3; ++refit) {
      const core::Sim3 S = fit(inliers);
      std::vector<int> again;
      inliersOf(S, &again);
      if (again.size() < inliers.size()) break;
      best_S = S;
      inliers = std::move(again);
    }
  }
  rec.ransac_inliers = static_cast<int>(inliers.size());
  if (rec.ransac_inliers < params_.ransac_min_inliers) {
    rec.verdict = "too few RANSAC inliers";
    return rec;
  }
  // 3. Guided search: the candidate's neighbourhood points projected into the query.
  std::vector<long> group = map.bestCovisible(candidate, 10);
  group.insert(group.begin(), candidate);
  std::vector<bool> used(q.features.keypoints.size(), false);
  std::set<long> matched_points;
  std::vector<std::pair<int, Eigen::Vector3d>> support;  // query keypoint, point in the candidate's camera frame
  for (int k : inliers) {
    used[static_cast<size_t>(pairs[static_cast<size_t>(k)].query_kp)] = true;
    matched_points.insert(f.map_points[static_cast<size_t>(pairs[static_cast<size_t>(k)].query_kp)]);
    support.emplace_back(pairs[static_cast<size_t>(k)].query_kp, pairs[static_cast<size_t>(k)].p_match);
  }
  const core::Sim3 Si = best_S.inverse();
  const double log_sf = std::log(orb_.scaleFactor());
  for (long pid : map.pointsOf(group)) {
    if (matched_points.count(pid)) continue;
    const auto& P = map.point(pid);
    const Eigen::Vector3d in_c = c.T_cw * P.position;
    const Eigen::Vector3d in_q = Si.apply(in_c);
    if (in_q.z() <= 0) continue;
    const double u = camera_.fx * in_q.x() / in_q.z() + camera_.cx, v = camera_.fy * in_q.y() / in_q.z() + camera_.cy;
    if (!camera_.inImage(u, v)) continue;
    // Predicted level from the distance (as ORB-SLAM's PredictScale), in the query's scale.
    const double dist = in_q.norm() * best_S.scale;
    int level = 0;
    if (P.max_distance > 0) level = static_cast<int>(std::ceil(std::log(P.max_distance / std::max(dist, 1e-9)) / log_sf));
    level = std::clamp(level, 0, orb_.levels() - 1);
    const double radius = params_.guided_radius_px * orb_.scales()[static_cast<size_t>(level)];
    const auto near = map::featuresInGrid(q.grid, q.grid_cell_w, q.grid_cell_h, q.features.keypoints, u, v, radius, level - 1, level + 1);
    int best_d = tracking::kThLow + 1, best_i = -1;
    for (int i : near) {
      if (used[static_cast<size_t>(i)]) continue;
      const int d = features::descriptorDistance(P.descriptor.ptr<uint8_t>(), q.features.descriptors.ptr<uint8_t>(i));
      if (d < best_d) best_d = d, best_i = i;
    }
    if (best_i < 0) continue;
    used[static_cast<size_t>(best_i)] = true;
    matched_points.insert(pid);
    support.emplace_back(best_i, in_c);
  }
  rec.inliers = static_cast<int>(support.size());
  if (rec.inliers < params_.min_inliers) {
    rec.verdict = "too few supporting matches";
    return rec;
  }
  // Stereo: the rigid transform refitted on every supporting match with a query depth.
  if (!with_scale) {
    std::vector<Eigen::Vector3d> src, dst;
    for (const auto& [i, pc] : support) {
      const long own = q.map_points[static_cast<size_t>(i)];
      Eigen::Vector3d pq;
      if (own >= 0 && map.pointIsGood(own)) pq = q.T_cw * map.point(own).position;
      else if (q.stereo(i)) pq = f.unprojectCamera(i, camera_);
      else continue;
      src.push_back(pq);
      dst.push_back(pc);
    }
    if (src.size() >= 3) {
      const core::Sim3 S = core::umeyama(src, dst, false);
      // Keep the refit only when at least as many supporting matches reproject under it.
      auto count = [&](const core::Sim3& T) {
        int m = 0;
        const core::Sim3 Ti = T.inverse();
        for (const auto& [i, pc] : support) {
          const auto& kq = q.features.keypoints[static_cast<size_t>(i)];
          if (reprojects(camera_, Ti.apply(pc), kq, params_.ransac_chi2 / inv_sigma2_[static_cast<size_t>(kq.octave)])) ++m;
        }
        return m;
      };
      if (count(S) >= count(best_S)) best_S = S;
    }
  }
  // The supporting matches that reproject under the final transform.
  int final_inliers = 0;
  for (const auto& [i, pc] : support) {
    const auto& kq = q.features.keypoints[static_cast<size_t>(i)];
    if (reprojects(camera_, best_S.inverse().apply(pc), kq, params_.ransac_chi2 / inv_sigma2_[static_cast<size_t>(kq.octave)]))
      ++final_inliers;
  }
  rec.inliers = final_inliers;
  if (rec.inliers < params_.min_inliers) {
    rec.verdict = "too few supporting matches";
    return rec;
  }
  rec.T_match_query = best_S;
  // 4. Plausibility: the query's pose the loop implies, against its current one.
  const core::Sim3 S_wc_match = core::Sim3::fromIsometry(c.T_cw.inverse());
  const core::Sim3 S_wc_query_new = S_wc_match * best_S;
  const Eigen::Isometry3d T_wc_q = q.T_cw.inverse();
  rec.correction_m = (S_wc_query_new.t - T_wc_q.translation()).norm();
  rec.correction_deg = Eigen::AngleAxisd(S_wc_query_new.R * T_wc_q.linear().transpose()).angle() * 180 / M_PI;
  rec.path_m = ctx.path_m ? ctx.path_m(candidate, query) : 0;
  if (rec.correction_m > params_.max_drift_floor_m + params_.max_drift_ratio * rec.path_m) {
    rec.verdict = "implied correction larger than odometry can drift";
    return rec;
  }
  if (rec.correction_deg > params_.max_drift_deg) {
    rec.verdict = "implied rotation correction too large";
    return rec;
  }
  rec.verdict = "accepted";
  return rec;
}

}  // namespace orbis::backend
