#include "orbis/tracking/Tracker.h"
#include "orbis/tracking/TwoView.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Stats.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"
#include "orbis/tracking/Pnp.h"

namespace orbis::tracking {

void TrackingParams::describe(core::ParamTable& t) {
  t.add("init_min_stereo_points", init_min_stereo_points, "stereo points needed to start a map").min(10);
  t.add("min_frames_between_keyframes", min_frames_between_keyframes, "ORB-SLAM mMinFrames").min(0);
  t.add("max_frames_between_keyframes", max_frames_between_keyframes, "ORB-SLAM mMaxFrames (the frame rate)").min(1);
  t.add("close_tracked_min", close_tracked_min, "keyframe when fewer close points are tracked...").min(0);
  t.add("close_untracked_min", close_untracked_min, "...and more close points could be created").min(0);
  t.add("keyframe_inlier_ratio", keyframe_inlier_ratio, "keyframe when tracked points fall below this share of the reference keyframe's").range(0, 1);
  t.add("motion_min_matches", motion_min_matches, "motion-model matches below which the search widens").min(0);
  t.add("motion_search_radius_px", motion_search_radius_px, "motion-model projection window at level 0").min(1);
  t.add("min_inliers_motion", min_inliers_motion, "inliers for motion-model / reference-keyframe tracking").min(3);
  t.add("min_inliers_local_map", min_inliers_local_map, "inliers after local-map tracking").min(3);
  t.add("weak_tracking_inliers", weak_tracking_inliers, "fewer local-map inliers after the motion model: also try the reference keyframe, keep the better").min(0);
  t.add("min_inliers_after_relocalisation", min_inliers_after_relocalisation, "inliers needed shortly after a relocalisation").min(3);
  t.add("local_map_radius_factor", local_map_radius_factor, "local-map projection window factor").min(0.1);
  t.add("local_keyframes", local_keyframes, "largest local map, in keyframes").min(1);
  t.add("lost_new_map_s", lost_new_map_s, "lost this long: start a new map, keeping the old").min(0);
  t.add("lost_new_map_frames", lost_new_map_frames, "...and after this many failed frames (photos seconds apart get as many tries as video)").min(1);
  t.add("relocalisation_candidates", relocalisation_candidates, "keyframes tried by relocalisation").min(1);
  t.add("ransac_seed", ransac_seed, "seed of PnP and two-view RANSAC (deterministic runs)").min(0);
  t.add("mono_keyframe_inlier_ratio", mono_keyframe_inlier_ratio, "monocular: keyframe when tracked points fall below this share of the reference keyframe's").range(0, 1);
  t.add("init_min_matches", init_min_matches, "monocular initialisation: matches needed between the two views").min(8);
  t.add("init_search_radius_px", init_search_radius_px, "monocular initialisation: match search radius (0 = whole image, for wide baselines)").min(0);
  t.add("init_min_parallax_deg", init_min_parallax_deg, "monocular initialisation: least parallax of the triangulated points").range(0.01, 45);
  t.add("init_min_triangulated", init_min_triangulated, "monocular initialisation: least points with parallax").min(8);
  t.add("keyframe_frame_gap_s", keyframe_frame_gap_s,
        "a tracked frame at least this long after the previous frame is always a keyframe (photo surveys: the next photo "
        "overlaps the map less; 0 = off)").min(0);
  t.add("pnp_fallback_keyframes", pnp_fallback_keyframes,
        "when the motion model, the prior and the reference keyframe all fail: match this many recent keyframes by bag of "
        "words and solve PnP RANSAC before relocalising (photo surveys; 0 = off)").range(0, 50);
  t.add("two_view_fallback", two_view_fallback,
        "monocular, when the motion model, the prior and the reference keyframe fail: the relative pose to the last keyframe "
        "from their own keypoint matches (two-view geometry, as the initialisation), scaled by the keyframe's map points among "
        "them, before the recent-keyframe PnP fallback (photo surveys whose photos overlap two by two but little three by three)");
  t.add("two_view_fallback_min_matches", two_view_fallback_min_matches,
        "two-view fallback: keypoint matches with the last keyframe it needs (fewer than the initialisation's init_min_matches: "
        "it tracks one photo, the map's points check it, it does not found a map)").min(8);
  t.add("two_view_fallback_min_points", two_view_fallback_min_points,
        "two-view fallback: points its reconstruction must triangulate (init_min_triangulated for the initialisation)").min(8);
  t.add("far_disparity_weight", far_disparity_weight,
        "weight of a far stereo match's right-image residual in pose optimisation and bundle adjustment (beyond [stereo] "
        "close_depth_baselines): 1 = a full stereo observation (ORB-SLAM2), 0 = a monocular bearing").range(0, 1);
  t.add("prior_consistency_factor", prior_consistency_factor, "a tracked pose farther than this many prior radii from the prior position (GPS) is a failure: relocalise (0 = off)").min(0);
  t.add("init_nadir_plane", init_nadir_plane, "monocular initialisation: of two valid homography decompositions take the plane facing the camera (nadir UAV over flat ground; ORB-SLAM refuses both)");
  t.add("init_max_frames", init_max_frames, "monocular initialisation: replace the first view after this many failed frames").min(1);
  t.add("pose_source", pose_source,
        "tracker: poses from visual tracking; file: each frame's pose from pose_file (external odometry); odometry: from the log's "
        "CObservationOdometry ([sensors] odometry; planar x, y, yaw). Either is chained from the "
        "reference keyframe, the frame's features associated with the local map at that pose (keyframes, stereo points and "
        "loops as usual; the back-end corrects them; set [local_mapping] local_bundle_adjustment = false to keep the source's motion)")
      .oneOf({"tracker", "file", "odometry"});
  t.add("pose_file", pose_file, "pose_source = file: TUM poses (time tx ty tz qx qy qz qw) of the vehicle frame in the source's own world");
  t.add("pose_file_max_dt_s", pose_file_max_dt_s, "pose_source = file or odometry: a frame without a pose this close in time is not tracked").min(0.0);
  t.add("keyframe_distance_m", keyframe_distance_m, "pose_source = file or odometry: a keyframe after this much motion since the last (or max_frames_between_keyframes)").min(0.0);
  t.add("keyframe_angle_deg", keyframe_angle_deg, "pose_source = file: ... or this much rotation").min(0.0);
  t.add("init_min_gps_baseline_m", init_min_gps_baseline_m, "monocular initialisation: least GPS baseline that sets the map scale (else median depth 1)").min(0);
  t.add("init_gps_baseline_sigmas", init_gps_baseline_sigmas, "monocular initialisation: the GPS baseline must also exceed this many combined fix sigmas; shorter ones wait (up to init_max_frames) for a longer one").min(0);
}

std::string toString(TrackingState s) {
  switch (s) {
    case TrackingState::NotInitialized: return "NOT_INITIALIZED";
    case TrackingState::Ok: return "OK";
    case TrackingState::RecentlyLost: return "RECENTLY_LOST";
    case TrackingState::Lost: return "LOST";
  }
  return "?";
}

using core::msSince;

Tracker::Tracker(const TrackingParams& p, const Camera& cam, const features::OrbExtractor& orb,
                 const features::Vocabulary* voc, const LocalMappingParams& mapping, Atlas* atlas, int localisation_map)
    : params_(p), cam_(cam), orb_(orb), voc_(voc && !voc->empty() ? voc : nullptr), mapper_(mapping, cam, orb, p.far_disparity_weight),
      initialiser_(p, cam, orb, voc_), relocaliser_(p, cam, orb, voc_) {
  params_.validate();
  ba_deferred_frames_ = mapping.local_bundle_adjustment ? mapping.ba_deferred_frames : 0;
  inv_sigma2_ = inverseLevelSigma2(orb);
  if (!atlas) {
    own_atlas_ = std::make_unique<Atlas>();
    atlas = own_atlas_.get();
  }
  atlas_ = atlas;
  if (localisation_map < 0) {
    openMap();
    return;
  }
  if (!atlas_->hasMap(localisation_map)) throw core::Error("localisation: the Atlas has no map " + std::to_string(localisation_map));
  localisation_ = true;
  map_id_ = localisation_map;
  auto w = atlas_->write(map_id_);
  map_ = &*w;
  seen_corrections_ = map_->corrections();
  state_ = TrackingState::Lost;  // relocalise on the map from the first frame
}

void Tracker::openMap() {
  map_id_ = atlas_->createMap();
  auto w = atlas_->write(map_id_);
  w->setScaleFixed(!cam_.monocular());  // a stereo map's scale is metric
  map_ = &*w;
  seen_corrections_ = 0;
}

void Tracker::followCorrections() {
  // Corrections applied since the last frame (a loop, a pose graph, GPS moving a monocular map
  // into ENU): the last frame moves with its reference keyframe, so the motion model predicts in
  // the corrected world; a relative motion only changes its length with a scale.
  for (int i = seen_corrections_; i < map_->corrections(); ++i) {
    const core::Sim3 W = map_->worldChange(i, reference_kf_);
    if (have_last_) last_.T_cw = W.applyToCameraPose(last_.T_cw);
    velocity_.translation() *= W.scale;
  }
  seen_corrections_ = map_->corrections();
}

bool Tracker::initialise(Frame& f) {
  InitialisationResult r = initialiser_.initialise(f, *map_, prior_);
  if (!r.ok) return false;
  reference_kf_ = last_kf_ = r.last_keyframe;
  if (prior_.position_m) keyframe_gps_m_[last_kf_] = *prior_.position_m;
  last_kf_frame_ = f.id;
  pending_recent_.insert(pending_recent_.end(), r.created_points.begin(), r.created_points.end());
  initialisations_.push_back(r.record);
  return true;
}

bool Tracker::trackMotionModel(Frame& f, int& matches) {
  Eigen::Isometry3d velocity = velocity_;
  // The gyro's rotation since the last frame replaces the constant-velocity one (fast turns).
  // The displacement (in the last camera's frame) stays the constant-velocity one.
  if (prior_.R_since && std::abs(prior_.rotation_since_s - last_.time_s) < 1e-6) {
    const Eigen::Vector3d displacement = -(velocity_.linear().transpose() * velocity_.translation());
    velocity.linear() = prior_.R_since->transpose();
    velocity.translation() = -(velocity.linear() * displacement);
    ++gyro_predictions_;
  }
  f.T_cw = velocity * last_.T_cw;
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  matches = searchByProjection(f, last_, *map_, cam_, orb_, params_.motion_search_radius_px);
  if (matches < params_.motion_min_matches) {
    std::fill(f.map_points.begin(), f.map_points.end(), -1);
    matches = searchByProjection(f, last_, *map_, cam_, orb_, 2 * params_.motion_search_radius_px);
  }
  if (matches < params_.motion_min_matches) return false;
  const int inliers = optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
  dropOutliers(f);
  return inliers >= params_.min_inliers_motion;
}

bool Tracker::trackFromPrior(Frame& f, int& matches) {
  // The last frame's points from the predicted pose, then the points of the keyframes around
  // the predicted position (or the reference keyframe's neighbourhood) with a wide window.
  f.T_cw = *prior_.T_cw;
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  // The window covers the prior's uncertainty: a displacement from two fixes is off by about
  // sqrt(2) sigma, which at the scene's depth is fx sqrt(2) sigma / depth pixels (twice that).
  double window_px = 2 * params_.motion_search_radius_px;
  if (prior_.position_sigma_m > 0) {
    const auto depth = map_->medianDepth(last_.T_cw, last_.map_points);
    if (depth && *depth > 0) window_px = std::max(window_px, 2.0 * cam_.fx * std::sqrt(2.0) * prior_.position_sigma_m / *depth);
  }
  window_px = std::min(window_px, 0.25 * std::max(cam_.width, cam_.height));
  matches = searchByProjection(f, last_, *map_, cam_, orb_, window_px);
  if (matches < params_.motion_min_matches) {
    std::vector<long> kfs;
    const Eigen::Vector3d centre = f.centre();
    const double radius = std::max(prior_.radius_m, 10.0);
    for (const auto& [id, kf] : map_->keyframes())
      if (!kf.bad && (kf.centre() - centre).norm() < radius) kfs.push_back(id);
    if (kfs.empty() && reference_kf_ >= 0) {
      kfs.push_back(reference_kf_);
      for (long c : map_->bestCovisible(reference_kf_, 10)) kfs.push_back(c);
    }
    const std::vector<long> points = map_->pointsOf(kfs);
    matches += searchByProjection(f, points, *map_, cam_, orb_, std::max(4.0, window_px / 4.0), false);
  }
  {
    const Eigen::Vector3d c = prior_.T_cw->inverse().translation(), l = last_.centre();
    core::logDebug("frame " + std::to_string(f.id) + ": tracking from the prior pose at " + std::to_string(c.x()) + " " +
                   std::to_string(c.y()) + " " + std::to_string(c.z()) + " (" + std::to_string((c - l).norm()) +
                   " m from the last frame), window " + std::to_string(window_px) + " px: " + std::to_string(matches) + " matches");
  }
  if (matches < params_.motion_min_matches) return false;
  const int inliers = optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
  dropOutliers(f);
  return inliers >= params_.min_inliers_motion;
}

bool Tracker::trackReferenceKeyFrame(Frame& f, int& matches) {
  if (voc_) f.computeBow(*voc_);
  matches = searchByBoW(f, map_->keyframe(reference_kf_), *map_);
  if (matches < 15) return false;
  const std::vector<long> associations = f.map_points;
  // GPS-SLAM: start from the GPS-predicted pose rather than the last frame's.
  f.T_cw = prior_.T_cw ? *prior_.T_cw : last_.T_cw;
  int inliers = optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
  if (!prior_.T_cw && !prior_.centre && params_.pnp_fallback_keyframes > 0) {
    // Without a prediction the last pose can be far from the frame's (photos tens of metres
    // apart), and over flat ground the optimisation then settles on a rotation that mimics the
    // translation. PnP RANSAC on the same matches needs no start: the one with more inliers wins.
    Frame alt = f;
    alt.map_points = associations;
    const int alt_inliers = poseFromPnp(alt, 300);
    if (alt_inliers > inliers) {
      f = std::move(alt);
      inliers = alt_inliers;
    }
  }
  dropOutliers(f);
  return inliers >= params_.min_inliers_motion;
}

int Tracker::poseFromPnp(Frame& f, int iterations) const {
  if (!poseFromAssociations(f, *map_, cam_, params_.ransac_seed, params_.min_inliers_motion, 4.0, iterations)) return 0;
  std::fill(f.outlier.begin(), f.outlier.end(), false);
  return optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
}

bool Tracker::trackRecentKeyFramesPnp(Frame& f, int& matches) {
  // The last keyframes (the reference, the newest and their best covisible ones). First by bag
  // of words, keyframe by keyframe and pooled, so that a frame overlapping each of them a little
  // still has enough correspondences; then, if PnP finds no pose in those, by mutual best matches
  // over all their points (self-similar terrain, where vocabulary nodes and a strict ratio test
  // leave too few). The pose comes from PnP RANSAC: no prediction is needed.
  std::vector<long> kfs;
  auto add = [&](long k) {
    if (k >= 0 && static_cast<int>(kfs.size()) < params_.pnp_fallback_keyframes && !map_->keyframe(k).bad &&
        std::find(kfs.begin(), kfs.end(), k) == kfs.end())
      kfs.push_back(k);
  };
  add(reference_kf_);
  add(last_kf_);
  for (long k : {reference_kf_, last_kf_})
    if (k >= 0)
      for (long c : map_->bestCovisible(k, params_.pnp_fallback_keyframes)) add(c);
  if (voc_) f.computeBow(*voc_);
  auto solve = [&](const char* how, int iterations) {
    matches = 0;
    for (long pid : f.map_points) matches += pid >= 0 ? 1 : 0;
    if (matches < 15) return false;
    const int inliers = poseFromPnp(f, iterations);
    core::logDebug("frame " + std::to_string(f.id) + ": PnP on " + how + " of " + std::to_string(kfs.size()) +
                   " recent keyframes: " + std::to_string(matches) + " matches, " + std::to_string(inliers) + " inliers");
    dropOutliers(f);
    return inliers >= params_.min_inliers_motion;
  };
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  std::set<long> taken;
  for (long k : kfs) {
    Frame trial = f;
    searchByBoW(trial, map_->keyframe(k), *map_, 0.75);
    for (size_t i = 0; i < f.size(); ++i) {
      const long pid = trial.map_points[i];
      if (pid >= 0 && f.map_points[i] < 0 && map_->pointIsGood(pid) && taken.insert(pid).second) f.map_points[i] = pid;
    }
  }
  if (solve("bag-of-words matches", 300)) return true;
  std::vector<long> points;
  for (long pid : map_->pointsOf(kfs))
    if (map_->pointIsGood(pid)) points.push_back(pid);
  searchMutualBest(f, points, *map_);
  return solve("mutual best matches", 1000);
}

bool Tracker::trackTwoViewFromKeyFrame(Frame& f, int& matches) {
  matches = 0;
  if (last_kf_ < 0 || map_->keyframe(last_kf_).bad) return false;
  const KeyFrame& kf = map_->keyframe(last_kf_);
  Frame view;  // the keyframe's keypoints as a frame: matchForInitialisation reads only its features
  view.features = kf.features;
  const auto pairs = matchForInitialisation(view, f, 0);
  matches = static_cast<int>(pairs.size());
  if (matches < params_.two_view_fallback_min_matches) {
    core::logDebug("frame " + std::to_string(f.id) + ": two-view from keyframe " + std::to_string(kf.frame_id) + ": " +
                   std::to_string(matches) + " matches (need " + std::to_string(params_.two_view_fallback_min_matches) + ")");
    return false;
  }
  std::vector<cv::Point2f> p1, p2;
  pairPixels(kf.features.keypoints, f.features.keypoints, pairs, p1, p2);
  // No later frame to wait for, as the initialiser can: when R_H's model fails, the other one,
  // then the matches of the ground's plane alone (photos that share a third of their ground).
  TwoViewOptions options = twoViewOptions(params_);
  options.min_triangulated = params_.two_view_fallback_min_points;
  options.other_model_on_failure = true;
  options.planar_subset_on_failure = true;
  const TwoViewResult tv = reconstructTwoView(p1, p2, cam_, options);
  // The scale: depths of the keyframe's own map points over their two-view depths (|t| = 1).
  std::vector<double> ratios;
  if (tv.ok)
    for (size_t m = 0; m < pairs.size(); ++m) {
      const long pid = kf.map_points[static_cast<size_t>(pairs[m].first)];
      if (!tv.good[m] || pid < 0 || !map_->pointIsGood(pid)) continue;
      const double z_map = (kf.T_cw * map_->point(pid).position).z();
      if (z_map > 0 && tv.points[m].z() > 0) ratios.push_back(z_map / tv.points[m].z());
    }
  core::logDebug("frame " + std::to_string(f.id) + ": two-view from keyframe " + std::to_string(kf.frame_id) + ": " +
                 std::to_string(matches) + " matches, " + (tv.ok ? tv.model + (tv.other_model ? " (R_H " + std::to_string(tv.ratio_h) + " chose the other)" : std::string()) +
                                (tv.planar_subset > 0 ? " on the dominant plane's " + std::to_string(tv.planar_subset) + " matches" : std::string()) +
                                ", " + std::to_string(tv.triangulated) + " triangulated, " +
                                                                   std::to_string(ratios.size()) + " with map points"
                                                             : tv.reason));
  if (!tv.ok) return false;
  double scale = 0;
  if (ratios.size() >= 10) {
    std::nth_element(ratios.begin(), ratios.begin() + static_cast<long>(ratios.size() / 2), ratios.end());
    scale = ratios[ratios.size() / 2];
  } else {
    // Too few of the keyframe's points among the matches: the GPS baseline (a monocular map
    // takes its metres from GPS at initialisation).
    const auto g = keyframe_gps_m_.find(last_kf_);
    if (g == keyframe_gps_m_.end() || !prior_.position_m) return false;
    scale = (*prior_.position_m - g->second).norm();
    if (!(scale > 3 * std::max(prior_.position_sigma_m, 1.0))) return false;
  }
  Eigen::Isometry3d T_21 = tv.T_21;
  T_21.translation() *= scale;
  f.T_cw = T_21 * kf.T_cw;
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  std::fill(f.outlier.begin(), f.outlier.end(), false);
  // The pair's own points: the keyframe's existing map points where it has them, else new points
  // triangulated by the two views (scaled, in the world), observed by the keyframe and matched in
  // this frame; culled later as recent points if nothing else sees them.
  const Eigen::Isometry3d T_wk = kf.T_cw.inverse();
  const long kf_id = last_kf_;
  for (size_t m = 0; m < pairs.size(); ++m) {
    if (!tv.good[m]) continue;
    const size_t i1 = static_cast<size_t>(pairs[m].first), i2 = static_cast<size_t>(pairs[m].second);
    long pid = map_->keyframe(kf_id).map_points[i1];
    if (pid < 0 || !map_->pointIsGood(pid)) {
      pid = map_->addMapPoint(T_wk * (scale * tv.points[m]), kf_id, static_cast<int>(i1));
      map_->updatePoint(pid, orb_);
      pending_recent_.push_back(pid);
    }
    f.map_points[i2] = pid;
  }
  const int inliers = optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
  dropOutliers(f);
  return inliers >= params_.min_inliers_motion;
}

int Tracker::trackLocalMap(Frame& f, bool optimise) {
  // Local keyframes: those seeing the frame's points, plus their best covisible ones.
  std::map<long, int> votes;
  for (long pid : f.map_points)
    if (pid >= 0 && map_->pointIsGood(pid))
      for (const auto& [kf, idx] : map_->point(pid).observations) votes[kf]++;
  std::vector<std::pair<int, long>> ranked;
  for (const auto& [kf, n] : votes) ranked.emplace_back(n, kf);
  std::sort(ranked.begin(), ranked.end(), [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  std::set<long> local;
  for (const auto& [n, kf] : ranked) {
    if (static_cast<int>(local.size()) >= params_.local_keyframes) break;
    local.insert(kf);
  }
  if (!ranked.empty()) reference_kf_ = ranked.front().second;
  for (const auto& [n, kf] : ranked) {
    if (static_cast<int>(local.size()) >= params_.local_keyframes) break;
    for (long c : map_->bestCovisible(kf, 10)) local.insert(c);
  }
  const std::vector<long> points = map_->pointsOf(std::vector<long>(local.begin(), local.end()));
  for (long pid : f.map_points)
    if (pid >= 0 && map_->pointIsGood(pid)) map_->point(pid).visible++;
  const double factor = params_.local_map_radius_factor * (f.id - last_reloc_frame_ < 2 ? 5.0 : 1.0);
  searchByProjection(f, points, *map_, cam_, orb_, factor, true);
  if (optimise) optimizePose(f, *map_, cam_, inv_sigma2_, params_.far_disparity_weight);
  int inliers = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    const long pid = f.map_points[i];
    if (pid < 0) continue;
    if (f.outlier[i]) {
      f.map_points[i] = -1;
      f.outlier[i] = false;
      continue;
    }
    if (map_->pointIsGood(pid)) {
      map_->point(pid).found++;
      if (!map_->point(pid).observations.empty()) ++inliers;
    }
  }
  return inliers;
}

bool Tracker::relocalise(Frame& f, bool& near_prior) {
  const Relocalisation r = relocaliser_.relocalise(f, *map_, prior_, reference_kf_);
  if (!r.ok) return false;
  reference_kf_ = r.keyframe;
  last_reloc_frame_ = f.id;
  last_reloc_time_s_ = f.time_s;
  near_prior = r.near_prior;
  return true;
}

bool Tracker::needKeyFrame(const Frame& f, int inliers) const {
  const auto& ref = map_->keyframe(reference_kf_);
  const int min_obs = map_->keyframes().size() <= 2 ? 2 : 3;
  int ref_matches = 0;
  for (long pid : ref.map_points)
    if (pid >= 0 && map_->pointIsGood(pid) && static_cast<int>(map_->point(pid).observations.size()) >= min_obs) ++ref_matches;
  int tracked_close = 0, untracked_close = 0;
  for (size_t i = 0; i < f.size(); ++i) {
    if (!f.close[i]) continue;
    if (f.map_points[i] >= 0) ++tracked_close;
    else ++untracked_close;
  }
  const bool need_close = tracked_close < params_.close_tracked_min && untracked_close > params_.close_untracked_min;
  const long since = f.id - last_kf_frame_;
  const bool c1a = since >= params_.max_frames_between_keyframes;
  const bool c1b = since >= params_.min_frames_between_keyframes;  // the sequential mapper is always idle
  const bool c1c = !cam_.monocular() && (inliers < 0.25 * ref_matches || need_close);
  const double ratio = !cam_.monocular() ? params_.keyframe_inlier_ratio
                       : map_->keyframes().size() < 2 ? 0.4
                                                      : params_.mono_keyframe_inlier_ratio;
  const bool c2 = (inliers < ratio * ref_matches || need_close) && inliers > 15;
  // Photos seconds apart: the next frame overlaps the map less than this one does, so a frame
  // that tracked is kept whatever the ratio says.
  const bool sparse = params_.keyframe_frame_gap_s > 0 && have_last_ && f.time_s - last_.time_s >= params_.keyframe_frame_gap_s &&
                      inliers > 15;
  return ((c1a || c1b || c1c) && c2) || sparse;
}

void Tracker::insertKeyFrame(Frame& f) {
  if (voc_) f.computeBow(*voc_);
  const long kf = map_->addKeyFrame(f);
  map_->addToDatabase(kf);
  for (int i = 0; i < static_cast<int>(f.size()); ++i) {
    const long pid = f.map_points[static_cast<size_t>(i)];
    if (pid >= 0 && map_->pointIsGood(pid)) {
      map_->addObservation(pid, kf, i);
      map_->updatePoint(pid, orb_);
    }
  }
  // New points from stereo: all closer than the threshold, at least the 100 nearest.
  std::vector<std::pair<double, int>> by_depth;
  for (int i = 0; i < static_cast<int>(f.size()); ++i)
    if (f.depth_m[static_cast<size_t>(i)] > 0 && f.map_points[static_cast<size_t>(i)] < 0)
      by_depth.emplace_back(f.depth_m[static_cast<size_t>(i)], i);
  std::sort(by_depth.begin(), by_depth.end());
  const Eigen::Isometry3d T_wc = f.T_wc();
  int created = 0;
  for (const auto& [depth, i] : by_depth) {
    if (!f.close[static_cast<size_t>(i)] && created >= 100) break;
    const long pid = map_->addMapPoint(T_wc * f.unprojectCamera(i, cam_), kf, i);
    map_->updatePoint(pid, orb_);
    f.map_points[static_cast<size_t>(i)] = pid;
    pending_recent_.push_back(pid);
    ++created;
  }
  map_->updateConnections(kf);
  last_kf_ = kf;
  last_kf_frame_ = f.id;
  reference_kf_ = kf;
  if (prior_.position_m) keyframe_gps_m_[kf] = *prior_.position_m;
}

LocalMappingStats Tracker::mapKeyFrame(bool may_defer) {
  // Sequential: local mapping now, under the lock track() holds, its BA perhaps deferred to the
  // next frames. Real-time: queued, pushed by track() once the lock is released.
  KeyFrameJob job{last_kf_, std::move(pending_recent_)};
  pending_recent_.clear();
  if (kf_queue_) {
    pending_push_ = std::move(job);
    return {};
  }
  if (may_defer && ba_deferred_frames_ > 0) {
    deferred_frames_left_ = ba_deferred_frames_;
    deferred_started_ = true;
    return mapper_.begin(*map_, job.keyframe, job.recent_points);
  }
  const LocalMappingStats done = mapper_.complete(*map_);
  LocalMappingStats s = mapper_.process(*map_, job.keyframe, job.recent_points);
  addCompletion(s, done);
  return s;
}

LocalMappingStats Tracker::completeDeferredBA() {
  deferred_started_ = false;
  deferred_frames_left_ = 0;
  return mapper_.complete(*map_);
}

void Tracker::startNewMap() {
  if (mapper_.deferred()) completeDeferredBA();  // on the old map, before it is left
  openMap();
  state_ = TrackingState::NotInitialized;
  have_velocity_ = have_last_ = false;
  reference_kf_ = last_kf_ = -1;
  initialiser_.reset();
  mapper_.reset();
  pending_recent_.clear();
}

Tracker::~Tracker() { stopMapperThread(); }  // a deferred BA's solve is waited for, not applied

void Tracker::startConcurrentMapping(size_t capacity) {
  queue_capacity_ = std::max<size_t>(1, capacity);
  launchMapper();
}

void Tracker::launchMapper() {
  kf_queue_ = std::make_unique<core::BoundedQueue<KeyFrameJob>>(queue_capacity_);
  const int map = map_id_;
  core::BoundedQueue<KeyFrameJob>* queue = kf_queue_.get();
  mapper_thread_ = std::thread([this, map, queue] {
    try {
      while (auto job = queue->pop())
        mapper_.processConcurrently(*atlas_, map, job->keyframe, job->recent_points, [queue] { return queue->size() > 0; });
    } catch (...) {  // reported by the next track() call rather than terminating the program
      mapper_error_ = std::current_exception();
      mapper_failed_.store(true, std::memory_order_release);
      queue->close();
    }
  });
}

void Tracker::finishMapping() {
  if (mapper_.deferred()) {
    auto w = atlas_->write(map_id_);
    completeDeferredBA();
  }
  stopMapperThread();
}

void Tracker::stopMapperThread() {
  if (!kf_queue_) return;
  kf_queue_->close();  // pop() drains what is queued, then ends
  if (mapper_thread_.joinable()) mapper_thread_.join();
  kf_queue_.reset();
}

TrackResult Tracker::track(Frame f, const FramePrior& prior) {
  prior_ = prior;
  if (kf_queue_ && mapper_failed_.load(std::memory_order_acquire)) {
    finishMapping();  // joins the thread: mapper_error_ is safe to read
    mapper_failed_ = false;
    std::rethrow_exception(mapper_error_);
  }
  TrackResult r;
  {
    // The whole frame under the map's write lock; the events it posted (a new keyframe after its
    // local mapping in sequential mode) are delivered when the lock is released.
    Atlas::Writer w = atlas_->write(map_id_);
    followCorrections();
    r = trackLocked(std::move(f));
    // Sequential, deferred BA: applied after ba_deferred_frames frames tracked on the map as it
    // was (a keyframe or a new map applies it earlier, inside trackLocked).
    if (mapper_.deferred()) {
      if (deferred_started_) {
        deferred_started_ = false;
      } else if (--deferred_frames_left_ <= 0) {
        const auto t = std::chrono::steady_clock::now();
        addCompletion(r.mapping, completeDeferredBA());
        r.ms_mapping += msSince(t);
      }
    }
  }
  if (pending_push_) {
    // May wait for the mapper (it needs the lock just released); false if the mapper failed:
    // reported with the next frame.
    kf_queue_->push(std::move(*pending_push_));
    pending_push_.reset();
  }
  if (new_map_requested_) {  // outside the lock: the mapper finishes the old map first
    new_map_requested_ = false;
    finishMapping();
    startNewMap();
    launchMapper();
  }
  return r;
}

TrackResult Tracker::trackLocked(Frame f) {
  TrackResult r;
  // Stereo: the frame's disparities to the map's offset (local BA's estimate); a new map starts
  // from the last map's, so that the estimate carries over a loss.
  if (!cam_.monocular()) {
    if (!map_->keyframes().empty()) disparity_offset_px_ = map_->disparityOffset();
    else if (!offset_seen_) disparity_offset_px_ = f.disparity_offset_px, offset_seen_ = true;
    for (Frame* g : {&f, &last_})
      if (g->disparity_offset_px != disparity_offset_px_) {
        map::shiftDisparities(g->features.keypoints, g->u_right, g->depth_m, disparity_offset_px_ - g->disparity_offset_px);
        g->disparity_offset_px = disparity_offset_px_;
      }
  }
  // A concurrent mapper may have culled the reference keyframe since the last frame.
  if (reference_kf_ >= 0 && map_->keyframe(reference_kf_).bad && last_kf_ >= 0 && !map_->keyframe(last_kf_).bad)
    reference_kf_ = last_kf_;
  using clock = std::chrono::steady_clock;
  const bool external = params_.pose_source != "tracker";
  if (state_ == TrackingState::NotInitialized && external && !prior_.external_T_wc) {
    // The outside source has no pose for this frame: the map starts at the first one it has.
    r.state = state_;
    r.map_index = map_id_;
    r.map_corrections = map_->corrections();
    return r;
  }
  if (state_ == TrackingState::NotInitialized) {
    if (initialise(f)) {
      if (external) external_at_kf_[last_kf_] = *prior_.external_T_wc;
      state_ = TrackingState::Ok;
      r.keyframe = true;
      r.has_pose = true;
      if (cam_.monocular()) {
        // As ORB-SLAM, the initial keyframes go through local mapping: triangulation over all
        // pyramid levels densifies the two-view map before the next frame needs it.
        auto tm = clock::now();
        r.mapping = mapKeyFrame(false);
        r.ms_mapping = msSince(tm);
      }
      r.inliers = static_cast<int>(map_->goodPoints());
    }
    r.state = state_;
    r.map_index = map_id_;
    r.map_corrections = map_->corrections();
    r.T_wc = f.T_wc();
    if (r.has_pose) {
      last_ = f;
      have_last_ = true;
      r.reference_keyframe = reference_kf_;
    }
    return r;
  }
  if (external) return trackExternal(std::move(f), r);
  auto t0 = clock::now();
  bool ok = false;
  int matches = 0;
  int inliers = 0;
  auto needed = [&]() {
    // ORB-SLAM's stricter bar shortly after a relocalisation: within 30 frames and 3 s (photos
    // seconds apart are not held to it for minutes).
    const bool just_relocalised = f.id - last_reloc_frame_ < 30 && f.time_s - last_reloc_time_s_ < 3.0;
    return just_relocalised ? params_.min_inliers_after_relocalisation : params_.min_inliers_local_map;
  };
  // A pose found by one of the paths below, refined against the local map (timed as such).
  auto refineOnLocalMap = [&]() {
    auto tl = clock::now();
    inliers = trackLocalMap(f);
    r.ms_local_map += msSince(tl);
    return inliers >= needed();
  };
  // The constant-velocity model is only valid when the previous frame was tracked.
  // A gap in time stamps (dropped frames, a lower frame rate) makes one frame's motion a wrong
  // prediction too.
  const bool velocity_valid = have_velocity_ && have_last_ && last_.id == f.id - 1 &&
                              f.time_s - last_.time_s < 1.5 * velocity_dt_s_ + 1e-6;
  if (state_ == TrackingState::Ok && velocity_valid) ok = trackMotionModel(f, matches);
  if (ok) {
    auto tl = clock::now();
    inliers = trackLocalMap(f);
    r.ms_local_map += msSince(tl);
    ok = inliers >= needed();
    if (ok && inliers < params_.weak_tracking_inliers && reference_kf_ >= 0) {
      // A thin local map after the motion model (fast turns): the prediction may have locked on
      // to a wrong pose. Try the reference keyframe too and keep whichever explains more points.
      Frame alt = f;
      std::fill(alt.map_points.begin(), alt.map_points.end(), -1);
      std::fill(alt.outlier.begin(), alt.outlier.end(), false);
      const long ref_before = reference_kf_;
      int alt_matches = 0;
      if (trackReferenceKeyFrame(alt, alt_matches)) {
        const int alt_inliers = trackLocalMap(alt);
        if (alt_inliers > inliers) {
          f = std::move(alt);
          inliers = alt_inliers;
          matches = alt_matches;
          r.used_reference_keyframe = true;
        } else {
          reference_kf_ = ref_before;
        }
      } else {
        reference_kf_ = ref_before;
      }
      r.ms_local_map += msSince(tl);
    }
  }
  if (!ok && prior_.T_cw && have_last_) {
    // GPS-SLAM: the motion model failed or was invalid (a dropped frame): project the last
    // frame's points from the GPS-predicted pose.
    std::fill(f.outlier.begin(), f.outlier.end(), false);
    ok = trackFromPrior(f, matches);
    r.used_prior_pose = true;
    if (ok) ok = refineOnLocalMap();
  }
  if (!ok && params_.two_view_fallback && cam_.monocular() && reference_kf_ >= 0 && have_last_) {
    std::fill(f.outlier.begin(), f.outlier.end(), false);
    ok = trackTwoViewFromKeyFrame(f, matches);
    r.used_pnp_fallback = true;
    if (ok) ok = refineOnLocalMap();
  }
  if (!ok && reference_kf_ >= 0 && have_last_) {
    // Motion model failed (or its local map was too thin, as when a turn starts): match against
    // the reference keyframe from the last pose, then the local map again. Also the first try
    // when recently lost, before relocalisation.
    std::fill(f.map_points.begin(), f.map_points.end(), -1);
    std::fill(f.outlier.begin(), f.outlier.end(), false);
    ok = trackReferenceKeyFrame(f, matches);
    r.used_reference_keyframe = true;
    r.used_prior_pose = r.used_prior_pose || prior_.T_cw.has_value();
    if (ok) ok = refineOnLocalMap();
  }
  if (!ok && params_.pnp_fallback_keyframes > 0 && !prior_.centre && reference_kf_ >= 0 && have_last_) {
    // Photos far apart, a heading that swung: no prediction held. The recent keyframes by bag of
    // words and PnP RANSAC, before relocalising over the whole map. Not with a position prior:
    // relocalisation then tries the keyframes near it first, which a kidnapped frame needs.
    std::fill(f.outlier.begin(), f.outlier.end(), false);
    ok = trackRecentKeyFramesPnp(f, matches);
    r.used_pnp_fallback = true;
    if (ok) ok = refineOnLocalMap();
  }
  r.ms_motion = msSince(t0) - r.ms_local_map;
  if (ok && prior_.centre && prior_.radius_m > 0 && params_.prior_consistency_factor > 0 &&
      (f.centre() - *prior_.centre).norm() > params_.prior_consistency_factor * prior_.radius_m) {
    // GPS-SLAM: a tracked pose far outside the GPS position's radius is a tracking failure (a
    // wrong pose after a gap, a collapsed monocular scale), whatever its inliers say: relocalise
    // near the prior instead.
    core::logDebug("frame " + std::to_string(f.id) + ": tracked pose " + std::to_string((f.centre() - *prior_.centre).norm()) +
                   " m from the prior position (radius " + std::to_string(prior_.radius_m) + " m): rejected");
    ok = false;
    r.prior_inconsistent = true;
    ++inconsistent_with_prior_;
  }
  if (!ok) {  // relocalise at once rather than losing a frame
    std::fill(f.map_points.begin(), f.map_points.end(), -1);
    std::fill(f.outlier.begin(), f.outlier.end(), false);
    auto tr = clock::now();
    ok = relocalise(f, r.prior_relocalisation);
    r.relocalised = ok;
    r.ms_relocalisation = msSince(tr);
    if (ok) ok = refineOnLocalMap();
  }
  r.matches = matches;
  r.inliers = inliers;
  if (ok) {
    state_ = TrackingState::Ok;
    lost_since_ = -1;
    lost_frames_ = 0;
    f.has_pose = true;
    if (have_last_ && last_.id == f.id - 1) {
      velocity_ = f.T_cw * last_.T_wc();
      velocity_dt_s_ = f.time_s - last_.time_s;
      have_velocity_ = true;
    } else {
      have_velocity_ = false;
    }
    // Real-time mode: no keyframe while the mapper's queue is full, unless tracking is weak; then
    // the keyframe is inserted and the tracker waits for room in the queue (back pressure).
    const bool room = !kf_queue_ || kf_queue_->size() < kf_queue_->capacity();
    if (!localisation_ && needKeyFrame(f, inliers) && (room || inliers < params_.weak_tracking_inliers)) {
      insertAndMapKeyFrame(f, r);
    }
    r.has_pose = true;
    last_ = f;
    have_last_ = true;
  } else {
    if (state_ == TrackingState::Ok) {
      state_ = TrackingState::RecentlyLost;
      lost_since_ = f.time_s;
      lost_frames_ = 0;
    } else if (lost_since_ >= 0 && f.time_s - lost_since_ > 1.0) {
      state_ = TrackingState::Lost;
    }
    have_velocity_ = false;
    ++lost_frames_;
    // A new map after lost_new_map_s and lost_new_map_frames failed frames both (photos seconds
    // apart get as many tries as video).
    if (!localisation_ && lost_since_ >= 0 && f.time_s - lost_since_ > params_.lost_new_map_s &&
        lost_frames_ >= params_.lost_new_map_frames) {
      r.state = TrackingState::Lost;
      if (kf_queue_) {
        new_map_requested_ = true;
        r.map_index = atlas_->nextMapId();  // the map it is about to start
      } else {
        startNewMap();
        r.map_index = map_id_;
      }
      return r;
    }
  }
  r.state = state_;
  r.map_index = map_id_;
  r.map_corrections = map_->corrections();
  r.T_wc = f.T_wc();
  if (r.has_pose && reference_kf_ >= 0) {
    r.reference_keyframe = reference_kf_;
    r.T_ref_c = map_->keyframe(reference_kf_).T_cw * f.T_wc();
  }
  return r;
}

void Tracker::insertAndMapKeyFrame(Frame& f, TrackResult& r, const Eigen::Isometry3d* external_pose) {
  const auto tm = std::chrono::steady_clock::now();
  const LocalMappingStats done = mapper_.deferred() ? completeDeferredBA() : LocalMappingStats{};  // keyframe order
  insertKeyFrame(f);
  if (external_pose) external_at_kf_[last_kf_] = *external_pose;
  r.mapping = mapKeyFrame();
  addCompletion(r.mapping, done);
  r.keyframe = true;
  r.ms_mapping = msSince(tm);
}

TrackResult Tracker::trackExternal(Frame f, TrackResult r) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  // The reference keyframe's source pose is known (every keyframe since the map's first has one).
  long ref = reference_kf_;
  if (ref < 0 || !external_at_kf_.count(ref)) ref = last_kf_;
  const bool ok = prior_.external_T_wc && ref >= 0 && external_at_kf_.count(ref);
  if (!ok) {
    // No pose from the source for this frame (a gap in the file): not tracked, and the next frame
    // with a pose goes on from the reference keyframe (the source's motion bridges the gap).
    if (state_ == TrackingState::Ok) {
      state_ = TrackingState::RecentlyLost;
      lost_since_ = f.time_s;
    }
    ++lost_frames_;
    have_velocity_ = false;
    r.state = state_;
    r.map_index = map_id_;
    r.map_corrections = map_->corrections();
    return r;
  }
  const Eigen::Isometry3d& O = *prior_.external_T_wc;
  const Eigen::Isometry3d T_wc = map_->keyFramePose(ref).inverse() * external_at_kf_.at(ref).inverse() * O;
  f.T_cw = T_wc.inverse();
  std::fill(f.map_points.begin(), f.map_points.end(), -1);
  std::fill(f.outlier.begin(), f.outlier.end(), false);
  reference_kf_ = ref;
  auto tl = clock::now();
  // The points of the reference keyframe, the last one and their covisible ones, projected at
  // the source's pose, seed the local map; trackLocalMap widens it by the points found.
  {
    std::vector<long> seed{ref};
    if (last_kf_ >= 0 && last_kf_ != ref) seed.push_back(last_kf_);
    for (long c : map_->bestCovisible(ref, 10)) seed.push_back(c);
    searchByProjection(f, map_->pointsOf(seed), *map_, cam_, orb_, params_.local_map_radius_factor, true);
  }
  const int inliers = trackLocalMap(f, false);  // may choose another reference keyframe (it has a source pose too)
  r.ms_local_map = msSince(tl);
  if (!external_at_kf_.count(reference_kf_)) reference_kf_ = ref;
  r.ms_motion = msSince(t0) - r.ms_local_map;
  r.inliers = r.matches = inliers;
  state_ = TrackingState::Ok;
  lost_since_ = -1;
  lost_frames_ = 0;
  f.has_pose = true;
  have_velocity_ = false;
  // A keyframe after enough motion or rotation since the last one, or max_frames_between_keyframes
  // (the visual rule, tracked inliers against the reference, does not apply: nothing is tracked).
  bool need = false;
  if (!localisation_ && last_kf_ >= 0) {
    const Eigen::Isometry3d since = map_->keyFramePose(last_kf_) * T_wc;
    const double deg = Eigen::AngleAxisd(since.linear()).angle() * 180.0 / M_PI;
    need = since.translation().norm() >= params_.keyframe_distance_m || deg >= params_.keyframe_angle_deg ||
           f.id - last_kf_frame_ >= params_.max_frames_between_keyframes;
  }
  if (need) {
    insertAndMapKeyFrame(f, r, &O);
  }
  r.has_pose = true;
  last_ = f;
  have_last_ = true;
  r.state = state_;
  r.map_index = map_id_;
  r.map_corrections = map_->corrections();
  r.T_wc = f.T_wc();
  if (reference_kf_ >= 0) {
    r.reference_keyframe = reference_kf_;
    r.T_ref_c = map_->keyframe(reference_kf_).T_cw * f.T_wc();
  }
  return r;
}

}  // namespace orbis::tracking
