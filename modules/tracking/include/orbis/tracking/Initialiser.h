/** \file Initialiser.h
 * How a map starts. Stereo: one keyframe from a frame with enough stereo points. Monocular (as
 * ORB-SLAM's Initializer, with GPS-SLAM's scale): two views matched, homography or fundamental
 * matrix by model selection (TwoView.h), triangulation, a two-view bundle adjustment, then the
 * scale from the GPS baseline between the views when it stands out of the fix noise (waiting up
 * to init_max_frames for one), else the median depth set to 1.
 */
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "orbis/features/OrbExtractor.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/tracking/TrackingParams.h"
#include "orbis/tracking/TwoView.h"
#include "orbis/tracking/Types.h"

namespace orbis::tracking {

/** How a map was started (one per map; monocular maps report the two-view model). */
struct Initialisation {
  int map_index = 0;
  long frame1 = -1, frame2 = -1;
  double time_s = 0;
  std::string model = "stereo";  ///< stereo | homography | fundamental
  int points = 0;
  double parallax_deg = 0, ratio_h = 0;
  std::string scale_from = "stereo";  ///< stereo | gps | median_depth
  double gps_baseline_m = 0;
};

struct InitialisationResult {
  bool ok = false;
  long first_keyframe = -1, last_keyframe = -1;  ///< the same keyframe for stereo
  std::vector<long> created_points;              ///< monocular: the two-view points (for point culling)
  Initialisation record;
};

/** The two-view reconstruction settings of monocular initialisation (also the tracker's two-view
 * fallback): parallax, triangulated points, RANSAC seed, nadir-plane preference. */
TwoViewOptions twoViewOptions(const TrackingParams& p);

class Initialiser {
 public:
  /** `vocabulary` may be null; it must outlive the initialiser. */
  Initialiser(const TrackingParams& params, const Camera& camera, const features::OrbExtractor& orb,
              const features::Vocabulary* vocabulary);
  /** Tries to start `map` (empty) with this frame; on success `f` has its pose and map points.
   * A monocular start keeps the first view between calls. */
  InitialisationResult initialise(Frame& f, Map& map, const FramePrior& prior);
  /** Forgets the first view (a new map). */
  void reset() { init_ref_.reset(); }
  /** Why the last monocular attempt failed ("" when none failed). */
  const std::string& lastFailure() const { return init_failure_; }

 private:
  InitialisationResult initialiseMonocular(Frame& f, Map& map, const FramePrior& prior);
  TrackingParams params_;
  Camera cam_;
  const features::OrbExtractor& orb_;
  const features::Vocabulary* voc_;
  std::vector<double> inv_sigma2_;
  std::optional<Frame> init_ref_;  ///< monocular: the first view of the two-view initialisation
  FramePrior init_ref_prior_;
  std::string init_failure_;
};

}  // namespace orbis::tracking
