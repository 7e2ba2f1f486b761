#include "orbis/mapping/MapBuilder.h"

#include <octomap/OcTree.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <chrono>
#include <functional>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <memory>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Stats.h"

namespace fs = std::filesystem;

namespace orbis::mapping {

void MappingParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "build dense maps from the stereo keyframes (map/ under the output folder; monocular runs have none)");
  t.add("save_cloud", save_cloud, "write the assembled coloured cloud map/cloud.ply");
  t.add("stereo_clouds", stereo_clouds,
        "dense stereo clouds of the keyframes (false: the maps are made of the LiDAR scans alone, no disparity is computed)");
  t.add("lidar_min_distance_m", lidar_min_distance_m, "LiDAR scans: keep one once the vehicle moved this far since the last kept scan...").min(0);
  t.add("lidar_min_rotation_deg", lidar_min_rotation_deg, "...or turned this much (0 and 0: every scan)").min(0);
  t.add("cloud_min_distance_m", cloud_min_distance_m,
        "stereo clouds: a keyframe gets one only once the camera moved this far since the last keyframe that got one...").min(0);
  t.add("cloud_min_rotation_deg", cloud_min_rotation_deg, "...or turned this much (0 and 0: every keyframe gets a cloud)").min(0);
  t.add("background", background,
        "make keyframe clouds on a worker thread (the same maps: each depends on its keyframe's images only; no frame waits for them)");
}

void OctomapParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "build the 3D occupancy map map/octomap.bt (OctoMap binary, octovis / octomap-tools)");
  t.add("resolution_m", resolution_m, "OctoMap leaf size (0.1 m takes about 7x the time of 0.2 m: ray casting after the run)").range(0.01, 5);
  t.add("max_range_m", max_range_m, "rays are cut at this length (OctoMap's maxrange)").min(0.1);
}

using core::msSince;
using core::percentile;

MapFrame mapFrame(const map::Map& m, const Eigen::Isometry3d& T_vehicle_camera, const std::optional<Eigen::Isometry3d>& enu_from_world,
                  const std::optional<Eigen::Vector3d>& up_world) {
  MapFrame f;
  f.T_camera_vehicle = T_vehicle_camera.inverse();
  if (m.keyframes().empty()) return f;
  // The first keyframe's vehicle frame: T_world_vehicle = T_world_camera * T_camera_vehicle. Level
  // by the IMU's gravity when there is one, else by the vehicle itself (standing level at the start).
  Eigen::Isometry3d T_world_vehicle = m.keyFramePose(m.keyframes().begin()->first).inverse() * f.T_camera_vehicle;
  if (up_world && up_world->allFinite() && up_world->norm() > 1e-9) {
    const Eigen::Vector3d z = up_world->normalized();
    f.level_tilt_deg = std::acos(std::clamp(z.dot(T_world_vehicle.linear().col(2)), -1.0, 1.0)) * 180 / M_PI;
    Eigen::Vector3d x = T_world_vehicle.linear().col(0) - T_world_vehicle.linear().col(0).dot(z) * z;
    if (x.norm() < 1e-6) x = T_world_vehicle.linear().col(1) - T_world_vehicle.linear().col(1).dot(z) * z;  // looking straight up/down
    x.normalize();
    T_world_vehicle.linear().col(0) = x;
    T_world_vehicle.linear().col(1) = z.cross(x);
    T_world_vehicle.linear().col(2) = z;
    f.level = "imu";
  }
  const Eigen::Isometry3d T_level_world = T_world_vehicle.inverse();
  f.T_map_world = T_level_world;
  if (!enu_from_world) return f;
  // Geo-referenced: heading and position from the GPS alignment, tilt from the level vehicle. A
  // GPS alignment's roll and pitch are weak (vertical fixes are noisy, and on a straight road
  // the roll about it is not observable at all), and a tilted map has no ground.
  const Eigen::Vector3d forward_enu = enu_from_world->linear() * T_world_vehicle.linear().col(0);
  const double yaw = std::atan2(forward_enu.y(), forward_enu.x());
  Eigen::Isometry3d T_enu_level = Eigen::Isometry3d::Identity();
  T_enu_level.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_enu_level.translation() = *enu_from_world * T_world_vehicle.translation();
  f.T_map_world = T_enu_level * T_level_world;
  f.name = "enu";
  return f;
}

