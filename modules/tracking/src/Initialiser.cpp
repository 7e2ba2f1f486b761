#include "orbis/tracking/Initialiser.h"

#include <algorithm>
#include <cmath>

#include "orbis/core/Log.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"
#include "orbis/tracking/TwoView.h"

namespace orbis::tracking {

TwoViewOptions twoViewOptions(const TrackingParams& p) {
  TwoViewOptions o;
  o.min_parallax_deg = p.init_min_parallax_deg;
  o.min_triangulated = p.init_min_triangulated;
  o.seed = static_cast<uint64_t>(p.ransac_seed);
  o.prefer_fronto_parallel_plane = p.init_nadir_plane;
  return o;
}

Initialiser::Initialiser(const TrackingParams& p, const Camera& cam, const features::OrbExtractor& orb,
                         const features::Vocabulary* voc)
    : params_(p), cam_(cam), orb_(orb), voc_(voc) {
  inv_sigma2_ = inverseLevelSigma2(orb);
}

InitialisationResult Initialiser::initialise(Frame& f, Map& map, const FramePrior& prior) {
  if (cam_.monocular()) return initialiseMonocular(f, map, prior);
  InitialisationResult result;
  int stereo = 0;
  for (double d : f.depth_m) stereo += d > 0 ? 1 : 0;
  if (stereo < params_.init_min_stereo_points) return result;
  if (!f.has_pose) f.T_cw = Eigen::Isometry3d::Identity();
  f.has_pose = true;
  if (voc_) f.computeBow(*voc_);
  const long kf = map.addKeyFrame(f);
  map.addToDatabase(kf);
  const Eigen::Isometry3d T_wc = f.T_wc();
  for (int i = 0; i < static_cast<int>(f.size()); ++i) {
    if (f.depth_m[static_cast<size_t>(i)] <= 0) continue;
    const long pid = map.addMapPoint(T_wc * f.unprojectCamera(i, cam_), kf, i);
    map.updatePoint(pid, orb_);
    f.map_points[static_cast<size_t>(i)] = pid;
  }
  map.updateConnections(kf);
  result.first_keyframe = result.last_keyframe = kf;
  map.announceKeyFrame(kf);  // the first stereo keyframe does not go through local mapping
  Initialisation init;
  init.map_index = map.id();
  init.frame1 = init.frame2 = f.id;
  init.time_s = f.time_s;
  init.points = static_cast<int>(map.goodPoints());
  result.record = init;
  result.ok = true;
  return result;
}

InitialisationResult Initialiser::initialiseMonocular(Frame& f, Map& map, const FramePrior& prior) {
  InitialisationResult result;
  if (static_cast<int>(f.size()) <= params_.init_min_matches) return result;  // too few features to start from
  auto restart = [&] {
    init_ref_ = f;
    init_ref_prior_ = prior;
  };
  if (!init_ref_) {
    restart();
    return result;
  }
  const auto pairs = matchForInitialisation(*init_ref_, f, params_.init_search_radius_px);
  if (static_cast<int>(pairs.size()) < params_.init_min_matches) {
    init_failure_ = std::to_string(pairs.size()) + " matches with the first view (need " + std::to_string(params_.init_min_matches) + ")";
    core::logDebug("monocular initialisation, frame " + std::to_string(f.id) + ": " + init_failure_);
    restart();
    return result;
  }
  std::vector<cv::Point2f> p1, p2;
  pairPixels(init_ref_->features.keypoints, f.features.keypoints, pairs, p1, p2);
  // GPS-SLAM: the GPS baseline between the views becomes the map's scale, but only once it stands
  // out of the fixes' noise; until then (up to init_max_frames) wait for a longer baseline.
  double gps_baseline = 0, gps_required = 0;
  const bool gps_scale = init_ref_prior_.position_m && prior.position_m;
  if (gps_scale) {
    gps_baseline = (*prior.position_m - *init_ref_prior_.position_m).norm();
    gps_required = std::max(params_.init_min_gps_baseline_m,
                            params_.init_gps_baseline_sigmas * std::hypot(prior.position_sigma_m, init_ref_prior_.position_sigma_m));
    if (gps_baseline < gps_required && f.id - init_ref_->id < params_.init_max_frames) {
      init_failure_ = "GPS baseline " + std::to_string(gps_baseline) + " m, waiting for " + std::to_string(gps_required) + " m";
      core::logDebug("monocular initialisation, frame " + std::to_string(f.id) + ": " + init_failure_);
      return result;
    }
  }
  const TwoViewResult tv = reconstructTwoView(p1, p2, cam_, twoViewOptions(params_));
  if (!tv.ok) {
    init_failure_ = tv.reason;
    core::logDebug("monocular initialisation, frames " + std::to_string(init_ref_->id) + "-" + std::to_string(f.id) + ": " +
                   std::to_string(pairs.size()) + " matches, R_H " + std::to_string(tv.ratio_h) + ": " + tv.reason);
    if (f.id - init_ref_->id >= params_.init_max_frames) restart();
    return result;
  }
  // The initial map: the first view at the origin, both keyframes, the triangulated points.
  Frame& f1 = *init_ref_;
  f1.T_cw = Eigen::Isometry3d::Identity();
  f1.has_pose = true;
  f.T_cw = tv.T_21;
  f.has_pose = true;
  if (voc_) f1.computeBow(*voc_), f.computeBow(*voc_);
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  const long kf1 = map.addKeyFrame(f1), kf2 = map.addKeyFrame(f);
  std::vector<long> created;
  for (size_t k = 0; k < pairs.size(); ++k) {
    if (!tv.good[k]) continue;
    const long pid = map.addMapPoint(tv.points[k], kf1, pairs[k].first);
    map.addObservation(pid, kf2, pairs[k].second);
    map.updatePoint(pid, orb_);
    created.push_back(pid);
  }
  map.updateConnections(kf1);
  map.updateConnections(kf2);
  // Two-view bundle adjustment (the first keyframe anchors it), then the scale.
  LocalBAProblem ba = LocalBAProblem::build(kf2, map, cam_, inv_sigma2_, params_.far_disparity_weight);
  ba.solve(20);
  ba.apply(map, orb_);
  std::vector<double> depths;
  for (long pid : map.keyframe(kf1).map_points)
    if (pid >= 0 && map.pointIsGood(pid) && map.point(pid).observations.size() >= 2)
      depths.push_back((map.keyframe(kf1).T_cw * map.point(pid).position).z());
  int tracked = 0;
  for (long pid : map.keyframe(kf2).map_points) tracked += pid >= 0 && map.pointIsGood(pid) ? 1 : 0;
  if (depths.size() < static_cast<size_t>(params_.init_min_triangulated) || tracked < params_.init_min_triangulated) {
    init_failure_ = "two-view bundle adjustment kept " + std::to_string(tracked) + " points";
    map.clear();
    restart();
    return result;
  }
  std::nth_element(depths.begin(), depths.begin() + static_cast<long>(depths.size() / 2), depths.end());
  const double median_depth = depths[depths.size() / 2];
  if (!(median_depth > 0)) {
    init_failure_ = "non-positive median depth after bundle adjustment";
    map.clear();
    restart();
    return result;
  }
  Initialisation init;
  init.map_index = map.id();
  init.frame1 = f1.id;
  init.frame2 = f.id;
  init.time_s = f.time_s;
  init.model = tv.model;
  init.parallax_deg = tv.parallax_deg;
  init.ratio_h = tv.ratio_h;
  double scale = 1.0 / median_depth;
  init.scale_from = "median_depth";
  const double slam_baseline = (map.keyframe(kf2).centre() - map.keyframe(kf1).centre()).norm();
  if (gps_scale && slam_baseline > 0) {
    // GPS-SLAM: the map takes the GPS distance between the two views as its baseline.
    init.gps_baseline_m = gps_baseline;
    if (gps_baseline >= gps_required) {
      scale = init.gps_baseline_m / slam_baseline;
      init.scale_from = "gps";
    }
  }
  map.keyframe(kf2).T_cw.translation() *= scale;
  for (long pid : created)
    if (map.pointIsGood(pid)) map.point(pid).position *= scale;
  map.bumpGeneration();
  for (long pid : created)
    if (map.pointIsGood(pid)) map.updatePoint(pid, orb_);
  f.T_cw = map.keyframe(kf2).T_cw;
  f.map_points = map.keyframe(kf2).map_points;
  for (long& pid : f.map_points)
    if (pid >= 0 && !map.pointIsGood(pid)) pid = -1;
  map.addToDatabase(kf1);
  map.addToDatabase(kf2);
  result.created_points = created;
  result.first_keyframe = kf1;
  result.last_keyframe = kf2;
  init.points = static_cast<int>(map.goodPoints());
  result.record = init;
  result.ok = true;
  init_ref_.reset();
  init_failure_.clear();
  map.announceKeyFrame(kf1);  // kf2 is announced after its local mapping
  return result;
}

}  // namespace orbis::tracking
