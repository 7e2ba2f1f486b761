#include "orbis/multiagent/InterMapMatcher.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "orbis/core/Sim3.h"
#include "orbis/core/Stats.h"
#include "orbis/features/OrbExtractor.h"

namespace orbis::multiagent {

namespace {

struct Point {
  int index = -1;
  Eigen::Vector3d xyz;  ///< camera frame
};

/** Keypoints with a usable stereo depth, as camera-frame points. */
std::vector<Point> stereoPoints(const KeyFrameView& v, double max_depth_m) {
  std::vector<Point> out;
  const auto& kf = *v.keyframe;
  const auto& c = v.camera;
  for (size_t i = 0; i < kf.features.keypoints.size(); ++i) {
    if (i >= kf.depth_m.size()) break;
    const double z = kf.depth_m[i];
    if (!(z > 0) || z > max_depth_m) continue;
    const auto& p = kf.features.keypoints[i].pt;
    out.push_back({static_cast<int>(i), Eigen::Vector3d((p.x - c.cx) * z / c.fx, (p.y - c.cy) * z / c.fy, z)});
  }
  return out;
}

double reprojectionError2(const Eigen::Vector3d& x, const cv::KeyPoint& kp, const map::Camera& c) {
  if (x.z() <= 1e-6) return 1e30;
  const double u = c.fx * x.x() / x.z() + c.cx, v = c.fy * x.y() / x.z() + c.cy;
  return (u - kp.pt.x) * (u - kp.pt.x) + (v - kp.pt.y) * (v - kp.pt.y);
}

}  // namespace

Verification verifyPair(const KeyFrameView& query, const KeyFrameView& candidate, const MultiAgentParams& params, double scale_factor,
                        unsigned seed) {
  Verification out;
  const auto t0 = std::chrono::steady_clock::now();
  const auto pq = stereoPoints(query, params.max_depth_m);
  const auto pc = stereoPoints(candidate, params.max_depth_m);
  const auto& kq = query.keyframe->features;
  const auto& kc = candidate.keyframe->features;
  // 1. Hamming distance, Lowe's ratio, one match per candidate keypoint (the closest wins).
  struct Match {
    int q = -1, c = -1, distance = 0;
  };
  std::vector<Match> matches;
  std::vector<int> best_for_c(pc.size(), -1), best_distance_c(pc.size(), 1 << 30);
  auto matchOne = [&](size_t i, const std::vector<size_t>& js) {
    const cv::Mat dq = kq.descriptors.row(pq[i].index);
    int best = 1 << 30, second = 1 << 30, best_j = -1;
    for (size_t j : js) {
      const int d = features::descriptorDistance(dq.ptr<uint8_t>(), kc.descriptors.ptr<uint8_t>(pc[j].index));
      if (d < best) {
        second = best;
        best = d;
        best_j = static_cast<int>(j);
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j < 0 || best > params.max_hamming || static_cast<double>(best) >= params.ratio * second) return;
    if (best < best_distance_c[static_cast<size_t>(best_j)]) {
      best_distance_c[static_cast<size_t>(best_j)] = best;
      best_for_c[static_cast<size_t>(best_j)] = static_cast<int>(i);
    }
  };
  const auto& fq = query.keyframe->fv;
  const auto& fc = candidate.keyframe->fv;
  if (!fq.empty() && !fc.empty()) {
    // With a vocabulary: only features under the same vocabulary node are compared (ORB-SLAM's
    // SearchByBoW; about ten times fewer distances than all pairs).
    std::vector<int> slot_q(kq.keypoints.size(), -1), slot_c(kc.keypoints.size(), -1);
    for (size_t i = 0; i < pq.size(); ++i) slot_q[static_cast<size_t>(pq[i].index)] = static_cast<int>(i);
    for (size_t j = 0; j < pc.size(); ++j) slot_c[static_cast<size_t>(pc[j].index)] = static_cast<int>(j);
    auto a = fq.begin();
    auto b = fc.begin();
    std::vector<size_t> js;
    while (a != fq.end() && b != fc.end()) {
      if (a->first < b->first) {
        ++a;
      } else if (b->first < a->first) {
        ++b;
      } else {
        js.clear();
        for (int f : b->second)
          if (f >= 0 && static_cast<size_t>(f) < slot_c.size() && slot_c[static_cast<size_t>(f)] >= 0) js.push_back(static_cast<size_t>(slot_c[static_cast<size_t>(f)]));
        if (!js.empty())
          for (int f : a->second)
            if (f >= 0 && static_cast<size_t>(f) < slot_q.size() && slot_q[static_cast<size_t>(f)] >= 0) matchOne(static_cast<size_t>(slot_q[static_cast<size_t>(f)]), js);
        ++a;
        ++b;
      }
    }
  } else {
    std::vector<size_t> all(pc.size());
    for (size_t j = 0; j < pc.size(); ++j) all[j] = j;
    for (size_t i = 0; i < pq.size(); ++i) matchOne(i, all);
  }
  for (size_t j = 0; j < pc.size(); ++j)
    if (best_for_c[j] >= 0) matches.push_back({best_for_c[j], static_cast<int>(j), best_distance_c[j]});
  // 2. Orientation histogram: the rotation between the two views is one; keep the three
  //    dominant bins (ORB-SLAM's rotation check; a bin needs a tenth of the largest).
  const int bins = params.orientation_bins;
  std::vector<std::vector<size_t>> hist(static_cast<size_t>(bins));
  for (size_t m = 0; m < matches.size(); ++m) {
    double rot = kq.keypoints[static_cast<size_t>(pq[static_cast<size_t>(matches[m].q)].index)].angle -
                 kc.keypoints[static_cast<size_t>(pc[static_cast<size_t>(matches[m].c)].index)].angle;
    rot = std::fmod(rot, 360.0);
    if (rot < 0) rot += 360.0;
    int b = static_cast<int>(std::lround(rot * bins / 360.0)) % bins;
    hist[static_cast<size_t>(b)].push_back(m);
  }
  std::vector<size_t> order(static_cast<size_t>(bins));
  for (size_t b = 0; b < order.size(); ++b) order[b] = b;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return hist[a].size() > hist[b].size(); });
  std::vector<Match> kept;
  const size_t largest = hist[order[0]].size();
  for (size_t k = 0; k < std::min<size_t>(3, order.size()); ++k) {
    const auto& bin = hist[order[k]];
    if (bin.empty() || (k > 0 && bin.size() < largest / 10)) continue;
    for (size_t m : bin) kept.push_back(matches[m]);
  }
  std::sort(kept.begin(), kept.end(), [](const Match& a, const Match& b) { return a.c < b.c; });
  out.orb_matches = static_cast<int>(kept.size());
  out.ms_matching = core::msSince(t0);
  if (out.orb_matches < params.min_inliers) {
    out.verdict = "too few ORB matches";
    return out;
  }
  // 3. SE3 RANSAC: candidate camera points into the query camera.
  const auto t1 = std::chrono::steady_clock::now();
  const auto sigma2 = [&](int octave) { return std::pow(scale_factor, 2.0 * octave); };
  auto inliersOf = [&](const Eigen::Isometry3d& T, std::vector<size_t>* list) {
    int n = 0;
    const Eigen::Isometry3d Ti = T.inverse();
    for (size_t m = 0; m < kept.size(); ++m) {
      const Point& a = pq[static_cast<size_t>(kept[m].q)];
      const Point& b = pc[static_cast<size_t>(kept[m].c)];
      const auto& ka = kq.keypoints[static_cast<size_t>(a.index)];
      const auto& kb = kc.keypoints[static_cast<size_t>(b.index)];
      if (reprojectionError2(T * b.xyz, ka, query.camera) > params.ransac_chi2 * sigma2(ka.octave)) continue;
      if (reprojectionError2(Ti * a.xyz, kb, candidate.camera) > params.ransac_chi2 * sigma2(kb.octave)) continue;
      ++n;
      if (list) list->push_back(m);
    }
    return n;
  };
  std::mt19937 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, kept.size() - 1);
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  int best_n = -1;
  for (int it = 0; it < params.ransac_iterations; ++it) {
    size_t s[3] = {pick(rng), pick(rng), pick(rng)};
    if (s[0] == s[1] || s[0] == s[2] || s[1] == s[2]) continue;
    std::vector<Eigen::Vector3d> src, dst;
    for (size_t k : s) {
      src.push_back(pc[static_cast<size_t>(kept[k].c)].xyz);
      dst.push_back(pq[static_cast<size_t>(kept[k].q)].xyz);
    }
    // A degenerate (nearly collinear) sample gives no rotation.
    if ((src[1] - src[0]).cross(src[2] - src[0]).norm() < 1e-3) continue;
    const core::Sim3 S = core::umeyama(src, dst, false);
    if (!S.R.allFinite() || !S.t.allFinite()) continue;
    const Eigen::Isometry3d T = S.isometry();
    const int n = inliersOf(T, nullptr);
    if (n > best_n) {
      best_n = n;
      best_T = T;
    }
  }
  std::vector<size_t> inl;
  if (best_n >= 3) {
    inliersOf(best_T, &inl);
    // Refine on every inlier, twice (the inlier set may grow).
    for (int r = 0; r < 2 && inl.size() >= 3; ++r) {
      std::vector<Eigen::Vector3d> src, dst;
      for (size_t m : inl) {
        src.push_back(pc[static_cast<size_t>(kept[m].c)].xyz);
        dst.push_back(pq[static_cast<size_t>(kept[m].q)].xyz);
      }
      const core::Sim3 S = core::umeyama(src, dst, false);
      if (!S.R.allFinite() || !S.t.allFinite()) break;
      std::vector<size_t> again;
      inliersOf(S.isometry(), &again);
      if (again.size() < inl.size()) break;
      best_T = S.isometry();
      inl = std::move(again);
    }
  }
  out.ransac_inliers = static_cast<int>(inl.size());
  out.ms_ransac = core::msSince(t1);
  if (out.ransac_inliers < params.min_inliers) {
    out.verdict = "too few RANSAC inliers";
    return out;
  }
  out.accepted = true;
  out.verdict = "accepted";
  out.T_query_candidate = best_T;
  return out;
}