MapBuilder::MapBuilder(const MappingParams& mapping, const CloudParams& cloud, const GridParams& grid, const OctomapParams& octomap,
                       const map::Camera& camera)
    : mapping_(mapping), cloud_(cloud), grid_(grid), octomap_(octomap), camera_(camera) {
  if (mapping_.enabled && mapping_.stereo_clouds && mapping_.background && !camera_.monocular()) worker_ = std::thread([this] { workerLoop(); });
}

MapBuilder::~MapBuilder() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stopping_ = true;
  }
  queue_cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

namespace {
constexpr size_t kQueuedClouds = 4;  ///< keyframes waiting for the worker before onEvent waits (memory: their images)
/** The spacing rules (LiDAR scans, keyframe clouds): `d`, a pose relative to the last one kept,
 * is nearer than `distance_m` and turned less than `rotation_deg`. */
bool tooClose(const Eigen::Isometry3d& d, double distance_m, double rotation_deg) {
  return d.translation().norm() < distance_m && Eigen::AngleAxisd(d.linear()).angle() < rotation_deg * M_PI / 180;
}
}  // namespace

void MapBuilder::onEvent(const map::Event& e) {
  if (!mapping_.enabled || e.kind != map::EventKind::KeyFrameInserted || e.keyframes.empty()) return;
  if (e.left.empty() || e.right.empty() || camera_.monocular()) return;
  // The accelerometer's mean specific force over the keyframe's frame (vehicle frame).
  Eigen::Vector3d force = Eigen::Vector3d::Zero();
  int samples = 0;
  for (const auto& s : e.sensors.imu)
    if (s.has_accel && s.accel_m_s2.allFinite()) force += s.R_vehicle_imu * s.accel_m_s2, ++samples;
  if (samples > 0 && force.norm() > 1e-6) {
    std::lock_guard<std::mutex> lock(mutex_);
    specific_force_[{e.map, e.keyframes.front().id}] = force / samples;
  }
  if (!mapping_.stereo_clouds) return;
  if (mapping_.cloud_min_distance_m > 0 || mapping_.cloud_min_rotation_deg > 0) {
    const Eigen::Isometry3d& T_cw = e.keyframes.front().T_cw;
    auto last = last_cloud_T_cw_.find(e.map);
    if (last != last_cloud_T_cw_.end()) {
      // This camera in the last one's frame.
      if (tooClose(last->second * T_cw.inverse(), mapping_.cloud_min_distance_m, mapping_.cloud_min_rotation_deg)) {
        std::lock_guard<std::mutex> lock(mutex_);
        ++clouds_too_close_;
        return;
      }
    }
    last_cloud_T_cw_[e.map] = T_cw;
  }
  if (!worker_.joinable()) {
    makeCloud(e.map, e.keyframes.front().id, e.left, e.right, e.disparity_offset_px);
    return;
  }
  std::unique_lock<std::mutex> lock(queue_mutex_);
  queue_cv_.wait(lock, [this] { return jobs_.size() < kQueuedClouds || worker_error_; });
  if (worker_error_) {  // the run ends at this frame; reported once
    const std::exception_ptr error = worker_error_;
    worker_error_ = nullptr;
    std::rethrow_exception(error);
  }
  jobs_.push_back({e.map, e.keyframes.front().id, e.left, e.right, e.disparity_offset_px});
  lock.unlock();
  queue_cv_.notify_all();
}

void MapBuilder::workerLoop() {
  // Below the tracker's threads: on a busy machine the clouds take the idle time and the frames
  // keep theirs (Linux: a thread's own nice value; the maps do not depend on it).
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), 10);
  for (;;) {
    CloudJob job;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      queue_cv_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopping, nothing left
      job = std::move(jobs_.front());
      jobs_.pop_front();
      ++busy_;
    }
    queue_cv_.notify_all();  // room in the queue
    std::exception_ptr error;
    try {
      makeCloud(job.map, job.keyframe, job.left, job.right, job.disparity_offset_px);
    } catch (...) {
      error = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      --busy_;
      if (error && !worker_error_) worker_error_ = error;
      if (worker_error_) jobs_.clear();
    }
    queue_cv_.notify_all();
  }
}

