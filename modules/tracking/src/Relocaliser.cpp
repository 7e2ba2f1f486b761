#include "orbis/tracking/Relocaliser.h"

#include <algorithm>
#include <set>

#include "orbis/core/Log.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"
#include "orbis/tracking/Pnp.h"

namespace orbis::tracking {

Relocaliser::Relocaliser(const TrackingParams& p, const Camera& cam, const features::OrbExtractor& orb,
                         const features::Vocabulary* voc)
    : params_(p), cam_(cam), orb_(orb), voc_(voc) {
  inv_sigma2_ = inverseLevelSigma2(orb);
}

Relocalisation Relocaliser::relocalise(Frame& f, Map& map, const FramePrior& prior, long reference_keyframe) {
  Relocalisation result;
  std::vector<long> candidates;
  std::set<long> added;
  // Keyframes near the prior get their own budget: they come before, not instead of, the
  // database's candidates.
  size_t budget = static_cast<size_t>(params_.relocalisation_candidates);
  auto add = [&](long kf) {
    if (candidates.size() < budget && !map.keyframe(kf).bad && added.insert(kf).second) candidates.push_back(kf);
  };
  if (voc_) f.computeBow(*voc_);
  size_t n_near = 0;
  if (prior.centre) {
    // GPS-SLAM: keyframes within the radius of the predicted position first, best BoW score
    // first (nearest first without a vocabulary).
    std::vector<std::pair<double, long>> near;
    for (const auto& [id, kf] : map.keyframes()) {
      if (kf.bad) continue;
      const double d = (kf.centre() - *prior.centre).norm();
      if (d > prior.radius_m) continue;
      near.emplace_back(voc_ ? -features::Vocabulary::score(f.bow, kf.bow) : d, id);
    }
    std::sort(near.begin(), near.end());
    for (const auto& [key, id] : near) add(id);
    n_near = candidates.size();
    budget += n_near;
  }
  if (voc_) {
    for (long kf : map.relocalisationCandidates(f.bow)) add(kf);
  } else {
    if (reference_keyframe >= 0) {
      add(reference_keyframe);
      for (long c : map.bestCovisible(reference_keyframe, 5)) add(c);
    }
    for (auto it = map.keyframes().rbegin(); it != map.keyframes().rend(); ++it) add(it->first);
  }
  for (size_t c = 0; c < candidates.size(); ++c) {
    const long kf = candidates[c];
    Frame trial = f;
    if (searchByBoW(trial, map.keyframe(kf), map, 0.75) < 15) continue;
    if (!poseFromAssociations(trial, map, cam_, params_.ransac_seed, 10)) continue;
    int good = optimizePose(trial, map, cam_, inv_sigma2_, params_.far_disparity_weight);
    if (good < params_.min_inliers_after_relocalisation) {
      dropOutliers(trial);
      std::vector<long> pts;
      for (long pid : map.keyframe(kf).map_points)
        if (pid >= 0) pts.push_back(pid);
      searchByProjection(trial, pts, map, cam_, orb_, 3.0, false);
      good = optimizePose(trial, map, cam_, inv_sigma2_, params_.far_disparity_weight);
    }
    // GPS-SLAM: a pose far from the predicted position is a false relocalisation (repeated
    // texture, a similar place elsewhere), however many inliers it has.
    if (good >= params_.min_inliers_after_relocalisation && prior.centre && prior.radius_m > 0 &&
        (trial.centre() - *prior.centre).norm() > prior.radius_m) {
      ++refused_;
      const Eigen::Vector3d c = trial.centre();
      core::logDebug("frame " + std::to_string(f.id) + ": relocalisation on keyframe " + std::to_string(kf) + " (" +
                     std::to_string(good) + " inliers) at " + std::to_string(c.x()) + " " + std::to_string(c.y()) + " " +
                     std::to_string(c.z()) + " is " + std::to_string((c - *prior.centre).norm()) +
                     " m from the prior (radius " + std::to_string(prior.radius_m) + " m): refused");
      continue;
    }
    if (good >= params_.min_inliers_after_relocalisation) {
      {
        const Eigen::Vector3d c = trial.centre();
        core::logDebug("frame " + std::to_string(f.id) + ": relocalised on keyframe " + std::to_string(kf) + " (" +
                       std::to_string(good) + " inliers) at " + std::to_string(c.x()) + " " + std::to_string(c.y()) + " " +
                       std::to_string(c.z()) + (prior.centre ? ", " + std::to_string((c - *prior.centre).norm()) + " m from the prior" : ""));
      }
      dropOutliers(trial);
      f = std::move(trial);
      result.ok = true;
      result.keyframe = kf;
      result.near_prior = c < n_near;
      return result;
    }
  }
  return result;
}

}  // namespace orbis::tracking