namespace {
/** Whether a sample of camera a's view lies in camera b's (see viewsCanShare). */
bool sampleSeen(const Eigen::Isometry3d& T_wc_a, const map::Camera& a, const Eigen::Isometry3d& T_wc_b, const map::Camera& b, double max_depth_m,
                double max_view_angle_deg, double slack_m, double slack_deg) {
  const Eigen::Isometry3d T_bw = T_wc_b.inverse();
  const double deg = M_PI / 180;
  // b's field of view as angles from its axis (pixel edges), in x and y.
  const double bx_lo = std::atan2(-b.cx - 0.5, b.fx), bx_hi = std::atan2(b.width - 0.5 - b.cx, b.fx);
  const double by_lo = std::atan2(-b.cy - 0.5, b.fy), by_hi = std::atan2(b.height - 0.5 - b.cy, b.fy);
  for (int iu = 0; iu < 7; ++iu)
    for (int iv = 0; iv < 5; ++iv) {
      const double u = -0.5 + a.width * iu / 6.0, v = -0.5 + a.height * iv / 4.0;
      const Eigen::Vector3d ray((u - a.cx) / a.fx, (v - a.cy) / a.fy, 1.0);
      for (int k = 1; k <= 10; ++k) {
        const double z = max_depth_m * k / 10.0;
        const Eigen::Vector3d p_w = T_wc_a * (ray * z);
        const Eigen::Vector3d q = T_bw * p_w;
        const double dist = q.norm();
        if (dist < 1e-9 || dist > max_depth_m + slack_m) continue;
        const double delta = slack_deg * deg + std::atan(slack_m / dist);
        if (q.z() <= 0 && delta < M_PI / 2) continue;  // behind b
        const double ax = std::atan2(q.x(), q.z()), ay = std::atan2(q.y(), q.z());
        if (ax < bx_lo - delta || ax > bx_hi + delta || ay < by_lo - delta || ay > by_hi + delta) continue;
        const Eigen::Vector3d ra = p_w - T_wc_a.translation(), rb = p_w - T_wc_b.translation();
        const double angle = std::acos(std::clamp(ra.dot(rb) / (ra.norm() * rb.norm()), -1.0, 1.0));
        if (angle <= max_view_angle_deg * deg + delta) return true;
      }
    }
  return false;
}
}  // namespace

bool viewsCanShare(const Eigen::Isometry3d& T_wc_a, const map::Camera& camera_a, const Eigen::Isometry3d& T_wc_b, const map::Camera& camera_b,
                   double max_depth_m, double max_view_angle_deg, double slack_m, double slack_deg) {
  return sampleSeen(T_wc_a, camera_a, T_wc_b, camera_b, max_depth_m, max_view_angle_deg, slack_m, slack_deg) ||
         sampleSeen(T_wc_b, camera_b, T_wc_a, camera_a, max_depth_m, max_view_angle_deg, slack_m, slack_deg);
}

}  // namespace orbis::multiagent