void MapBuilder::finish() const {
  if (!worker_.joinable()) return;
  std::unique_lock<std::mutex> lock(queue_mutex_);
  queue_cv_.wait(lock, [this] { return (jobs_.empty() && busy_ == 0) || worker_error_; });
  if (worker_error_) {
    const std::exception_ptr e = worker_error_;
    worker_error_ = nullptr;  // reported once
    std::rethrow_exception(e);
  }
}

void MapBuilder::makeCloud(int map, long keyframe, const cv::Mat& left, const cv::Mat& right, double disparity_offset_px) {
  const auto t0 = std::chrono::steady_clock::now();
  KeyFrameCloud k;
  const PointCloud raw = stereoCloud(left, right, camera_, cloud_, disparity_offset_px);
  const PointCloud voxel = voxelDownsample(raw, cloud_.voxel_m);
  FilteredCloud f = filterWithNormals(voxel, cloud_.outlier_k, cloud_.outlier_std, cloud_.normal_k, cloud_.neighbour_radius_m,
                                      Eigen::Vector3f::Zero());
  k.cloud = std::move(f.cloud);
  k.normals = std::move(f.normals);
  const double ms = msSince(t0);
  std::lock_guard<std::mutex> lock(mutex_);
  raw_points_ += raw.size();
  voxel_points_ += voxel.size();
  filtered_points_ += k.cloud.size();
  ms_per_keyframe_.push_back(ms);
  clouds_[{map, keyframe}] = std::move(k);
}

namespace {
void writeCloud(core::BinaryWriter& w, const PointCloud& c) {
  w.u64(c.xyz.size());
  for (const auto& p : c.xyz) w.raw(p.data(), 12);
  w.boolean(c.coloured());
  for (const auto& rgb : c.rgb) w.raw(rgb.data(), 3);
}
PointCloud readCloud(core::BinaryReader& r) {
  PointCloud c;
  c.xyz.resize(r.count("cloud points", 12));
  for (auto& p : c.xyz) r.raw(p.data(), 12, "cloud point");
  if (r.boolean("cloud colour flag")) {
    c.rgb.resize(c.xyz.size());
    for (auto& rgb : c.rgb) r.raw(rgb.data(), 3, "cloud colour");
  }
  return c;
}
}  // namespace

void MapBuilder::save(core::BinaryWriter& w) const {
  finish();
  std::lock_guard<std::mutex> lock(mutex_);
  w.u64(clouds_.size());
  for (const auto& [key, k] : clouds_) {
    w.i32(key.first);
    w.i64(key.second);
    writeCloud(w, k.cloud);
    w.u64(k.normals.size());
    for (const auto& n : k.normals) w.raw(n.data(), 12);
  }
  w.u64(specific_force_.size());
  for (const auto& [key, f] : specific_force_) {
    w.i32(key.first);
    w.i64(key.second);
    w.vec3(f);
  }
  w.u64(scans_.size());
  for (const auto& sc : scans_) {
    w.f64(sc.time_s);
    w.pose(sc.T_vehicle_sensor);
    writeCloud(w, sc.cloud);
  }
  w.u64(raw_points_);
  w.u64(voxel_points_);
  w.u64(filtered_points_);
}

void MapBuilder::load(core::BinaryReader& r) {
  std::map<std::pair<int, long>, KeyFrameCloud> clouds;
  const size_t n = r.count("keyframe clouds", 21);
  for (size_t i = 0; i < n; ++i) {
    const int map = r.i32("cloud map");
    const long kf = r.i64("cloud keyframe");
    KeyFrameCloud k;
    k.cloud = readCloud(r);
    k.normals.resize(r.count("cloud normals", 12));
    if (k.normals.size() != k.cloud.size()) r.fail("keyframe " + std::to_string(kf) + ": normals do not match its cloud");
    for (auto& v : k.normals) r.raw(v.data(), 12, "cloud normal");
    clouds[{map, kf}] = std::move(k);
  }
  std::map<std::pair<int, long>, Eigen::Vector3d> forces;
  const size_t nf = r.count("specific forces", 36);
  for (size_t i = 0; i < nf; ++i) {
    const int map = r.i32("force map");
    const long kf = r.i64("force keyframe");
    forces[{map, kf}] = r.vec3("specific force");
  }
  std::vector<Scan> scans(r.count("LiDAR scans", 113));
  for (auto& sc : scans) {
    sc.time_s = r.f64("scan time");
    sc.T_vehicle_sensor = r.pose("scan extrinsic");
    sc.cloud = readCloud(r);
  }
  const size_t raw = r.u64("point counter"), voxel = r.u64("point counter"), filtered = r.u64("point counter");
  finish();
  std::lock_guard<std::mutex> lock(mutex_);
  clouds_ = std::move(clouds);
  specific_force_ = std::move(forces);
  scans_ = std::move(scans);
  raw_points_ = raw;
  voxel_points_ = voxel;
  filtered_points_ = filtered;
}

