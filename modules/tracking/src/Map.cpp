#include "orbis/tracking/Map.h"

#include <algorithm>

namespace orbis::tracking {

Frame KeyFrame::asFrame() const {
  Frame f;
  f.id = frame_id;
  f.time_s = time_s;
  f.features = features;
  f.u_right = u_right;
  f.depth_m = depth_m;
  f.map_points = map_points;
  f.outlier.assign(map_points.size(), false);
  f.T_cw = T_cw;
  f.has_pose = true;
  f.grid = grid;
  f.grid_cell_w = grid_cell_w;
  f.grid_cell_h = grid_cell_h;
  return f;
}

long Map::addKeyFrame(const Frame& f) {
  KeyFrame kf;
  kf.id = next_kf_++;
  kf.frame_id = f.id;
  kf.time_s = f.time_s;
  kf.T_cw = f.T_cw;
  kf.features = f.features;
  kf.u_right = f.u_right;
  kf.depth_m = f.depth_m;
  kf.map_points.assign(f.size(), -1);
  kf.grid = f.grid;
  kf.grid_cell_w = f.grid_cell_w;
  kf.grid_cell_h = f.grid_cell_h;
  keyframes_.emplace(kf.id, std::move(kf));
  return next_kf_ - 1;
}

long Map::addMapPoint(const Eigen::Vector3d& position, long keyframe, int keypoint) {
  MapPoint p;
  p.id = next_point_++;
  p.position = position;
  p.reference_keyframe = keyframe;
  p.first_keyframe = keyframe;
  points_.emplace(p.id, std::move(p));
  addObservation(next_point_ - 1, keyframe, keypoint);
  return next_point_ - 1;
}

void Map::addObservation(long point, long keyframe, int keypoint) {
  auto& p = points_.at(point);
  auto& kf = keyframes_.at(keyframe);
  p.observations[keyframe] = keypoint;
  kf.map_points[static_cast<size_t>(keypoint)] = point;
}

void Map::eraseObservation(long point, long keyframe) {
  auto& p = points_.at(point);
  auto it = p.observations.find(keyframe);
  if (it == p.observations.end()) return;
  auto& kf = keyframes_.at(keyframe);
  if (kf.map_points[static_cast<size_t>(it->second)] == point) kf.map_points[static_cast<size_t>(it->second)] = -1;
  p.observations.erase(it);
  if (p.reference_keyframe == keyframe && !p.observations.empty()) p.reference_keyframe = p.observations.begin()->first;
  if (p.observations.size() <= 1) setBad(point);
}

void Map::setBad(long point) {
  auto& p = points_.at(point);
  p.bad = true;
  for (const auto& [kf, idx] : p.observations) {
    auto& k = keyframes_.at(kf);
    if (k.map_points[static_cast<size_t>(idx)] == point) k.map_points[static_cast<size_t>(idx)] = -1;
  }
  p.observations.clear();
}

void Map::erasePoint(long id) { points_.erase(id); }

void Map::updatePoint(long point, const features::OrbExtractor& orb) {
  auto& p = points_.at(point);
  if (p.bad || p.observations.empty()) return;
  std::vector<cv::Mat> descs;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (const auto& [kfid, idx] : p.observations) {
    const auto& kf = keyframes_.at(kfid);
    descs.push_back(kf.features.descriptors.row(idx));
    normal += (p.position - kf.centre()).normalized();
  }
  p.normal = normal.normalized();
  // Distinctive descriptor: the one with the least median distance to the others.
  int best = 0, best_median = INT32_MAX;
  for (size_t i = 0; i < descs.size(); ++i) {
    std::vector<int> d;
    for (size_t j = 0; j < descs.size(); ++j)
      if (i != j) d.push_back(features::descriptorDistance(descs[i], descs[j]));
    int median = 0;
    if (!d.empty()) {
      std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
      median = d[d.size() / 2];
    }
    if (median < best_median) {
      best_median = median;
      best = static_cast<int>(i);
    }
  }
  p.descriptor = descs[static_cast<size_t>(best)].clone();
  const auto& ref = keyframes_.at(p.reference_keyframe);
  const int level = ref.features.keypoints[static_cast<size_t>(p.observations.at(p.reference_keyframe))].octave;
  const double dist = (p.position - ref.centre()).norm();
  p.max_distance = dist * orb.scales()[static_cast<size_t>(level)];
  p.min_distance = p.max_distance / orb.scales().back();
}

void Map::updateConnections(long keyframe) {
  auto& kf = keyframes_.at(keyframe);
  std::map<long, int> counts;
  for (long pid : kf.map_points) {
    if (pid < 0 || !pointIsGood(pid)) continue;
    for (const auto& [other, idx] : points_.at(pid).observations)
      if (other != keyframe) counts[other]++;
  }
  // ORB-SLAM keeps links with at least 15 shared points (or the strongest one).
  std::map<long, int> links;
  long best = -1;
  int best_count = 0;
  for (const auto& [other, n] : counts) {
    if (n > best_count) {
      best = other;
      best_count = n;
    }
    if (n >= 15) links[other] = n;
  }
  if (links.empty() && best >= 0) links[best] = best_count;
  for (auto& [other, w] : kf.covisibility) keyframes_.at(other).covisibility.erase(keyframe);
  kf.covisibility = links;
  for (const auto& [other, n] : links) keyframes_.at(other).covisibility[keyframe] = n;
  if (kf.parent < 0 && best >= 0 && best != keyframe) kf.parent = best;
}

std::vector<long> Map::bestCovisible(long keyframe, size_t n) const {
  std::vector<std::pair<int, long>> v;
  for (const auto& [other, w] : keyframes_.at(keyframe).covisibility)
    if (!keyframes_.at(other).bad) v.emplace_back(w, other);
  std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  std::vector<long> out;
  for (size_t i = 0; i < v.size() && i < n; ++i) out.push_back(v[i].second);
  return out;
}

void Map::correctKeyFramePose(long keyframe, const Eigen::Isometry3d& T_cw) {
  auto& kf = keyframes_.at(keyframe);
  const Eigen::Isometry3d correction = T_cw.inverse() * kf.T_cw;  // old camera -> new world
  for (auto& [id, p] : points_)
    if (!p.bad && p.reference_keyframe == keyframe) p.position = correction * p.position;
  kf.T_cw = T_cw;
}

size_t Map::goodPoints() const {
  size_t n = 0;
  for (const auto& [id, p] : points_) n += p.bad ? 0 : 1;
  return n;
}

void Map::clear() {
  keyframes_.clear();
  points_.clear();
}

void Map::announce(long keyframe) const {
  for (const auto& l : listeners_) l(keyframe);
}

}  // namespace orbis::tracking
