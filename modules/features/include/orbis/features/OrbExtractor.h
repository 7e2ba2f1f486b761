/** \file OrbExtractor.h
 * ORB features as ORB-SLAM uses them (Mur-Artal et al., 2015/2017), written here on OpenCV:
 * a scale pyramid with features per level as a geometric series, FAST in grid cells with an
 * initial and a fallback threshold, an octree (quadtree) distribution that spreads keypoints
 * over the image keeping the strongest per node, intensity-centroid orientation and rotated
 * BRIEF descriptors. The BRIEF sampling pattern is Orbis' own (a seeded isotropic Gaussian, as in
 * the BRIEF paper's pattern G II), so descriptors are not interchangeable with ORB-SLAM's; the
 * shipped vocabulary is trained on them.
 */
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "orbis/core/Params.h"

namespace orbis::features {

struct OrbParams : core::ParamsBase<OrbParams> {
  int features = 2000;       ///< per image (ORB-SLAM2 KITTI: 2000, EuRoC: 1200)
  double scale_factor = 1.2;
  int levels = 8;
  int fast_threshold = 20;   ///< initial FAST threshold
  int fast_min_threshold = 7;  ///< fallback in cells where the initial finds nothing
  int cell_px = 30;          ///< FAST grid cell size
  std::string section() const override { return "orb"; }
  std::string description() const override { return "ORB extractor (ORB-SLAM2 defaults)"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
};

/** Keypoints in level-0 pixel coordinates (`octave` = pyramid level, `angle` in degrees,
 * `size` = patch diameter at that level) and their 256-bit descriptors (CV_8U, 32 columns). */
struct OrbFeatures {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  std::vector<cv::Mat> pyramid;  ///< the image pyramid they were found on (shared, not copied)
};

/** Rounds half away from zero, exactly as std::lround (for |x| < 2^52), without the library
 * call: the rotated BRIEF pattern rounds 512 coordinates per keypoint. */
inline long roundHalfAway(double x) {
  long t = static_cast<long>(x);  // truncation; x - t is then exact for |x| < 2^52
  const double rest = x - static_cast<double>(t);
  if (rest >= 0.5) ++t;
  else if (rest <= -0.5) --t;
  return t;
}

class OrbExtractor {
 public:
  explicit OrbExtractor(const OrbParams& params);
  /** `image` must be 8-bit single channel. Deterministic for a given image and parameters. */
  OrbFeatures extract(const cv::Mat& image) const;

  int levels() const { return params_.levels; }
  double scaleFactor() const { return params_.scale_factor; }
  const std::vector<double>& scales() const { return scale_; }           ///< scale of each level
  const std::vector<double>& sigma2() const { return sigma2_; }          ///< scale^2 per level
  const std::vector<int>& featuresPerLevel() const { return per_level_; }
  /** The image pyramid of the last extract() is not kept; this builds one (for stereo SAD). */
  std::vector<cv::Mat> pyramid(const cv::Mat& image) const;

  static constexpr int kPatchSize = 31;
  static constexpr int kHalfPatch = 15;
  static constexpr int kEdge = 19;

 private:
  std::vector<cv::KeyPoint> distribute(std::vector<cv::KeyPoint>& candidates, int x0, int y0, int x1, int y1,
                                       int wanted) const;
  OrbParams params_;
  std::vector<double> scale_, sigma2_;
  std::vector<int> per_level_;
  std::vector<int> umax_;  ///< half-width of the circular patch per row
  static constexpr size_t kPatternPoints = 512;
  /** The BRIEF pattern's distinct points (as doubles for the rotation loop): of its 512 points
   * (256 pairs, points 2i and 2i+1) many repeat, and each is rotated once. */
  std::vector<double> pattern_x_, pattern_y_;
  /** Pattern point i is distinct point pattern_point_[i]. */
  std::vector<uint16_t> pattern_point_;
  /** The distinct points rotated by (cos, sin) and rounded as std::lround, as offsets in an image
   * of row stride `step` (pattern_x_.size() of them). */
  void rotatePattern(double ca, double sa, int step, int* offset) const;
};

/** Hamming distance between two 32-byte descriptors. */
int descriptorDistance(const cv::Mat& a, const cv::Mat& b);
/** The same on the descriptors' bytes (descriptors.ptr<uint8_t>(row)): no matrix header is made
 * per pair, which matters in the matchers' inner loops. */
int descriptorDistance(const uint8_t* a, const uint8_t* b);

}  // namespace orbis::features
