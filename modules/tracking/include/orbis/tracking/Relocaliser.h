/** \file Relocaliser.h
 * Relocalisation of a lost frame (ORB-SLAM's Relocalization, with GPS-SLAM's candidates): the
 * keyframes within the prior's radius first (best bag-of-words score first), then the keyframe
 * database's candidates (or, without a vocabulary, the reference keyframe, its covisible ones and
 * the newest); for each, bag-of-words matches, PnP RANSAC, pose optimisation with a projection
 * search when too few inliers survive; a pose outside the prior's radius is refused and counted,
 * however many inliers it has.
 */
#pragma once

#include <vector>

#include "orbis/features/OrbExtractor.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/tracking/TrackingParams.h"
#include "orbis/tracking/Types.h"

namespace orbis::tracking {

struct Relocalisation {
  bool ok = false;
  long keyframe = -1;       ///< the candidate it relocalised on
  bool near_prior = false;  ///< that candidate came from the prior's radius
};

class Relocaliser {
 public:
  /** `vocabulary` may be null (brute-force candidates); it must outlive the relocaliser. */
  Relocaliser(const TrackingParams& params, const Camera& camera, const features::OrbExtractor& orb,
              const features::Vocabulary* vocabulary);
  /** On success `f` holds the pose and its matches (outliers dropped). */
  Relocalisation relocalise(Frame& f, Map& map, const FramePrior& prior, long reference_keyframe);
  /** Relocalisations refused because the pose was outside the prior's radius. */
  int refusedByPrior() const { return refused_; }

 private:
  TrackingParams params_;
  Camera cam_;
  const features::OrbExtractor& orb_;
  const features::Vocabulary* voc_;
  std::vector<double> inv_sigma2_;
  int refused_ = 0;
};

}  // namespace orbis::tracking
