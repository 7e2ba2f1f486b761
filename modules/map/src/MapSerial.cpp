#include "orbis/map/MapSerial.h"

#include <cstring>

namespace orbis::map {

namespace {

void writeMat(core::BinaryWriter& w, const cv::Mat& m) {
  w.i32(m.rows);
  w.i32(m.cols);
  w.i32(m.type());
  if (m.empty()) return;
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  w.raw(c.data, c.total() * c.elemSize());
}

cv::Mat readMat(core::BinaryReader& r, const char* field) {
  const int rows = r.i32(field), cols = r.i32(field), type = r.i32(field);
  if (rows < 0 || cols < 0 || rows > (1 << 24) || cols > (1 << 16)) r.fail(std::string("corrupt size of ") + field);
  if (rows == 0 || cols == 0) return cv::Mat();
  if (type != CV_8U) r.fail(std::string("unexpected element type of ") + field + " (" + std::to_string(type) + ", expected 8-bit)");
  // The pixels must be in the section: a size the rest of it cannot hold is corrupt, found before
  // allocating for it (fuzz_mapfile: 16M x 65536 asked OpenCV for a terabyte).
  if (static_cast<uint64_t>(rows) * static_cast<uint64_t>(cols) > r.remaining())
    r.fail(std::string("corrupt size of ") + field + " (" + std::to_string(rows) + "x" + std::to_string(cols) + " bytes, " +
           std::to_string(r.remaining()) + " left)");
  cv::Mat m(rows, cols, type);
  r.raw(m.data, m.total() * m.elemSize(), field);
  return m;
}

template <class T, class F>
void writeVector(core::BinaryWriter& w, const std::vector<T>& v, F each) {
  w.u64(v.size());
  for (const auto& x : v) each(x);
}

void writeBow(core::BinaryWriter& w, const features::BowVector& bow) {
  w.u64(bow.size());
  for (const auto& [word, weight] : bow) {
    w.i32(word);
    w.f64(weight);
  }
}

features::BowVector readBow(core::BinaryReader& r) {
  features::BowVector bow;
  const size_t n = r.count("bag of words", 12);
  for (size_t i = 0; i < n; ++i) {
    const int word = r.i32("word");
    bow[word] = r.f64("word weight");
  }
  return bow;
}

bool samePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return std::memcmp(a.matrix().data(), b.matrix().data(), sizeof(double) * 16) == 0;
}

bool sameMat(const cv::Mat& a, const cv::Mat& b) {
  if (a.rows != b.rows || a.cols != b.cols || a.type() != b.type()) return false;
  if (a.empty()) return true;
  return std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

}  // namespace

void MapSerial::write(core::BinaryWriter& w, const Map& m) {
  w.i32(m.id_);
  w.i64(m.next_kf_);
  w.i64(m.next_point_);
  w.u64(m.generation_);
  w.boolean(m.scale_fixed_);
  w.u64(m.keyframes_.size());
  for (const auto& [id, kf] : m.keyframes_) {
    w.i64(kf.id);
    w.i64(kf.frame_id);
    w.f64(kf.time_s);
    w.pose(kf.T_cw);
    const auto& kps = kf.features.keypoints;
    w.u64(kps.size());
    for (const auto& k : kps) {
      w.f32(k.pt.x);
      w.f32(k.pt.y);
      w.f32(k.size);
      w.f32(k.angle);
      w.f32(k.response);
      w.i32(k.octave);
      w.i32(k.class_id);
    }
    writeMat(w, kf.features.descriptors);
    writeVector(w, kf.u_right, [&](double x) { w.f64(x); });
    writeVector(w, kf.depth_m, [&](double x) { w.f64(x); });
    w.u64(kf.close.size());
    for (bool c : kf.close) w.boolean(c);
    writeVector(w, kf.map_points, [&](long p) { w.i64(p); });
    writeBow(w, kf.bow);
    w.u64(kf.fv.size());
    for (const auto& [node, features] : kf.fv) {
      w.i32(node);
      writeVector(w, features, [&](int i) { w.i32(i); });
    }
    w.u64(kf.grid.size());
    for (const auto& cell : kf.grid) writeVector(w, cell, [&](int i) { w.i32(i); });
    w.f64(kf.grid_cell_w);
    w.f64(kf.grid_cell_h);
    w.u64(kf.covisibility.size());
    for (const auto& [other, weight] : kf.covisibility) {
      w.i64(other);
      w.i32(weight);
    }
    w.i64(kf.parent);
    w.boolean(kf.bad);
    w.pose(kf.T_c_parent);
    w.boolean(kf.has_position_prior);
    w.vec3(kf.prior_position);
    w.vec3(kf.prior_lever);
    w.f64(kf.prior_sigma);
    w.boolean(kf.has_gravity_prior);
    w.vec3(kf.prior_down_camera);
    w.f64(kf.prior_gravity_sigma_rad);
    w.boolean(kf.announced);
  }
  w.u64(m.points_.size());
  for (const auto& [id, p] : m.points_) {
    w.i64(p.id);
    w.vec3(p.position);
    writeMat(w, p.descriptor);
    w.u64(p.observations.size());
    for (const auto& [kf, idx] : p.observations) {
      w.i64(kf);
      w.i32(idx);
    }
    w.vec3(p.normal);
    w.f64(p.min_distance);
    w.f64(p.max_distance);
    w.i64(p.reference_keyframe);
    w.i64(p.first_keyframe);
    w.i32(p.visible);
    w.i32(p.found);
    w.boolean(p.bad);
  }
  const auto& inverted = m.database_.inverted();
  w.u64(inverted.size());
  for (const auto& [word, kfs] : inverted) {
    w.i32(word);
    writeVector(w, kfs, [&](long k) { w.i64(k); });
  }
}

void MapSerial::read(core::BinaryReader& r, Map& m) {
  if (!m.keyframes_.empty() || !m.points_.empty()) r.fail("internal: the map to read into is not empty");
  const int id = r.i32("map id");
  if (id != m.id_) r.fail("map id " + std::to_string(id) + " where map " + std::to_string(m.id_) + " was expected");
  m.next_kf_ = r.i64("keyframe counter");
  m.next_point_ = r.i64("map point counter");
  m.generation_ = r.u64("generation");
  m.scale_fixed_ = r.boolean("scale flag");
  auto ownId = [&](long x, const char* what) {
    if (x < 0 || mapOf(x) != m.id_) r.fail(std::string("corrupt ") + what + " id " + std::to_string(x) + " (not of map " + std::to_string(m.id_) + ")");
  };
  const size_t n_kf = r.count("keyframes", 64);
  for (size_t k = 0; k < n_kf; ++k) {
    KeyFrame kf;
    kf.id = r.i64("keyframe id");
    ownId(kf.id, "keyframe");
    if (m.keyframes_.count(kf.id)) r.fail("keyframe " + std::to_string(kf.id) + " stored twice");
    const std::string who = "keyframe " + std::to_string(kf.id);
    kf.frame_id = r.i64("frame id");
    kf.time_s = r.f64("keyframe time");
    kf.T_cw = r.pose("keyframe pose");
    const size_t n = r.count("keypoints", 28);
    kf.features.keypoints.resize(n);
    for (auto& kp : kf.features.keypoints) {
      kp.pt.x = r.f32("keypoint");
      kp.pt.y = r.f32("keypoint");
      kp.size = r.f32("keypoint");
      kp.angle = r.f32("keypoint");
      kp.response = r.f32("keypoint");
      kp.octave = r.i32("keypoint");
      kp.class_id = r.i32("keypoint");
    }
    kf.features.descriptors = readMat(r, "keyframe descriptors");
    if (static_cast<size_t>(kf.features.descriptors.rows) != n) r.fail(who + ": descriptor rows do not match its keypoints");
    auto sized = [&](size_t got, const char* what) {
      if (got != n) r.fail(who + ": " + what + " for " + std::to_string(got) + " of its " + std::to_string(n) + " keypoints");
    };
    kf.u_right.resize(r.count("right x", 8));
    sized(kf.u_right.size(), "right x");
    for (auto& x : kf.u_right) x = r.f64("right x");
    kf.depth_m.resize(r.count("depths", 8));
    sized(kf.depth_m.size(), "depths");
    for (auto& x : kf.depth_m) x = r.f64("depth");
    kf.close.resize(r.count("close flags", 1));
    sized(kf.close.size(), "close flags");
    for (size_t i = 0; i < kf.close.size(); ++i) kf.close[i] = r.boolean("close flag");
    kf.map_points.resize(r.count("point associations", 8));
    sized(kf.map_points.size(), "point associations");
    for (auto& p : kf.map_points) p = r.i64("point association");
    kf.bow = readBow(r);
    const size_t n_fv = r.count("feature vector", 12);
    for (size_t i = 0; i < n_fv; ++i) {
      const int node = r.i32("feature vector node");
      auto& list = kf.fv[node];
      list.resize(r.count("feature vector entries", 4));
      for (auto& x : list) {
        x = r.i32("feature vector entry");
        if (x < 0 || static_cast<size_t>(x) >= n) r.fail(who + ": feature vector entry " + std::to_string(x) + " out of range");
      }
    }
    kf.grid.resize(r.count("grid cells", 8));
    for (auto& cell : kf.grid) {
      cell.resize(r.count("grid cell", 4));
      for (auto& x : cell) {
        x = r.i32("grid entry");
        if (x < 0 || static_cast<size_t>(x) >= n) r.fail(who + ": grid entry " + std::to_string(x) + " out of range");
      }
    }
    kf.grid_cell_w = r.f64("grid cell width");
    kf.grid_cell_h = r.f64("grid cell height");
    const size_t n_cov = r.count("covisibility", 12);
    for (size_t i = 0; i < n_cov; ++i) {
      const long other = r.i64("covisible keyframe");
      kf.covisibility[other] = r.i32("covisibility weight");
    }
    kf.parent = r.i64("parent");
    kf.bad = r.boolean("culled flag");
    kf.T_c_parent = r.pose("pose relative to the parent");
    kf.has_position_prior = r.boolean("position prior flag");
    kf.prior_position = r.vec3("position prior");
    kf.prior_lever = r.vec3("position prior lever");
    kf.prior_sigma = r.f64("position prior sigma");
    kf.has_gravity_prior = r.boolean("gravity prior flag");
    kf.prior_down_camera = r.vec3("gravity prior");
    kf.prior_gravity_sigma_rad = r.f64("gravity prior sigma");
    kf.announced = r.boolean("announced flag");
    m.keyframes_.emplace(kf.id, std::move(kf));
  }
  const size_t n_pt = r.count("map points", 64);
  for (size_t k = 0; k < n_pt; ++k) {
    MapPoint p;
    p.id = r.i64("map point id");
    ownId(p.id, "map point");
    if (m.points_.count(p.id)) r.fail("map point " + std::to_string(p.id) + " stored twice");
    p.position = r.vec3("map point position");
    p.descriptor = readMat(r, "map point descriptor");
    const size_t n_obs = r.count("observations", 12);
    for (size_t i = 0; i < n_obs; ++i) {
      const long kf = r.i64("observing keyframe");
      const int idx = r.i32("observed keypoint");
      auto it = m.keyframes_.find(kf);
      if (it == m.keyframes_.end() || idx < 0 || static_cast<size_t>(idx) >= it->second.features.keypoints.size())
        r.fail("map point " + std::to_string(p.id) + ": observation by keyframe " + std::to_string(kf) + ", keypoint " +
               std::to_string(idx) + ", which the file does not hold");
      p.observations[kf] = idx;
    }
    p.normal = r.vec3("map point normal");
    p.min_distance = r.f64("map point range");
    p.max_distance = r.f64("map point range");
    p.reference_keyframe = r.i64("map point reference keyframe");
    p.first_keyframe = r.i64("map point first keyframe");
    p.visible = r.i32("map point counter");
    p.found = r.i32("map point counter");
    p.bad = r.boolean("map point flag");
    if (!p.position.allFinite()) r.fail("map point " + std::to_string(p.id) + ": position not finite");
    m.points_.emplace(p.id, std::move(p));
  }
  // Cross-references of the keyframes, now that every point and keyframe is known.
  for (const auto& [kid, kf] : m.keyframes_) {
    for (long pid : kf.map_points)
      if (pid >= 0 && !m.points_.count(pid))
        r.fail("keyframe " + std::to_string(kid) + " refers to map point " + std::to_string(pid) + ", which the file does not hold");
    for (const auto& [other, w] : kf.covisibility)
      if (!m.keyframes_.count(other))
        r.fail("keyframe " + std::to_string(kid) + " is covisible with keyframe " + std::to_string(other) + ", which the file does not hold");
    if (kf.parent >= 0 && !m.keyframes_.count(kf.parent))
      r.fail("keyframe " + std::to_string(kid) + " has parent " + std::to_string(kf.parent) + ", which the file does not hold");
  }
  std::map<int, std::vector<long>> inverted;
  const size_t n_words = r.count("database words", 12);
  for (size_t i = 0; i < n_words; ++i) {
    const int word = r.i32("database word");
    auto& list = inverted[word];
    list.resize(r.count("database entries", 8));
    for (auto& k : list) {
      k = r.i64("database entry");
      if (!m.keyframes_.count(k)) r.fail("the keyframe database lists keyframe " + std::to_string(k) + ", which the file does not hold");
    }
  }
  m.database_.restore(std::move(inverted));
}

std::string MapSerial::difference(const Map& a, const Map& b) {
  if (a.id_ != b.id_) return "map ids " + std::to_string(a.id_) + " and " + std::to_string(b.id_);
  if (a.keyframes_.size() != b.keyframes_.size())
    return std::to_string(a.keyframes_.size()) + " and " + std::to_string(b.keyframes_.size()) + " keyframes";
  if (a.points_.size() != b.points_.size()) return std::to_string(a.points_.size()) + " and " + std::to_string(b.points_.size()) + " map points";
  if (a.next_kf_ != b.next_kf_ || a.next_point_ != b.next_point_) return "id counters";
  for (auto ia = a.keyframes_.begin(), ib = b.keyframes_.begin(); ia != a.keyframes_.end(); ++ia, ++ib) {
    const KeyFrame &x = ia->second, &y = ib->second;
    const std::string who = "keyframe " + std::to_string(x.id);
    if (x.id != y.id) return "keyframe ids " + std::to_string(x.id) + " and " + std::to_string(y.id);
    if (!samePose(x.T_cw, y.T_cw)) return who + ": pose";
    if (x.frame_id != y.frame_id || x.time_s != y.time_s) return who + ": frame or time";
    if (x.features.keypoints.size() != y.features.keypoints.size()) return who + ": keypoint count";
    for (size_t i = 0; i < x.features.keypoints.size(); ++i) {
      const auto &p = x.features.keypoints[i], &q = y.features.keypoints[i];
      if (p.pt != q.pt || p.octave != q.octave || p.angle != q.angle || p.size != q.size || p.response != q.response)
        return who + ": keypoint " + std::to_string(i);
    }
    if (!sameMat(x.features.descriptors, y.features.descriptors)) return who + ": descriptors";
    if (x.u_right != y.u_right || x.depth_m != y.depth_m || x.close != y.close) return who + ": stereo matches";
    if (x.map_points != y.map_points) return who + ": map point associations";
    if (x.bow != y.bow || x.fv != y.fv) return who + ": bag of words";
    if (x.grid != y.grid) return who + ": keypoint grid";
    if (x.covisibility != y.covisibility) return who + ": covisibility";
    if (x.parent != y.parent || x.bad != y.bad || !samePose(x.T_c_parent, y.T_c_parent)) return who + ": spanning tree";
    if (x.has_position_prior != y.has_position_prior || x.prior_position != y.prior_position ||
        x.has_gravity_prior != y.has_gravity_prior || x.prior_down_camera != y.prior_down_camera)
      return who + ": priors";
  }
  for (auto ia = a.points_.begin(), ib = b.points_.begin(); ia != a.points_.end(); ++ia, ++ib) {
    const MapPoint &x = ia->second, &y = ib->second;
    const std::string who = "map point " + std::to_string(x.id);
    if (x.id != y.id) return "map point ids " + std::to_string(x.id) + " and " + std::to_string(y.id);
    if (x.position != y.position) return who + ": position";
    if (!sameMat(x.descriptor, y.descriptor)) return who + ": descriptor";
    if (x.observations != y.observations) return who + ": observations";
    if (x.normal != y.normal || x.min_distance != y.min_distance || x.max_distance != y.max_distance) return who + ": normal or range";
    if (x.bad != y.bad || x.visible != y.visible || x.found != y.found) return who + ": state";
  }
  if (a.database_.inverted() != b.database_.inverted()) return "keyframe database";
  return "";
}

}  // namespace orbis::map