void MapBuilder::addScan(double time_s, const Eigen::Isometry3d& T_vehicle_sensor, const std::vector<Eigen::Vector3f>& points) {
  if (!mapping_.enabled) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++scans_received_;
    if (vehicle_at_) {
      const auto T = vehicle_at_(time_s);
      if (!T) {
        ++scans_unposed_;  // it could not be placed anyway
        return;
      }
      if (last_kept_scan_vehicle_) {
        if (tooClose(last_kept_scan_vehicle_->inverse() * *T, mapping_.lidar_min_distance_m, mapping_.lidar_min_rotation_deg)) {
          ++scans_too_close_;
          return;
        }
      }
      last_kept_scan_vehicle_ = *T;
    }
  }
  Scan sc;
  sc.time_s = time_s;
  sc.T_vehicle_sensor = T_vehicle_sensor;
  PointCloud raw;
  raw.xyz.reserve(points.size());
  for (const auto& p : points)
    if (p.allFinite() && p.norm() >= cloud_.min_depth_m && p.norm() <= std::max(cloud_.max_depth_m, grid_.max_range_m)) raw.xyz.push_back(p);
  sc.cloud = voxelDownsample(raw, cloud_.voxel_m);
  std::lock_guard<std::mutex> lock(mutex_);
  scans_.push_back(std::move(sc));
}

std::optional<Eigen::Vector3d> MapBuilder::upInWorld(const map::Map& m, const Eigen::Isometry3d& T_vehicle_camera) const {
  finish();
  std::lock_guard<std::mutex> lock(mutex_);
  // The accelerometer measures f = a - g: up is along f - a, with the vehicle's acceleration a
  // from the keyframes' final positions (central differences over at least 0.5 s on each side).
  const Eigen::Isometry3d T_camera_vehicle = T_vehicle_camera.inverse();
  struct K {
    double t;
    Eigen::Vector3d centre, f_world;
  };
  std::vector<K> ks;
  for (const auto& [key, f] : specific_force_) {
    if (key.first != m.id() || !m.hasKeyFrame(key.second)) continue;
    const Eigen::Isometry3d T_world_vehicle = m.keyFramePose(key.second).inverse() * T_camera_vehicle;
    if (!T_world_vehicle.matrix().allFinite()) continue;
    ks.push_back({m.keyframe(key.second).time_s, T_world_vehicle.translation(), T_world_vehicle.linear() * f});
  }
  std::sort(ks.begin(), ks.end(), [](const K& a, const K& b) { return a.t < b.t; });
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  size_t n = 0;
  for (size_t k = 0; k < ks.size(); ++k) {
    size_t a = k, b = k;
    while (a > 0 && ks[k].t - ks[a].t < 0.5) --a;
    while (b + 1 < ks.size() && ks[b].t - ks[k].t < 0.5) ++b;
    const double dt0 = ks[k].t - ks[a].t, dt1 = ks[b].t - ks[k].t;
    if (dt0 < 0.5 || dt1 < 0.5 || dt0 > 3 || dt1 > 3) continue;
    const Eigen::Vector3d acc = 2 * ((ks[b].centre - ks[k].centre) / dt1 - (ks[k].centre - ks[a].centre) / dt0) / (dt0 + dt1);
    sum += ks[k].f_world - acc;
    ++n;
  }
  if (n < 10 || sum.norm() < 1e-9) return std::nullopt;
  return sum.normalized();
}

size_t MapBuilder::scans() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return scans_.size();
}

