#include "orbis/tracking/Matcher.h"

#include "orbis/core/Sim3.h"

#include "MatchGeometry.h"

#include <array>
#include <cmath>
#include <set>

namespace orbis::tracking {

namespace {
Eigen::Vector3d project(const Eigen::Isometry3d& T_cw, const Eigen::Vector3d& X, const Camera& cam, bool& ok) {
  const Eigen::Vector3d c = T_cw * X;
  ok = c.z() > 0;
  if (!ok) return {};
  const double u = cam.fx * c.x() / c.z() + cam.cx, v = cam.fy * c.y() / c.z() + cam.cy;
  ok = cam.inImage(u, v);
  return {u, v, u - cam.bf() / c.z()};
}
}  // namespace

int searchByProjection(Frame& cur, const Frame& last, const Map& map, const Camera& cam,
                       const features::OrbExtractor& orb, double radius) {
  int found = 0;
  RotationConsistency rotation;
  const int top = orb.levels() - 1;
  for (size_t i = 0; i < last.size(); ++i) {
    const long pid = last.map_points[i];
    if (pid < 0 || last.outlier[i] || !map.pointIsGood(pid)) continue;
    const auto& mp = map.point(pid);
    bool ok;
    const Eigen::Vector3d uvr = project(cur.T_cw, mp.position, cam, ok);
    if (!ok) continue;
    const int level = last.features.keypoints[i].octave;
    const double r = radius * orb.scales()[static_cast<size_t>(level)];
    int best = 256, best_idx = -1;
    for (int j : cur.featuresInArea(uvr.x(), uvr.y(), r, std::max(0, level - 1), std::min(top, level + 1))) {
      if (cur.map_points[static_cast<size_t>(j)] >= 0) continue;
      if (cur.u_right[static_cast<size_t>(j)] >= 0 && std::abs(uvr.z() - cur.u_right[static_cast<size_t>(j)]) > r) continue;
      const int d = features::descriptorDistance(mp.descriptor.ptr<uint8_t>(), cur.features.descriptors.ptr<uint8_t>(j));
      if (d < best) {
        best = d;
        best_idx = j;
      }
    }
    if (best_idx >= 0 && best <= kThHigh) {
      cur.map_points[static_cast<size_t>(best_idx)] = pid;
      rotation.add(last.features.keypoints[i].angle, cur.features.keypoints[static_cast<size_t>(best_idx)].angle, best_idx);
      ++found;
    }
  }
  for (int j : rotation.rejected()) {
    cur.map_points[static_cast<size_t>(j)] = -1;
    --found;
  }
  return found;
}

int searchByProjection(Frame& f, const std::vector<long>& points, Map& map, const Camera& cam,
                       const features::OrbExtractor& orb, double radius_factor, bool count_visible) {
  std::set<long> in_frame;
  for (long pid : f.map_points)
    if (pid >= 0) in_frame.insert(pid);
  const Eigen::Vector3d centre = f.centre();
  const double log_scale = std::log(orb.scaleFactor());
  int found = 0;
  for (long pid : points) {
    if (in_frame.count(pid) || !map.pointIsGood(pid)) continue;
    auto& mp = map.point(pid);
    bool ok;
    const Eigen::Vector3d uvr = project(f.T_cw, mp.position, cam, ok);
    if (!ok) continue;
    const Eigen::Vector3d ray = mp.position - centre;
    const double dist = ray.norm();
    if (dist < 0.8 * mp.min_distance || dist > 1.2 * mp.max_distance) continue;
    if (ray.dot(mp.normal) < 0.5 * dist) continue;  // viewing angle over 60 degrees
    if (count_visible) mp.visible++;
    const int level = std::clamp(static_cast<int>(std::ceil(std::log(mp.max_distance / dist) / log_scale)), 0, orb.levels() - 1);
    // Window: 2.5 px for a frontal view, 4 px otherwise, times the level's scale and the factor.
    const double r = radius_factor * (ray.dot(mp.normal) > 0.998 * dist ? 2.5 : 4.0) * orb.scales()[static_cast<size_t>(level)];
    int best = 256, best_level = -1, second = 256, second_level = -1, best_idx = -1;
    for (int j : f.featuresInArea(uvr.x(), uvr.y(), r, level - 1, level)) {
      const long other = f.map_points[static_cast<size_t>(j)];
      if (other >= 0 && map.pointIsGood(other) && map.point(other).observations.size() > 0) continue;
      if (f.u_right[static_cast<size_t>(j)] >= 0 && std::abs(uvr.z() - f.u_right[static_cast<size_t>(j)]) > r) continue;
      const int d = features::descriptorDistance(mp.descriptor.ptr<uint8_t>(), f.features.descriptors.ptr<uint8_t>(j));
      const int lv = f.features.keypoints[static_cast<size_t>(j)].octave;
      if (d < best) {
        second = best;
        second_level = best_level;
        best = d;
        best_level = lv;
        best_idx = j;
      } else if (d < second) {
        second = d;
        second_level = lv;
      }
    }
    if (best_idx < 0 || best > kThHigh) continue;
    if (best_level == second_level && best > 0.8 * second) continue;
    f.map_points[static_cast<size_t>(best_idx)] = pid;
    ++found;
  }
  return found;
}

namespace {
/** Calls fn(kf1 indices, kf2 indices) for every vocabulary node both feature vectors share. */
template <class Fn>
void forEachSharedNode(const features::FeatureVector& a, const features::FeatureVector& b, Fn fn) {
  auto ia = a.begin();
  auto ib = b.begin();
  while (ia != a.end() && ib != b.end()) {
    if (ia->first < ib->first) {
      ++ia;
    } else if (ib->first < ia->first) {
      ++ib;
    } else {
      fn(ia->second, ib->second);
      ++ia;
      ++ib;
    }
  }
}

/** Keyframe map points to frame keypoints, comparing each keyframe feature of a group only with
 * the frame features of the same group (ratio test, distance <= kThLow, one match per frame
 * keypoint, rotation check). `for_each_group(fn)` calls fn(keyframe indices, frame indices). */
template <class Groups>
int matchKeyFrameGroups(Frame& f, const KeyFrame& kf, const Map& map, double ratio, Groups for_each_group) {
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  std::vector<int> best_for_frame(f.size(), 257), source(f.size(), -1);
  for_each_group([&](const std::vector<int>& kf_indices, const std::vector<int>& frame_indices) {
    for (int i : kf_indices) {
      const long pid = kf.map_points[static_cast<size_t>(i)];
      if (pid < 0 || !map.pointIsGood(pid)) continue;
      const cv::Mat d0 = kf.features.descriptors.row(i);
      int best = 256, second = 256, best_j = -1;
      for (int j : frame_indices) {
        const int d = features::descriptorDistance(d0.ptr<uint8_t>(), f.features.descriptors.ptr<uint8_t>(j));
        if (d < best) {
          second = best;
          best = d;
          best_j = j;
        } else if (d < second) {
          second = d;
        }
      }
      if (best_j < 0 || best > kThLow || best > ratio * second) continue;
      if (best >= best_for_frame[static_cast<size_t>(best_j)]) continue;
      best_for_frame[static_cast<size_t>(best_j)] = best;
      f.map_points[static_cast<size_t>(best_j)] = pid;
      source[static_cast<size_t>(best_j)] = i;
    }
  });
  RotationConsistency rotation;
  for (int j = 0; j < static_cast<int>(f.size()); ++j)
    if (f.map_points[static_cast<size_t>(j)] >= 0)
      rotation.add(kf.features.keypoints[static_cast<size_t>(source[static_cast<size_t>(j)])].angle,
                   f.features.keypoints[static_cast<size_t>(j)].angle, j);
  for (int j : rotation.rejected()) f.map_points[static_cast<size_t>(j)] = -1;
  int found = 0;
  for (long pid : f.map_points) found += pid >= 0 ? 1 : 0;
  return found;
}

std::vector<int> allIndices(size_t n) {
  std::vector<int> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<int>(i);
  return v;
}
}  // namespace

int searchKeyFrame(Frame& f, const KeyFrame& kf, const Map& map, double ratio) {
  const std::vector<int> kf_all = allIndices(kf.map_points.size()), frame_all = allIndices(f.size());
  return matchKeyFrameGroups(f, kf, map, ratio, [&](auto fn) { fn(kf_all, frame_all); });
}

int searchMutualBest(Frame& f, const std::vector<long>& points, const Map& map, double ratio, int max_distance) {
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  const size_t n = f.size();
  // Per frame keypoint: best and second-best point; per point: best keypoint.
  std::vector<int> best_f(n, 256), second_f(n, 256), best_f_point(n, -1);
  std::vector<int> best_p(points.size(), 256), second_p(points.size(), 256), best_p_kp(points.size(), -1);
  for (size_t p = 0; p < points.size(); ++p) {
    const cv::Mat& d0 = map.point(points[p]).descriptor;
    if (d0.empty()) continue;
    for (size_t j = 0; j < n; ++j) {
      const int d = features::descriptorDistance(d0.ptr<uint8_t>(), f.features.descriptors.ptr<uint8_t>(static_cast<int>(j)));
      if (d < best_p[p]) second_p[p] = best_p[p], best_p[p] = d, best_p_kp[p] = static_cast<int>(j);
      else if (d < second_p[p]) second_p[p] = d;
      if (d < best_f[j]) second_f[j] = best_f[j], best_f[j] = d, best_f_point[j] = static_cast<int>(p);
      else if (d < second_f[j]) second_f[j] = d;
    }
  }
  int found = 0;
  for (size_t p = 0; p < points.size(); ++p) {
    const int j = best_p_kp[p];
    if (j < 0 || best_f_point[static_cast<size_t>(j)] != static_cast<int>(p) || best_p[p] > max_distance) continue;
    if (best_p[p] >= ratio * second_p[p] || best_f[static_cast<size_t>(j)] >= ratio * second_f[static_cast<size_t>(j)]) continue;
    f.map_points[static_cast<size_t>(j)] = points[p];
    ++found;
  }
  return found;
}

int searchByBoW(Frame& f, const KeyFrame& kf, const Map& map, double ratio) {
  if (f.fv.empty() || kf.fv.empty()) return searchKeyFrame(f, kf, map, ratio);
  return matchKeyFrameGroups(f, kf, map, ratio, [&](auto fn) { forEachSharedNode(kf.fv, f.fv, fn); });
}

std::vector<std::pair<int, int>> searchForTriangulation(const KeyFrame& kf1, const KeyFrame& kf2, const Eigen::Matrix3d& F12,
                                                        const features::OrbExtractor& orb, const Camera& cam) {
  // Epipole of camera 1 in image 2: monocular pairs too close to it have no parallax.
  const Eigen::Vector3d c1_in_2 = kf2.T_cw * kf1.centre();
  const double ex = cam.fx * c1_in_2.x() / c1_in_2.z() + cam.cx, ey = cam.fy * c1_in_2.y() / c1_in_2.z() + cam.cy;
  std::vector<int> match12(kf1.features.keypoints.size(), -1), best_dist2(kf2.features.keypoints.size(), 257);
  std::vector<int> owner2(kf2.features.keypoints.size(), -1);
  forEachSharedNode(kf1.fv, kf2.fv, [&](const std::vector<int>& nodes1, const std::vector<int>& nodes2) {
    for (int i1 : nodes1) {
      if (kf1.map_points[static_cast<size_t>(i1)] >= 0) continue;
      const auto& k1 = kf1.features.keypoints[static_cast<size_t>(i1)];
      const bool stereo1 = kf1.stereo(i1);
      const Eigen::Vector3d line = F12.transpose() * Eigen::Vector3d(k1.pt.x, k1.pt.y, 1.0);  // in image 2
      const double line_norm2 = line.x() * line.x() + line.y() * line.y();
      if (line_norm2 <= 0) continue;
      const cv::Mat d1 = kf1.features.descriptors.row(i1);
      int best = kThLow + 1, best_i2 = -1;
      for (int i2 : nodes2) {
        if (kf2.map_points[static_cast<size_t>(i2)] >= 0) continue;
        const int d = features::descriptorDistance(d1.ptr<uint8_t>(), kf2.features.descriptors.ptr<uint8_t>(i2));
        if (d > kThLow || d >= best) continue;
        const auto& k2 = kf2.features.keypoints[static_cast<size_t>(i2)];
        if (!stereo1 && !kf2.stereo(i2)) {
          const double dx = ex - k2.pt.x, dy = ey - k2.pt.y;
          if (dx * dx + dy * dy < 100 * orb.scales()[static_cast<size_t>(k2.octave)]) continue;
        }
        const double num = line.x() * k2.pt.x + line.y() * k2.pt.y + line.z();
        if (num * num / line_norm2 >= 3.84 * orb.sigma2()[static_cast<size_t>(k2.octave)]) continue;
        best = d;
        best_i2 = i2;
      }
      if (best_i2 < 0) continue;
      if (best >= best_dist2[static_cast<size_t>(best_i2)]) continue;
      if (owner2[static_cast<size_t>(best_i2)] >= 0) match12[static_cast<size_t>(owner2[static_cast<size_t>(best_i2)])] = -1;
      best_dist2[static_cast<size_t>(best_i2)] = best;
      owner2[static_cast<size_t>(best_i2)] = i1;
      match12[static_cast<size_t>(i1)] = best_i2;
    }
  });
  RotationConsistency rotation;
  for (int i1 = 0; i1 < static_cast<int>(match12.size()); ++i1)
    if (match12[static_cast<size_t>(i1)] >= 0)
      rotation.add(kf1.features.keypoints[static_cast<size_t>(i1)].angle,
                   kf2.features.keypoints[static_cast<size_t>(match12[static_cast<size_t>(i1)])].angle, i1);
  for (int i1 : rotation.rejected()) match12[static_cast<size_t>(i1)] = -1;
  std::vector<std::pair<int, int>> out;
  for (int i1 = 0; i1 < static_cast<int>(match12.size()); ++i1)
    if (match12[static_cast<size_t>(i1)] >= 0) out.emplace_back(i1, match12[static_cast<size_t>(i1)]);
  return out;
}

int fuse(long target, const std::vector<long>& points, Map& map, const Camera& cam, const features::OrbExtractor& orb,
         const std::vector<double>& inv_sigma2, double radius_px) {
  const double log_scale = std::log(orb.scaleFactor());
  int fused = 0;
  for (long pid : points) {
    if (!map.pointIsGood(pid)) continue;
    const KeyFrame& kf = map.keyframe(target);
    const MapPoint& mp = map.point(pid);
    if (mp.observations.count(target)) continue;
    bool ok;
    const Eigen::Vector3d uvr = project(kf.T_cw, mp.position, cam, ok);
    if (!ok) continue;
    const Eigen::Vector3d ray = mp.position - kf.centre();
    const double dist = ray.norm();
    if (dist < 0.8 * mp.min_distance || dist > 1.2 * mp.max_distance) continue;
    if (ray.dot(mp.normal) < 0.5 * dist) continue;
    const int level = std::clamp(static_cast<int>(std::ceil(std::log(mp.max_distance / dist) / log_scale)), 0, orb.levels() - 1);
    const double r = radius_px * orb.scales()[static_cast<size_t>(level)];
    int best = 256, best_idx = -1;
    for (int j : featuresInGrid(kf.grid, kf.grid_cell_w, kf.grid_cell_h, kf.features.keypoints, uvr.x(), uvr.y(), r, -1, -1)) {
      const auto& k = kf.features.keypoints[static_cast<size_t>(j)];
      if (k.octave < level - 1 || k.octave > level) continue;
      const double du = uvr.x() - k.pt.x, dv = uvr.y() - k.pt.y;
      double e2 = du * du + dv * dv, th = core::kChi2MonoRounded;
      if (kf.stereo(j)) {
        const double dr = uvr.z() - kf.u_right[static_cast<size_t>(j)];
        e2 += dr * dr;
        th = core::kChi2StereoRounded;
      }
      if (e2 * inv_sigma2[static_cast<size_t>(k.octave)] > th) continue;
      const int d = features::descriptorDistance(mp.descriptor.ptr<uint8_t>(), kf.features.descriptors.ptr<uint8_t>(j));
      if (d < best) {
        best = d;
        best_idx = j;
      }
    }
    if (best_idx < 0 || best > kThLow) continue;
    const long existing = kf.map_points[static_cast<size_t>(best_idx)];
    if (existing >= 0 && map.pointIsGood(existing)) {
      if (map.point(existing).observations.size() > mp.observations.size()) map.replacePoint(pid, existing);
      else map.replacePoint(existing, pid);
    } else {
      map.addObservation(pid, target, best_idx);
    }
    ++fused;
  }
  return fused;
}

}  // namespace orbis::tracking
