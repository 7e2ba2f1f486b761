#include "orbis/tracking/LocalMapper.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <set>

#include "orbis/core/Log.h"
#include "orbis/core/Sim3.h"
#include "orbis/tracking/Matcher.h"

#include "MatchGeometry.h"

namespace orbis::tracking {

void LocalMappingParams::describe(core::ParamTable& t) {
  t.add("local_bundle_adjustment", local_bundle_adjustment, "run local bundle adjustment at each keyframe");
  t.add("triangulation", triangulation, "triangulate new points against covisible keyframes (needs the vocabulary)");
  t.add("triangulation_neighbours", triangulation_neighbours, "covisible keyframes to triangulate against").min(1);
  t.add("min_parallax_deg", min_parallax_deg, "least parallax of two monocular rays to triangulate").range(0.01, 45);
  t.add("new_point_depth", new_point_depth,
        "position of a new point that a keyframe sees in stereo: parallax = ORB-SLAM2's two-view triangulation when its "
        "measured parallax beats the stereo one (a choice biased towards short depths); stereo = the new keyframe's stereo "
        "depth, else the neighbour's (two-view triangulation only for points neither sees in stereo)")
      .oneOf({"parallax", "stereo"});
  t.add("ba_iterations", ba_iterations, "Levenberg-Marquardt iterations of local bundle adjustment").min(1);
  t.add("fuse", fuse, "merge duplicated map points with the neighbours");
  t.add("fuse_neighbours", fuse_neighbours, "covisible keyframes to fuse with (plus 5 of each of theirs)").min(1);
  t.add("point_min_found_ratio", point_min_found_ratio, "recent points found by the tracker less often than this are culled").range(0, 1);
  t.add("keyframe_culling", keyframe_culling, "cull keyframes whose points other keyframes see");
  t.add("redundant_ratio", redundant_ratio, "share of a keyframe's close points seen elsewhere that makes it redundant").range(0.1, 1);
  t.add("redundant_observers", redundant_observers, "other keyframes that must see a point at the same or a finer scale").min(1);
  t.add("ba_deferred_frames", ba_deferred_frames,
        "sequential mode: local BA solves on a worker thread while this many next frames are tracked on the map as it was; "
        "its result is applied after them, or before the next keyframe (the same results run to run; 0: solved inside the "
        "keyframe's frame, which then waits for it)")
      .range(0, 10);
  t.add("disparity_offset_sigma_px", disparity_offset_sigma_px,
        "stereo: each local BA also estimates an offset added to every measured disparity (a rectification residual: "
        "0.1 px is 0.5 % of depth at 20 px of disparity), with a prior of this standard deviation around the map's "
        "current offset; the map's keyframes and the next frames take the running mean of the estimates (0: not estimated)")
      .min(0);
  t.add("disparity_offset_averaging", disparity_offset_averaging,
        "... the running mean weighs the first this-many estimates alike, then follows about the last this-many (1: the last estimate)")
      .range(1, 100000);
  t.add("disparity_offset_max_px", disparity_offset_max_px, "... the estimated offset stays within +-this").min(0);
}

void addCompletion(LocalMappingStats& into, const LocalMappingStats& done) {
  if (done.ba.keyframes > 0) into.ba = done.ba;
  into.ms_bundle_adjustment += done.ms_bundle_adjustment;
  into.culled_keyframes += done.culled_keyframes;
  into.ms_keyframe_culling += done.ms_keyframe_culling;
}

LocalMapper::LocalMapper(const LocalMappingParams& p, const Camera& cam, const features::OrbExtractor& orb, double far_disparity_weight)
    : params_(p), cam_(cam), orb_(orb) {
  params_.validate();
  inv_sigma2_ = inverseLevelSigma2(orb);
  far_disparity_weight_ = far_disparity_weight;
}

namespace {
/** Sequential mode: the caller holds the map. */
struct Held {
  Map& map;
  Map& operator*() const { return map; }
};
struct HeldLock {
  Map& map;
  Held operator()() const { return {map}; }
};
/** Real-time mode: a write access for each step. */
struct AtlasLock {
  map::Atlas& atlas;
  int map;
  map::Atlas::Writer operator()() const { return atlas.write(map); }
};
}  // namespace

LocalMappingStats LocalMapper::process(Map& map, long kf, const std::vector<long>& recent) {
  return run(HeldLock{map}, kf, recent, {});
}

LocalMappingStats LocalMapper::processConcurrently(map::Atlas& atlas, int map, long kf, const std::vector<long>& recent,
                                                   const std::function<bool()>& interrupt) {
  return run(AtlasLock{atlas, map}, kf, recent, interrupt);
}

std::optional<LocalBAProblem> LocalMapper::stepsBeforeBA(Map& map, long kf, LocalMappingStats& s) {
  using clock = std::chrono::steady_clock;
  auto ms = [](clock::time_point t0) { return std::chrono::duration<double, std::milli>(clock::now() - t0).count(); };
  s.culled_points = cullPoints(map, kf);
  auto t = clock::now();
  if (params_.triangulation && !map.keyframe(kf).fv.empty()) s.triangulated = triangulate(map, kf);
  s.ms_triangulation = ms(t);
  t = clock::now();
  if (params_.fuse) s.fused = fuseNeighbours(map, kf);
  s.ms_fuse = ms(t);
  if (params_.local_bundle_adjustment && map.keyframes().size() > 2)
    return LocalBAProblem::build(kf, map, cam_, inv_sigma2_, far_disparity_weight_,
                                 {params_.disparity_offset_sigma_px, params_.disparity_offset_averaging, params_.disparity_offset_max_px});
  return std::nullopt;
}

void LocalMapper::stepsAfterBA(Map& map, long kf, std::optional<LocalBAProblem>& problem, LocalMappingStats& s) {
  using clock = std::chrono::steady_clock;
  if (problem) {
    s.ba = problem->apply(map, orb_);
    if (s.ba.disparity_offset_estimated)
      core::logDebug("local BA at keyframe " + std::to_string(map::localIndex(kf)) + ": stereo disparity offset " +
                     std::to_string(map.disparityOffset()) + " px (this BA's estimate " + std::to_string(s.ba.disparity_offset_window_px) + ")");
  }
  const auto t = clock::now();
  if (params_.keyframe_culling && !map.keyframe(kf).bad) s.culled_keyframes = cullKeyFrames(map, kf);
  s.ms_keyframe_culling = std::chrono::duration<double, std::milli>(clock::now() - t).count();
  if (!map.keyframe(kf).bad) {
    for (long k : map.bestCovisible(kf, 20)) map.updateConnections(k);
    map.updateConnections(kf);
  }
  map.announceKeyFrame(kf);  // delivered when the caller's (or our) lock is released
}

template <class Lock>
LocalMappingStats LocalMapper::run(const Lock& locked, long kf, const std::vector<long>& recent, const std::function<bool()>& interrupt) {
  LocalMappingStats s;
  using clock = std::chrono::steady_clock;
  std::optional<LocalBAProblem> problem;
  clock::time_point t_ba;
  recent_.insert(recent_.end(), recent.begin(), recent.end());
  {
    auto lock = locked();
    Map& map = *lock;
    if (!map.keyframes().count(kf) || map.keyframe(kf).bad) return s;
    problem = stepsBeforeBA(map, kf, s);
    t_ba = clock::now();
  }
  if (problem) problem->solve(params_.ba_iterations, interrupt);  // the expensive part, without the lock
  auto lock = locked();
  Map& map = *lock;
  stepsAfterBA(map, kf, problem, s);
  s.ms_bundle_adjustment = std::chrono::duration<double, std::milli>(clock::now() - t_ba).count() - s.ms_keyframe_culling;
  return s;
}

LocalMappingStats LocalMapper::begin(Map& map, long kf, const std::vector<long>& recent) {
  LocalMappingStats s = complete(map);  // one at a time, in keyframe order
  recent_.insert(recent_.end(), recent.begin(), recent.end());
  if (!map.keyframes().count(kf) || map.keyframe(kf).bad) return s;
  LocalMappingStats before;
  std::optional<LocalBAProblem> problem = stepsBeforeBA(map, kf, before);
  s.culled_points += before.culled_points, s.triangulated += before.triangulated, s.fused += before.fused;
  s.ms_triangulation += before.ms_triangulation, s.ms_fuse += before.ms_fuse;
  deferred_.emplace();
  deferred_->keyframe = kf;
  deferred_->problem = std::move(problem);
  if (deferred_->problem) {
    LocalBAProblem* p = &*deferred_->problem;  // stays put in deferred_ until complete() has waited
    const int iterations = params_.ba_iterations;
    deferred_->solving = std::async(std::launch::async, [p, iterations] { p->solve(iterations); });
  }
  return s;
}

LocalMappingStats LocalMapper::complete(Map& map) {
  LocalMappingStats s;
  if (!deferred_) return s;
  const auto t0 = std::chrono::steady_clock::now();
  std::exception_ptr error;
  if (deferred_->solving.valid()) {
    try {
      deferred_->solving.get();  // waits: only then may the problem move
    } catch (...) {
      error = std::current_exception();
    }
  }
  Deferred d = std::move(*deferred_);
  deferred_.reset();
  if (error) std::rethrow_exception(error);
  if (map.keyframes().count(d.keyframe)) stepsAfterBA(map, d.keyframe, d.problem, s);
  // What the caller's frame paid: the wait for the solve and the write-back.
  s.ms_bundle_adjustment = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() - s.ms_keyframe_culling;
  return s;
}

int LocalMapper::cullPoints(Map& map, long kf) {
  std::vector<long> keep;
  int culled = 0;
  for (long pid : recent_) {
    if (!map.pointIsGood(pid)) continue;
    const auto& p = map.point(pid);
    const long age = kf - p.first_keyframe;
    if (p.foundRatio() < params_.point_min_found_ratio || (age >= 2 && p.observations.size() <= 2)) {
      map.setBad(pid);
      ++culled;
    } else if (age < 3) {
      keep.push_back(pid);
    }
  }
  recent_ = keep;
  return culled;
}

namespace {
Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/** Reprojection chi-square of X in a keyframe's keypoint i (with the right image when stereo). */
double reprojectionChi2(const KeyFrame& kf, int i, const Eigen::Vector3d& X, const Camera& cam, double inv_sigma2,
                        bool& in_front) {
  const Eigen::Vector3d c = kf.T_cw * X;
  in_front = c.z() > 0;
  if (!in_front) return 1e9;
  const auto& k = kf.features.keypoints[static_cast<size_t>(i)];
  const double u = cam.fx * c.x() / c.z() + cam.cx, v = cam.fy * c.y() / c.z() + cam.cy;
  double e2 = (u - k.pt.x) * (u - k.pt.x) + (v - k.pt.y) * (v - k.pt.y);
  if (kf.stereo(i)) {
    const double ur = u - cam.bf() / c.z() - kf.u_right[static_cast<size_t>(i)];
    e2 += ur * ur;
  }
  return e2 * inv_sigma2;
}
}  // namespace

int LocalMapper::triangulate(Map& map, long kfid) {
  const KeyFrame& kf1 = map.keyframe(kfid);
  Eigen::Matrix3d K;
  K << cam_.fx, 0, cam_.cx, 0, cam_.fy, cam_.cy, 0, 0, 1;
  const Eigen::Matrix3d Kinv = K.inverse();
  const Eigen::Vector3d O1 = kf1.centre();
  const double min_cos = std::cos(params_.min_parallax_deg * M_PI / 180.0);
  const double ratio_factor = 1.5 * orb_.scaleFactor();
  const bool stereo_first = params_.new_point_depth == "stereo";
  int created = 0;
  for (long n : map.bestCovisible(kfid, static_cast<size_t>(params_.triangulation_neighbours))) {
    const KeyFrame& kf2 = map.keyframe(n);
    if (kf2.fv.empty()) continue;
    const Eigen::Vector3d O2 = kf2.centre();
    if (!cam_.monocular()) {
      if ((O2 - O1).norm() < cam_.baseline_m) continue;  // a shorter baseline than the stereo pair's adds nothing
    } else {
      // Monocular: skip neighbours too close for the scene depth (ORB-SLAM: baseline / median
      // depth < 0.01).
      const auto depth = map.medianDepth(kf2.T_cw, kf2.map_points);
      if (!depth || (O2 - O1).norm() / *depth < 0.01) continue;
    }
    const Eigen::Matrix3d R12 = kf1.T_cw.linear() * kf2.T_cw.linear().transpose();
    const Eigen::Vector3d t12 = -R12 * kf2.T_cw.translation() + kf1.T_cw.translation();
    const Eigen::Matrix3d F12 = Kinv.transpose() * skew(t12) * R12 * Kinv;
    Eigen::Matrix<double, 3, 4> P1, P2;
    P1 << kf1.T_cw.linear(), kf1.T_cw.translation();
    P2 << kf2.T_cw.linear(), kf2.T_cw.translation();
    const Eigen::Matrix3d Rwc1 = kf1.T_cw.linear().transpose(), Rwc2 = kf2.T_cw.linear().transpose();
    for (const auto& [i1, i2] : searchForTriangulation(kf1, kf2, F12, orb_, cam_)) {
      const auto& k1 = kf1.features.keypoints[static_cast<size_t>(i1)];
      const auto& k2 = kf2.features.keypoints[static_cast<size_t>(i2)];
      const bool s1 = kf1.stereo(i1), s2 = kf2.stereo(i2);
      const Eigen::Vector3d xn1 = Kinv * Eigen::Vector3d(k1.pt.x, k1.pt.y, 1), xn2 = Kinv * Eigen::Vector3d(k2.pt.x, k2.pt.y, 1);
      const Eigen::Vector3d ray1 = Rwc1 * xn1, ray2 = Rwc2 * xn2;
      const double cos_rays = ray1.dot(ray2) / (ray1.norm() * ray2.norm());
      const double cos_stereo1 = s1 ? std::cos(2 * std::atan2(cam_.baseline_m / 2, kf1.depth_m[static_cast<size_t>(i1)])) : cos_rays + 1;
      const double cos_stereo2 = s2 ? std::cos(2 * std::atan2(cam_.baseline_m / 2, kf2.depth_m[static_cast<size_t>(i2)])) : cos_rays + 1;
      const double cos_stereo = std::min(cos_stereo1, cos_stereo2);
      Eigen::Vector3d X;
      if (stereo_first && (s1 || s2)) {
        // The stereo depth, whatever the rays' parallax, and the new keyframe's where it has one:
        // choosing by a noisy measurement (the larger parallax, the nearer depth) would again
        // keep the measurements whose noise shortened the depth.
        X = s1 ? kf1.unprojectWorld(i1, cam_.fx, cam_.fy, cam_.cx, cam_.cy) : kf2.unprojectWorld(i2, cam_.fx, cam_.fy, cam_.cx, cam_.cy);
      } else if (cos_rays < cos_stereo && cos_rays > 0 && (s1 || s2 || cos_rays < min_cos)) {
        X = triangulateLinear(xn1.head<2>(), xn2.head<2>(), P1, P2);
        if (!X.allFinite()) continue;
      } else if (s1 && cos_stereo1 < cos_stereo2) {
        X = kf1.unprojectWorld(i1, cam_.fx, cam_.fy, cam_.cx, cam_.cy);
      } else if (s2 && cos_stereo2 < cos_stereo1) {
        X = kf2.unprojectWorld(i2, cam_.fx, cam_.fy, cam_.cx, cam_.cy);
      } else {
        continue;  // too little parallax
      }
      bool front1, front2;
      const double e1 = reprojectionChi2(kf1, i1, X, cam_, inv_sigma2_[static_cast<size_t>(k1.octave)], front1);
      if (!front1 || e1 > (s1 ? core::kChi2StereoRounded : core::kChi2Mono95)) continue;
      const double e2 = reprojectionChi2(kf2, i2, X, cam_, inv_sigma2_[static_cast<size_t>(k2.octave)], front2);
      if (!front2 || e2 > (s2 ? core::kChi2StereoRounded : core::kChi2Mono95)) continue;
      const double dist1 = (X - O1).norm(), dist2 = (X - O2).norm();
      if (dist1 <= 0 || dist2 <= 0) continue;
      const double ratio_dist = dist2 / dist1;
      const double ratio_octave = orb_.scales()[static_cast<size_t>(k1.octave)] / orb_.scales()[static_cast<size_t>(k2.octave)];
      if (ratio_dist * ratio_factor < ratio_octave || ratio_dist > ratio_octave * ratio_factor) continue;
      const long pid = map.addMapPoint(X, kfid, i1);
      map.addObservation(pid, n, i2);
      map.updatePoint(pid, orb_);
      recent_.push_back(pid);
      ++created;
    }
  }
  return created;
}

int LocalMapper::fuseNeighbours(Map& map, long kf) {
  std::vector<long> targets;
  std::set<long> seen{kf};
  for (long n : map.bestCovisible(kf, static_cast<size_t>(params_.fuse_neighbours))) {
    if (seen.insert(n).second) targets.push_back(n);
    for (long m : map.bestCovisible(n, 5))
      if (seen.insert(m).second) targets.push_back(m);
  }
  int fused = 0;
  // The new keyframe's points into the neighbours...
  for (long t : targets) {
    const std::vector<long> points = map.pointsOf({kf});
    fused += fuse(t, points, map, cam_, orb_, inv_sigma2_);
  }
  // ...and the neighbours' points into the new keyframe.
  const std::vector<long> candidates = map.pointsOf(targets);
  fused += fuse(kf, candidates, map, cam_, orb_, inv_sigma2_);
  for (long pid : map.keyframe(kf).map_points)
    if (pid >= 0 && map.pointIsGood(pid)) map.updatePoint(pid, orb_);
  map.updateConnections(kf);
  return fused;
}

int LocalMapper::cullKeyFrames(Map& map, long kf) {
  int culled = 0;
  long first = map.keyframes().empty() ? -1 : map.keyframes().begin()->first;
  for (long id : map.bestCovisible(kf, 1000000)) {
    if (id == first || id >= kf) continue;  // newer ones: a concurrent tracker may use them
    const KeyFrame& k = map.keyframe(id);
    int points = 0, redundant = 0;
    for (size_t i = 0; i < k.map_points.size(); ++i) {
      const long pid = k.map_points[i];
      if (pid < 0 || !map.pointIsGood(pid)) continue;
      if (!cam_.monocular() && !(k.depth_m[i] > 0 && k.close[i])) continue;  // stereo: only close points count
      ++points;
      const auto& obs = map.point(pid).observations;
      if (static_cast<int>(obs.size()) <= params_.redundant_observers) continue;
      const int level = k.features.keypoints[i].octave;
      int others = 0;
      for (const auto& [okf, idx] : obs) {
        if (okf == id) continue;
        if (map.keyframe(okf).features.keypoints[static_cast<size_t>(idx)].octave <= level + 1) ++others;
        if (others >= params_.redundant_observers) break;
      }
      if (others >= params_.redundant_observers) ++redundant;
    }
    if (points > 0 && redundant > params_.redundant_ratio * points) {
      map.setBadKeyFrame(id);
      ++culled;
    }
  }
  return culled;
}

}  // namespace orbis::tracking