size_t MapBuilder::scansSkipped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return scans_unposed_ + scans_too_close_;
}

double MapBuilder::msTotal() const {
  std::lock_guard<std::mutex> lock(mutex_);
  double sum = 0;
  for (double v : ms_per_keyframe_) sum += v;
  return sum;
}

size_t MapBuilder::keyframeClouds() const {
  finish();
  std::lock_guard<std::mutex> lock(mutex_);
  return clouds_.size();
}

std::vector<MapBuilder::Placed> MapBuilder::place(const map::Map& m, const MapFrame& frame) const {
  std::vector<Placed> out;
  const Eigen::Vector3f up = Eigen::Vector3f::UnitZ();
  const double cos_ground = std::cos(cloud_.ground_max_angle_deg * M_PI / 180);
  for (const auto& [key, k] : clouds_) {
    if (key.first != m.id() || !m.hasKeyFrame(key.second)) continue;
    const Eigen::Isometry3d T_cw = m.keyFramePose(key.second);
    if (!T_cw.matrix().allFinite()) continue;
    const Eigen::Isometry3d T_map_cam = frame.T_map_world * T_cw.inverse();
    // The ground under the keyframe: the vehicle frame's origin (MRPT: on the ground).
    const double ground_z = (T_map_cam * frame.T_camera_vehicle).translation().z();
    const Eigen::Matrix3f R = T_map_cam.linear().cast<float>();
    const Eigen::Vector3f t = T_map_cam.translation().cast<float>();
    Placed p;
    p.sensor = T_map_cam.translation();
    p.source = &k;
    p.xyz.reserve(k.cloud.size());
    p.ground.resize(k.cloud.size());
    p.obstacle.resize(k.cloud.size());
    for (size_t i = 0; i < k.cloud.size(); ++i) {
      const Eigen::Vector3f x = R * k.cloud.xyz[i] + t;
      const Eigen::Vector3f n = R * k.normals[i];
      const double h = x.z() - ground_z;
      const bool has_normal = k.normals[i].squaredNorm() > 0.5f;
      p.ground[i] = has_normal && std::abs(n.dot(up)) >= cos_ground && h <= cloud_.ground_max_height_m;
      p.obstacle[i] = !p.ground[i] && h >= grid_.min_obstacle_height_m && h <= grid_.max_obstacle_height_m;
      p.xyz.push_back(x);
    }
    out.push_back(std::move(p));
  }
  // LiDAR scans through the vehicle's visual pose at their time; ground by height alone (a
  // scan's rings are too sparse for normals): at most ground_max_height_m above the ground under
  // the vehicle.
  if (vehicle_at_)
    for (const Scan& sc : scans_) {
      const auto T_world_vehicle = vehicle_at_(sc.time_s);
      if (!T_world_vehicle) continue;
      const Eigen::Isometry3d T_map_vehicle = frame.T_map_world * *T_world_vehicle;
      const Eigen::Isometry3d T_map_sensor = T_map_vehicle * sc.T_vehicle_sensor;
      const double ground_z = T_map_vehicle.translation().z();
      const Eigen::Matrix3f R = T_map_sensor.linear().cast<float>();
      const Eigen::Vector3f t = T_map_sensor.translation().cast<float>();
      Placed p;
      p.sensor = T_map_sensor.translation();
      p.xyz.reserve(sc.cloud.size());
      for (const auto& x : sc.cloud.xyz) {
        const Eigen::Vector3f y = R * x + t;
        const double h = y.z() - ground_z;
        p.xyz.push_back(y);
        p.ground.push_back(h <= cloud_.ground_max_height_m);
        p.obstacle.push_back(h > cloud_.ground_max_height_m && h >= grid_.min_obstacle_height_m && h <= grid_.max_obstacle_height_m);
      }
      out.push_back(std::move(p));
    }
  return out;
}

MapBuilder::Assembled MapBuilder::assemble(const map::Map& m, const MapFrame& frame) const {
  finish();
  std::lock_guard<std::mutex> lock(mutex_);
  return assemble(place(m, frame));
}

