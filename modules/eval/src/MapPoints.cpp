#include "orbis/eval/MapPoints.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/eval/Metrics.h"

namespace orbis::eval {

std::vector<MapPointRecord> readMapPoints(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw core::InputError(path + ": cannot open");
  std::vector<MapPointRecord> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#' || line.rfind("id,", 0) == 0) continue;  // the header (older files: "# id,...")
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream ss(line);
    MapPointRecord r;
    if (!(ss >> r.id >> r.position.x() >> r.position.y() >> r.position.z() >> r.observations >> r.reference_time_s) ||
        !r.position.allFinite())
      throw core::InputError(path + ":" + std::to_string(n) + ": expected id,x,y,z,observations,reference_keyframe_time_s");
    out.push_back(r);
  }
  return out;
}

FalsePointResult falseMapPoints(const std::vector<MapPointRecord>& points, const io::Trajectory& keyframes,
                                const io::Trajectory& gt_camera, const sim::World& world, const FalsePointOptions& o) {
  FalsePointResult r;
  const Matches matches = associate(gt_camera, keyframes, o.max_dt_s);
  std::map<long long, std::pair<size_t, size_t>> by_time;  // keyframe time (us) -> (gt index, keyframe index)
  for (const auto& [g, k] : matches) by_time[std::llround(keyframes[k].time_s * 1e6)] = {g, k};
  if (matches.size() >= 3) {
    Eigen::Matrix3Xd src(3, matches.size()), dst(3, matches.size());
    for (size_t i = 0; i < matches.size(); ++i) {
      src.col(static_cast<Eigen::Index>(i)) = keyframes[matches[i].second].pose.translation();
      dst.col(static_cast<Eigen::Index>(i)) = gt_camera[matches[i].first].pose.translation();
    }
    r.scale = umeyama(src, dst, true).scale;
  }
  // The scale of each keyframe from its neighbours in time (a monocular map's scale drifts, and
  // a depth off by its drift is not a false point): Sim3 scale of the nearest 11 keyframes.
  std::vector<double> local_scale(keyframes.size(), r.scale);
  {
    std::vector<std::pair<size_t, size_t>> by_kf(matches.begin(), matches.end());
    std::sort(by_kf.begin(), by_kf.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
    constexpr long kHalf = 5;
    const long n = static_cast<long>(by_kf.size());
    for (long i = 0; i < n && n >= 3; ++i) {
      const long a = std::max(0L, std::min(i - kHalf, n - (2 * kHalf + 1))), b = std::min(n, a + 2 * kHalf + 1);
      Eigen::Matrix3Xd src(3, b - a), dst(3, b - a);
      for (long j = a; j < b; ++j) {
        src.col(j - a) = keyframes[by_kf[static_cast<size_t>(j)].second].pose.translation();
        dst.col(j - a) = gt_camera[by_kf[static_cast<size_t>(j)].first].pose.translation();
      }
      const double s = umeyama(src, dst, true).scale;
      if (std::isfinite(s) && s > 0) local_scale[by_kf[static_cast<size_t>(i)].second] = s;
    }
  }
  std::vector<double> distances;
  for (const auto& p : points) {
    const auto it = by_time.find(std::llround(p.reference_time_s * 1e6));
    if (it == by_time.end()) {
      ++r.unmatched;
      continue;
    }
    const Eigen::Isometry3d& T_w_kf = keyframes[it->second.second].pose;
    const Eigen::Isometry3d& T_W_kf = gt_camera[it->second.first].pose;
    const Eigen::Vector3d in_kf = local_scale[it->second.second] * (T_w_kf.inverse() * p.position);  // metric, keyframe frame
    const double d = world.distanceToSurface(T_W_kf * in_kf);
    distances.push_back(d);
    ++r.points;
    if (d > std::max(o.min_tolerance_m, o.depth_tolerance * in_kf.norm())) ++r.false_points;
  }
  if (!distances.empty()) {
    std::nth_element(distances.begin(), distances.begin() + static_cast<long>(distances.size() / 2), distances.end());
    r.median_distance_m = distances[distances.size() / 2];
  }
  return r;
}

SurfaceDistance cloudToSurface(const std::vector<Eigen::Vector3f>& cloud, const core::Sim3& T_world_cloud, const sim::World& world,
                               size_t max_points) {
  SurfaceDistance r;
  if (cloud.empty() || max_points == 0) return r;
  const size_t step = std::max<size_t>(1, (cloud.size() + max_points - 1) / max_points);
  std::vector<double> d;
  d.reserve(cloud.size() / step + 1);
  for (size_t i = 0; i < cloud.size(); i += step) {
    if (!cloud[i].allFinite()) continue;
    d.push_back(world.distanceToSurface(T_world_cloud.apply(cloud[i].cast<double>())));
  }
  r.points = d.size();
  if (d.empty()) return r;
  double sum = 0;
  size_t near = 0;
  for (double v : d) sum += v, near += v <= 0.05;
  r.mean_m = sum / static_cast<double>(d.size());
  r.within_0_05_percent = 100.0 * static_cast<double>(near) / static_cast<double>(d.size());
  std::sort(d.begin(), d.end());
  r.median_m = d[d.size() / 2];
  r.p90_m = d[std::min(d.size() - 1, d.size() * 9 / 10)];
  return r;
}

}  // namespace orbis::eval
