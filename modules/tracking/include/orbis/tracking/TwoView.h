/** \file TwoView.h
 * Monocular map initialisation from two views, as ORB-SLAM's Initializer: keypoint matches
 * between a reference frame and the current one (window search, ratio test, mutual best and a
 * rotation-consistency histogram), then a homography and a fundamental matrix estimated in
 * parallel by RANSAC on the same minimal sets (normalised 8-point DLT), each scored by its
 * symmetric transfer error. The homography is chosen when R_H = S_H / (S_H + S_F) > 0.40
 * (planar or low-parallax scenes, e.g. a nadir UAV over flat ground), the fundamental matrix
 * otherwise. The chosen model is decomposed into its motion hypotheses (four for E = K^T F K,
 * up to four for H); each is checked by triangulating the inliers (cheirality, reprojection,
 * parallax) and the best is accepted only when it clearly beats the second, triangulates most
 * inliers and has enough parallax. Deterministic: the RANSAC sets come from a seed.
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <string>
#include <utility>
#include <vector>

#include "orbis/tracking/Types.h"

namespace orbis::tracking {

struct TwoViewOptions {
  double sigma_px = 1.0;            ///< keypoint noise at level 0
  int ransac_iterations = 200;
  double min_parallax_deg = 1.0;
  int min_triangulated = 50;
  double homography_ratio = 0.40;   ///< R_H above this: homography
  uint64_t seed = 42;
  /** A planar scene gives two valid homography decompositions (ORB-SLAM refuses and waits).
   * With this set, the one whose plane faces the first camera most (normal nearest its optical
   * axis, by a margin of 0.1 in cosine) is taken: right for nadir cameras over flat ground. */
  bool prefer_fronto_parallel_plane = false;
  /** The model R_H chose failed (too few points triangulate, an ambiguous or too-small motion):
   * reconstruct from the other one too (same RANSAC). ORB-SLAM's initialiser waits for another
   * frame instead; tracking photo to photo has none to wait for, and a scene of ground with trees
   * and buildings sits between the two models. */
  bool other_model_on_failure = false;
  /** Both models failed: find the matches of the dominant plane by a homography from four-point
   * samples (OpenCV's RANSAC: 2000 iterations, 4 px, a fixed seed) and reconstruct from those.
   * Photos that share a third of their ground have mostly wrong matches, and eight-point samples
   * (ORB-SLAM's, for both models) then almost never draw only right ones; four-point ones do. */
  bool planar_subset_on_failure = false;
};

struct TwoViewResult {
  bool ok = false;
  std::string model;      ///< "homography" or "fundamental"
  std::string reason;     ///< why it failed, for the log (both models' reasons when both were tried)
  bool other_model = false;  ///< reconstructed by the model R_H did not choose (other_model_on_failure)
  int planar_subset = 0;     ///< reconstructed from this many matches of the dominant plane (planar_subset_on_failure); 0: from all
  double score_h = 0, score_f = 0, ratio_h = 0;
  int inliers = 0;        ///< of the chosen model
  int triangulated = 0;   ///< good points of the accepted motion
  double parallax_deg = 0;
  bool disambiguated = false;  ///< a planar ambiguity resolved by prefer_fronto_parallel_plane
  Eigen::Isometry3d T_21 = Eigen::Isometry3d::Identity();  ///< camera 1 to camera 2 (|t| = 1)
  std::vector<Eigen::Vector3d> points;  ///< per match, in camera 1 (valid where `good`)
  std::vector<bool> good;               ///< per match; false outside a planar subset
};

/** Matches for initialisation between two frames: for each keypoint of `f1` (octave 0 and 1),
 * keypoints of `f2` at a similar level within `radius_px` (0 = anywhere); Hamming <= 50, best /
 * second < `ratio`, mutual best, rotation histogram (three main bins). Pairs (index f1, index f2). */
std::vector<std::pair<int, int>> matchForInitialisation(const Frame& f1, const Frame& f2, double radius_px,
                                                        double ratio = 0.9);

/** The pixel positions of matched keypoint pairs (index in `k1`, index in `k2`), in pair order. */
void pairPixels(const std::vector<cv::KeyPoint>& k1, const std::vector<cv::KeyPoint>& k2, const std::vector<std::pair<int, int>>& pairs,
                std::vector<cv::Point2f>& p1, std::vector<cv::Point2f>& p2);

/** Reconstructs the relative motion and the points from pixel correspondences (undistorted,
 * pinhole `cam`). */
TwoViewResult reconstructTwoView(const std::vector<cv::Point2f>& p1, const std::vector<cv::Point2f>& p2,
                                 const Camera& cam, const TwoViewOptions& options);

/** The two-view homography / fundamental estimates alone (tests, diagnostics). */
Eigen::Matrix3d homographyDlt(const std::vector<Eigen::Vector2d>& p1, const std::vector<Eigen::Vector2d>& p2);
Eigen::Matrix3d fundamentalEightPoint(const std::vector<Eigen::Vector2d>& p1, const std::vector<Eigen::Vector2d>& p2);

}  // namespace orbis::tracking