MapBuilder::Assembled MapBuilder::assemble(const std::vector<Placed>& placed) const {
  Assembled a{PointCloud{}, {}, OccupancyGrid(grid_), 0, 0, 0, 0};
  PointCloud ground, other;
  for (const Placed& p : placed) {
    if (p.source) ++a.keyframes;
    else ++a.scans;
    std::vector<Eigen::Vector3f> grid_points;
    std::vector<bool> grid_hit;
    for (size_t i = 0; i < p.xyz.size(); ++i) {
      PointCloud& dst = p.ground[i] ? ground : other;
      dst.xyz.push_back(p.xyz[i]);
      // Keyframe clouds carry their colour when [cloud] colour is on; LiDAR points take a neutral grey.
      if (cloud_.colour) dst.rgb.push_back(p.source ? p.source->cloud.rgb[i] : std::array<uint8_t, 3>{160, 160, 160});
      if (p.ground[i] || p.obstacle[i]) {
        grid_points.push_back(p.xyz[i]);
        grid_hit.push_back(p.obstacle[i]);
      }
    }
    a.points_before_voxel += p.xyz.size();
    if (grid_.enabled) a.grid.insert(p.sensor, grid_points, grid_hit);
  }
  // The assembled cloud, voxelised once more (overlapping keyframes), ground and the rest apart
  // so that each voxel keeps its label.
  ground = voxelDownsample(ground, cloud_.voxel_m);
  other = voxelDownsample(other, cloud_.voxel_m);
  a.ground_points = ground.size();
  a.obstacle_points = other.size();
  a.cloud = ground;
  a.cloud.append(other);
  a.ground.assign(ground.size(), true);
  a.ground.resize(a.cloud.size(), false);
  return a;
}

void writePly(const std::string& path, const PointCloud& cloud) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw core::Error(path + ": cannot write");
  out << "ply\nformat binary_little_endian 1.0\ncomment orbis dense map\nelement vertex " << cloud.size()
      << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (cloud.coloured()) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out << "end_header\n";
  for (size_t i = 0; i < cloud.size(); ++i) {
    const float xyz[3] = {cloud.xyz[i].x(), cloud.xyz[i].y(), cloud.xyz[i].z()};
    out.write(reinterpret_cast<const char*>(xyz), sizeof(xyz));  // x86 / ARM: little-endian
    if (cloud.coloured()) out.write(reinterpret_cast<const char*>(cloud.rgb[i].data()), 3);
  }
  if (!out) throw core::Error(path + ": write failed");
}

PointCloud readPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::InputError(path + ": cannot open");
  std::string line;
  std::getline(in, line);
  if (line != "ply") throw core::InputError(path + ": not a PLY file (first line '" + line.substr(0, 40) + "')");
  size_t vertices = 0;
  std::vector<std::string> properties;
  bool binary = false, in_vertex = false;
  int lines = 1;
  while (std::getline(in, line)) {
    if (++lines > 64) throw core::InputError(path + ": PLY header without end_header in 64 lines");
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "end_header") break;
    if (word == "format") {
      std::string f;
      ls >> f;
      binary = f == "binary_little_endian";
    } else if (word == "element") {
      std::string name;
      ls >> name;
      in_vertex = name == "vertex";
      if (in_vertex) ls >> vertices;
      else throw core::InputError(path + ":" + std::to_string(lines) + ": element '" + name + "' (only vertices are read)");
    } else if (word == "property" && in_vertex) {
      std::string type, name;
      ls >> type >> name;
      properties.push_back(type + " " + name);
    }
  }
  if (!binary) throw core::InputError(path + ": only binary little-endian PLY is read");
  const std::vector<std::string> xyz{"float x", "float y", "float z"}, rgb{"float x", "float y", "float z", "uchar red", "uchar green", "uchar blue"};
  if (properties != xyz && properties != rgb)
    throw core::InputError(path + ": vertex properties other than float x y z [uchar red green blue]");
  const bool coloured = properties == rgb;
  const size_t stride = coloured ? 15 : 12;
  const auto begin = in.tellg();
  in.seekg(0, std::ios::end);
  const auto left = static_cast<size_t>(in.tellg() - begin);
  in.seekg(begin);
  if (vertices > left / stride) throw core::InputError(path + ": " + std::to_string(vertices) + " vertices declared, the file holds " +
                                                       std::to_string(left / stride) + " (truncated?)");
  PointCloud c;
  c.xyz.resize(vertices);
  if (coloured) c.rgb.resize(vertices);
  for (size_t i = 0; i < vertices; ++i) {
    in.read(reinterpret_cast<char*>(c.xyz[i].data()), 12);
    if (coloured) in.read(reinterpret_cast<char*>(c.rgb[i].data()), 3);
  }
  if (!in) throw core::InputError(path + ": read failed");
  return c;
}

