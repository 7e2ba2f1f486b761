#include "orbis/map/Map.h"

#include <algorithm>
#include <set>

#include "orbis/core/Error.h"
#include "orbis/map/Events.h"

namespace orbis::map {

namespace {
/** A point moved with the world (position, viewing direction, scale-invariance range). */
void movePoint(MapPoint& p, const core::Sim3& S) {
  p.position = S.apply(p.position);
  p.normal = S.R * p.normal;
  p.min_distance *= S.scale;
  p.max_distance *= S.scale;
}
KeyFramePose poseOf(const KeyFrame& kf, const Eigen::Isometry3d& T_cw) { return {kf.id, kf.frame_id, kf.time_s, T_cw}; }
}  // namespace

Event Map::event(EventKind kind) const {
  Event e;
  e.kind = kind;
  e.map = id_;
  e.generation = generation_;
  return e;
}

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

void Map::shiftDisparities(double delta_px) {
  if (delta_px == 0) return;
  for (auto& [id, kf] : keyframes_) map::shiftDisparities(kf.features.keypoints, kf.u_right, kf.depth_m, delta_px);
  disparity_offset_px_ += delta_px;
}

long Map::addKeyFrame(const Frame& f) {
  KeyFrame kf;
  kf.id = makeId(id_, next_kf_++);
  kf.frame_id = f.id;
  kf.time_s = f.time_s;
  kf.T_cw = f.T_cw;
  kf.features = f.features;
  kf.u_right = f.u_right;
  kf.depth_m = f.depth_m;
  kf.close = f.close;
  if (keyframes_.empty()) disparity_offset_px_ = f.disparity_offset_px;
  else map::shiftDisparities(kf.features.keypoints, kf.u_right, kf.depth_m, disparity_offset_px_ - f.disparity_offset_px);
  kf.bow = f.bow;
  kf.fv = f.fv;
  kf.map_points.assign(f.size(), -1);
  kf.grid = f.grid;
  kf.grid_cell_w = f.grid_cell_w;
  kf.grid_cell_h = f.grid_cell_h;
  kf.image_left = f.left;
  kf.image_right = f.right;
  kf.sensors = f.sensors;
  const long id = kf.id;
  keyframes_.emplace(id, std::move(kf));
  return id;
}

long Map::addMapPoint(const Eigen::Vector3d& position, long keyframe, int keypoint) {
  MapPoint p;
  p.id = makeId(id_, next_point_++);
  p.position = position;
  p.reference_keyframe = keyframe;
  p.first_keyframe = keyframe;
  const long id = p.id;
  points_.emplace(id, std::move(p));
  addObservation(id, keyframe, keypoint);
  return id;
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
  // The map's first keyframe is the spanning tree's root: it takes no parent (else 0 <-> 1 would
  // be a cycle, as ORB-SLAM's mnId != 0 check avoids).
  if (kf.parent < 0 && best >= 0 && best != keyframe && keyframe != keyframes_.begin()->first) kf.parent = best;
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

CorrectionResult Map::applyCorrection(const PoseCorrection& c) {
  CorrectionResult r;
  r.rebased = c.base_generation != generation_;
  CorrectionRecord rec;
  if (c.kind == PoseCorrection::Kind::WholeMap) {
    const core::Sim3& S = c.similarity;
    if (scale_fixed_ && std::abs(S.scale - 1.0) > 1e-9)
      throw core::Error("map " + std::to_string(id_) + ": a correction from '" + c.source +
                        "' scales a map whose scale is metric (stereo) by " + std::to_string(S.scale));
    for (auto& [id, kf] : keyframes_) {
      // T_wc' = [R R_wc | s R C + t]; a culled keyframe's pose relative to its parent only scales.
      kf.T_cw = S.applyToCameraPose(kf.T_cw);
      kf.T_c_parent.translation() *= S.scale;
      kf.has_position_prior = false;  // expressed in the old frame
    }
    for (auto& [id, p] : points_) movePoint(p, S);
    r.keyframes = keyframes_.size();
    r.points = points_.size();
    rec.whole_map = true;
    rec.similarity = S;
  } else {
    // Each keyframe moves by its entry's world change; the points it is the reference of follow it.
    std::map<long, core::Sim3> change;
    for (const auto& [id, e] : c.keyframes) {
      auto it = keyframes_.find(id);
      if (it == keyframes_.end() || it->second.bad) {
        ++r.skipped_keyframes;
        continue;
      }
      change.emplace(id, PoseCorrection::worldChange(e));
    }
    for (auto& [id, p] : points_) {
      if (p.bad) continue;
      auto it = change.find(p.reference_keyframe);
      if (it == change.end()) continue;
      movePoint(p, it->second);
      ++r.points;
    }
    for (const auto& [id, W] : change) {
      KeyFrame& kf = keyframes_.at(id);
      kf.T_cw = W.applyToCameraPose(kf.T_cw);
      ++r.keyframes;
    }
    // Culled keyframes follow their parent; their relative translation scales with it.
    for (auto& [id, kf] : keyframes_)
      if (kf.bad && kf.parent >= 0)
        if (auto it = change.find(kf.parent); it != change.end()) kf.T_c_parent.translation() *= it->second.scale;
    rec.per_keyframe = std::move(change);
  }
  ++generation_;
  corrections_.push_back(std::move(rec));
  r.applied = true;
  r.generation = generation_;
  Event e = event(EventKind::PosesCorrected);
  e.source = c.source;
  for (const auto& [id, kf] : keyframes_)
    if (!kf.bad && kf.announced && (c.kind == PoseCorrection::Kind::WholeMap || corrections_.back().per_keyframe.count(id)))
      e.keyframes.push_back(poseOf(kf, kf.T_cw));
  post(std::move(e));
  return r;
}

core::Sim3 Map::worldChange(int index, long keyframe) const {
  const CorrectionRecord& rec = corrections_.at(static_cast<size_t>(index));
  if (rec.whole_map) return rec.similarity;
  auto it = rec.per_keyframe.find(keyframe);
  return it == rec.per_keyframe.end() ? core::Sim3() : it->second;
}

double Map::scaleSince(int from, long keyframe) const {
  double s = 1.0;
  for (int i = std::max(0, from); i < corrections(); ++i) s *= worldChange(i, keyframe).scale;
  return s;
}

std::optional<double> Map::medianDepth(const Eigen::Isometry3d& T_cw, const std::vector<long>& points) const {
  std::vector<double> z;
  for (long pid : points)
    if (pid >= 0 && pointIsGood(pid)) z.push_back((T_cw * point(pid).position).z());
  if (z.empty()) return std::nullopt;
  std::nth_element(z.begin(), z.begin() + static_cast<long>(z.size() / 2), z.end());
  return z[z.size() / 2];
}

size_t Map::goodPoints() const {
  size_t n = 0;
  for (const auto& [id, p] : points_) n += p.bad ? 0 : 1;
  return n;
}

void Map::clear() {
  keyframes_.clear();
  points_.clear();
  database_.clear();
}

std::vector<long> Map::pointsOf(const std::vector<long>& keyframes) const {
  std::vector<const KeyFrame*> kfs;
  kfs.reserve(keyframes.size());
  size_t slots = 0;
  for (long kf : keyframes) {
    kfs.push_back(&keyframes_.at(kf));
    slots += kfs.back()->map_points.size();
  }
  // Membership only (the order is the keyframes' own): an open-addressing table of ids, at most
  // half full, instead of a node-based set (one allocation per point, called every frame).
  size_t size = 16;
  while (size < 2 * slots) size *= 2;
  std::vector<long> table(size, -1);
  const size_t mask = size - 1;
  std::vector<long> out;
  for (const KeyFrame* kf : kfs)
    for (long pid : kf->map_points) {
      if (pid < 0) continue;
      size_t h = (static_cast<uint64_t>(pid) * 0x9E3779B97F4A7C15ull) >> 20 & mask;
      while (table[h] >= 0 && table[h] != pid) h = (h + 1) & mask;
      if (table[h] == pid) continue;
      table[h] = pid;
      if (pointIsGood(pid)) out.push_back(pid);
    }
  return out;
}

Eigen::Vector3d KeyFrame::unprojectWorld(int i, double fx, double fy, double cx, double cy) const {
  const auto& p = features.keypoints[static_cast<size_t>(i)].pt;
  const double z = depth_m[static_cast<size_t>(i)];
  return T_cw.inverse() * Eigen::Vector3d((p.x - cx) * z / fx, (p.y - cy) * z / fy, z);
}

Eigen::Isometry3d Map::keyFramePose(long keyframe) const {
  const KeyFrame* kf = &keyframes_.at(keyframe);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();  // accumulated camera <- current keyframe
  for (int guard = 0; kf->bad && kf->parent >= 0 && guard < 100000; ++guard) {
    T = T * kf->T_c_parent;
    kf = &keyframes_.at(kf->parent);
  }
  return T * kf->T_cw;
}

void Map::setBadKeyFrame(long id) {
  auto& kf = keyframes_.at(id);
  if (kf.bad) return;
  database_.erase(id, kf.bow);  // first: it needs the bag of words
  for (const auto& [other, n] : kf.covisibility) keyframes_.at(other).covisibility.erase(id);
  kf.covisibility.clear();
  for (size_t i = 0; i < kf.map_points.size(); ++i)
    if (kf.map_points[i] >= 0 && pointIsGood(kf.map_points[i])) eraseObservation(kf.map_points[i], id);
  // Children move to this keyframe's parent; the pose is kept relative to the parent.
  long parent = kf.parent;
  while (parent >= 0 && keyframes_.at(parent).bad) parent = keyframes_.at(parent).parent;
  for (auto& [cid, child] : keyframes_)
    if (child.parent == id) child.parent = parent;
  if (parent >= 0) kf.T_c_parent = kf.T_cw * keyframes_.at(parent).T_cw.inverse();
  kf.parent = parent;
  kf.bad = true;
  // Free what a culled keyframe no longer needs.
  kf.features = {};
  kf.u_right.clear();
  kf.depth_m.clear();
  kf.close.clear();
  kf.map_points.clear();
  kf.bow.clear();
  kf.fv.clear();
  kf.grid.clear();
  kf.image_left.release();
  kf.image_right.release();
  kf.sensors = {};
  if (kf.announced) {
    Event e = event(EventKind::KeyFrameCulled);
    e.keyframes.push_back(poseOf(kf, keyFramePose(id)));
    e.parent = parent;
    post(std::move(e));
  }
}

void Map::replacePoint(long old_id, long new_id) {
  if (old_id == new_id || !pointIsGood(old_id) || !pointIsGood(new_id)) return;
  auto obs = points_.at(old_id).observations;
  auto& np = points_.at(new_id);
  auto& op = points_.at(old_id);
  for (const auto& [kfid, idx] : obs) {
    auto& kf = keyframes_.at(kfid);
    if (np.observations.count(kfid)) {
      if (kf.map_points[static_cast<size_t>(idx)] == old_id) kf.map_points[static_cast<size_t>(idx)] = -1;
    } else {
      np.observations[kfid] = idx;
      kf.map_points[static_cast<size_t>(idx)] = new_id;
    }
  }
  np.visible += op.visible;
  np.found += op.found;
  op.observations.clear();
  op.bad = true;
}

void Map::addToDatabase(long id) { database_.add(id, keyframes_.at(id).bow); }

void Map::post(Event&& e) const {
  if (sink_) sink_(std::move(e));
}

void Map::postMapStarted() { post(event(EventKind::MapStarted)); }

void Map::announceKeyFrame(long id) {
  KeyFrame& kf = keyframes_.at(id);
  if (kf.announced || kf.bad) return;
  kf.announced = true;
  Event e = event(EventKind::KeyFrameInserted);
  e.keyframes.push_back(poseOf(kf, kf.T_cw));
  e.left = std::move(kf.image_left);  // a moved-from cv::Mat is empty: the keyframe keeps no image
  e.right = std::move(kf.image_right);
  e.sensors = std::move(kf.sensors);
  kf.sensors = {};
  e.parent = kf.parent;
  e.disparity_offset_px = disparity_offset_px_;
  e.covisible = bestCovisible(id, kf.covisibility.size());
  for (long pid : kf.map_points) e.map_points += pid >= 0 && pointIsGood(pid) ? 1 : 0;
  post(std::move(e));
}

void Map::announceRefined(const std::vector<long>& ids) {
  Event e = event(EventKind::KeyFramesRefined);
  for (long id : ids) {
    auto it = keyframes_.find(id);
    if (it != keyframes_.end() && !it->second.bad && it->second.announced) e.keyframes.push_back(poseOf(it->second, it->second.T_cw));
  }
  if (!e.keyframes.empty()) post(std::move(e));
}

}  // namespace orbis::map