nlohmann::json MapBuilder::write(const map::Map& m, const MapFrame& frame, const std::string& dir) const {
  return writeMerged({Part{this, &m, ""}}, frame, dir);
}

nlohmann::json MapBuilder::writeMerged(const std::vector<Part>& parts, const MapFrame& frame, const std::string& dir) {
  if (parts.empty() || !parts.front().builder || !parts.front().map) throw core::Error("maps: nothing to write");
  const MapBuilder& first = *parts.front().builder;
  nlohmann::json j;
  j["frame"] = frame.name;
  j["level"] = frame.level;
  j["level_tilt_deg"] = frame.level_tilt_deg;
  {
    // The map frame in the frame of trajectory_tum.txt (the SLAM world), row-major 4x4.
    const Eigen::Matrix4d T = frame.T_map_world.inverse().matrix();
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) rows.push_back(T(r, c));
    j["T_trajectory_map"] = rows;
  }
  if (!first.mapping_.enabled) {
    j["enabled"] = false;
    return j;
  }
  j["enabled"] = true;
  if (first.camera_.monocular()) {
    j["note"] = "dense maps need a stereo camera";
    return j;
  }
  fs::create_directories(dir);
  const auto t0 = std::chrono::steady_clock::now();
  // Every cloud and scan of every part placed once, for the cloud, the grid and the OctoMap.
  // Each part is read under its own lock; only this thread reads them after the run.
  std::vector<Placed> placed;
  size_t scans_received = 0, scans_kept = 0, scans_unposed = 0, scans_too_close = 0, clouds_too_close = 0;
  size_t raw_points = 0, voxel_points = 0, filtered_points = 0;
  std::vector<double> ms_per_keyframe;
  nlohmann::json per_part = nlohmann::json::array();
  for (const Part& part : parts) {
    if (!part.builder || !part.map) continue;
    part.builder->finish();
    std::lock_guard<std::mutex> lock(part.builder->mutex_);
    std::vector<Placed> p = part.builder->place(*part.map, frame);
    size_t kf = 0, sc = 0;
    for (const Placed& x : p) (x.source ? kf : sc)++;
    if (parts.size() > 1) per_part.push_back({{"name", part.name}, {"map", part.map->id()}, {"keyframe_clouds", kf}, {"lidar_scans", sc}});
    for (auto& x : p) placed.push_back(std::move(x));
    const MapBuilder& b = *part.builder;
    scans_received += b.scans_received_;
    scans_kept += b.scans_.size();
    scans_unposed += b.scans_unposed_;
    scans_too_close += b.scans_too_close_;
    clouds_too_close += b.clouds_too_close_;
    raw_points += b.raw_points_;
    voxel_points += b.voxel_points_;
    filtered_points += b.filtered_points_;
    ms_per_keyframe.insert(ms_per_keyframe.end(), b.ms_per_keyframe_.begin(), b.ms_per_keyframe_.end());
  }
  const OctomapParams& octomap_ = first.octomap_;
  const GridParams& grid_ = first.grid_;
  const MappingParams& mapping_ = first.mapping_;
  // The OctoMap is built on a second thread while this one assembles the cloud and the grid:
  // the three maps are independent, so the outputs do not depend on the timing.
  std::future<std::unique_ptr<octomap::OcTree>> octree;
  if (octomap_.enabled)
    octree = std::async(std::launch::async, [&placed, &octomap_] {
      auto tree = std::make_unique<octomap::OcTree>(octomap_.resolution_m);
      for (const Placed& p : placed) {
        octomap::Pointcloud pc;
        pc.reserve(p.xyz.size());
        for (const auto& x : p.xyz) pc.push_back(x.x(), x.y(), x.z());
        // discretize: one ray per end voxel (OctoMap's fast insertion of dense clouds).
        tree->insertPointCloud(pc, octomap::point3d(static_cast<float>(p.sensor.x()), static_cast<float>(p.sensor.y()),
                                                    static_cast<float>(p.sensor.z())),
                               octomap_.max_range_m, true, true);
      }
      // Lazy insertion (inner nodes left stale) and one pass over the inner nodes at the end: the
      // same occupancy as updating them after every ray, and faster.
      tree->updateInnerOccupancy();
      tree->prune();
      return tree;
    });
  // assemble() reads the parameters only (cloud_, grid_): no lock of `first` is needed. Should it
  // throw, the future's destructor waits for the OctoMap thread, which reads `placed`.
  const Assembled a = first.assemble(placed);
  nlohmann::json files = nlohmann::json::object();
  auto size = [](const std::string& p) { return fs::exists(p) ? static_cast<double>(fs::file_size(p)) : 0.0; };
  if (mapping_.save_cloud) {
    const std::string ply = (fs::path(dir) / "cloud.ply").string();
    writePly(ply, a.cloud);
    files["cloud.ply"] = size(ply);
  }
  if (grid_.enabled) {
    const std::string pgm = (fs::path(dir) / "grid.pgm").string(), yaml = (fs::path(dir) / "grid.yaml").string(),
                      gm = (fs::path(dir) / "grid.gridmap").string();
    a.grid.saveRos(pgm, yaml);
    a.grid.saveMrpt(gm);
    files["grid.pgm"] = size(pgm);
    files["grid.yaml"] = size(yaml);
    files["grid.gridmap"] = size(gm);
    const auto c = a.grid.counts();
    j["grid"] = {{"cell_m", grid_.cell_m},
                 {"width", a.grid.width()},
                 {"height", a.grid.height()},
                 {"origin", {a.grid.origin().x(), a.grid.origin().y(), 0.0}},
                 {"occupied_cells", c.occupied},
                 {"free_cells", c.free},
                 {"unknown_cells", c.unknown}};
  }
  if (octomap_.enabled) {
    const std::unique_ptr<octomap::OcTree> built = octree.get();
    octomap::OcTree& tree = *built;
    const std::string bt = (fs::path(dir) / "octomap.bt").string();
    bool written = false;
    {
      // OctoMap's writer prints " done." on the C stderr (OCTOMAP_DEBUG); Orbis's console is its
      // own (-q means quiet). Nothing else writes at this point of the run.
      std::fflush(stderr);
      const int saved = ::dup(STDERR_FILENO), null = ::open("/dev/null", O_WRONLY);
      if (saved >= 0 && null >= 0) ::dup2(null, STDERR_FILENO);
      written = tree.writeBinary(bt);
      std::fflush(stderr);
      if (saved >= 0 && null >= 0) ::dup2(saved, STDERR_FILENO);
      if (saved >= 0) ::close(saved);
      if (null >= 0) ::close(null);
    }
    if (!written) throw core::Error(bt + ": cannot write");
    files["octomap.bt"] = size(bt);
    size_t occupied = 0;
    for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it) occupied += tree.isNodeOccupied(*it) ? 1 : 0;
    j["octomap"] = {{"resolution_m", octomap_.resolution_m}, {"nodes", tree.size()}, {"leaves", tree.getNumLeafNodes()}, {"occupied_leaves", occupied}};
  }
  j["files"] = files;
  j["keyframes"] = a.keyframes;
  j["keyframes_without_cloud_by_spacing"] = clouds_too_close;
  j["lidar_scans"] = {{"received", scans_received}, {"kept", scans_kept}, {"without_pose", scans_unposed},
                      {"too_close_to_the_last_kept", scans_too_close}, {"placed", a.scans}};
  if (parts.size() > 1) j["parts"] = per_part;
  j["points"] = {{"stereo", raw_points},
                 {"after_voxel", voxel_points},
                 {"after_outlier_removal", filtered_points},
                 {"placed", a.points_before_voxel},
                 {"map_after_voxel", a.cloud.size()},
                 {"ground", a.ground_points},
                 {"not_ground", a.obstacle_points}};
  j["ms_per_keyframe"] = {{"median", percentile(ms_per_keyframe, 0.5)}, {"p95", percentile(ms_per_keyframe, 0.95)}};
  j["ms_assemble_and_write"] = msSince(t0);
  return j;
}

}  // namespace orbis::mapping
