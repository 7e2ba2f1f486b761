/** \file Frame.h
 * A stereo or monocular frame: ORB features of the left (or only) image, their stereo matches
 * (right x coordinate and depth; none in a monocular frame), the map points they are associated
 * with, and the pose. Also the rectified pinhole camera it was taken with (a monocular camera is
 * a Camera with a zero baseline).
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <optional>
#include <vector>

#include "orbis/features/OrbExtractor.h"
#include "orbis/features/StereoMatcher.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/inertial/Imu.h"

namespace orbis::map {

/** A rectified pinhole camera; a monocular one has a zero baseline. */
struct Camera {
  double fx = 0, fy = 0, cx = 0, cy = 0, baseline_m = 0;
  int width = 0, height = 0;
  double bf() const { return fx * baseline_m; }
  bool monocular() const { return baseline_m <= 0; }
  bool inImage(double u, double v) const { return u >= 0 && v >= 0 && u < width && v < height; }
};

/** The GPS and IMU data that came with a frame (SensorSync in the pipeline). */
struct FrameSensors {
  std::optional<gnss::EnuFix> gps;        ///< the filtered GPS position at the frame time, when there is one
  std::vector<inertial::ImuSample> imu;   ///< IMU samples since the previous frame
};

struct Frame {
  long id = -1;
  double time_s = 0;
  features::OrbFeatures features;
  std::vector<double> u_right;   ///< right x of each keypoint, < 0 when unmatched
  std::vector<double> depth_m;   ///< stereo depth, < 0 when unmatched
  std::vector<bool> close;       ///< depth closer than the close threshold
  /** The disparity offset already in u_right and depth_m (px, added to every measured
   * disparity): [stereo] disparity_offset_px from the matcher, then the map's estimate
   * (shiftDisparities). */
  double disparity_offset_px = 0;
  std::vector<long> map_points;  ///< associated map point id per keypoint, -1 when none
  std::vector<bool> outlier;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();  ///< world to camera
  bool has_pose = false;
  features::BowVector bow;        ///< filled by computeBow() when a vocabulary is in use
  features::FeatureVector fv;     ///< features grouped by vocabulary node (BoW matching)
  // Keypoint grid for radius searches.
  static constexpr int kGridCols = 64, kGridRows = 48;
  std::vector<std::vector<int>> grid;
  double grid_cell_w = 1, grid_cell_h = 1;
  /** The rectified images (right empty when monocular): they reach the keyframe event when the
   * frame becomes a keyframe. cv::Mat headers: copies share the pixels. */
  cv::Mat left, right;
  FrameSensors sensors;

  size_t size() const { return features.keypoints.size(); }
  Eigen::Isometry3d T_wc() const { return T_cw.inverse(); }
  Eigen::Vector3d centre() const { return T_wc().translation(); }
  /** Keypoints within `radius` px of (u, v) with octave in [min_level, max_level] (-1: any). */
  std::vector<int> featuresInArea(double u, double v, double radius, int min_level = -1, int max_level = -1) const;
  /** Back-projected 3D point (camera frame) of a keypoint with stereo depth. */
  Eigen::Vector3d unprojectCamera(int i, const Camera& cam) const;
  void buildGrid(const Camera& cam);
  /** Bag-of-words vector and feature vector (once; a no-op when already computed). */
  void computeBow(const features::Vocabulary& voc);
};

/** Keypoints of a grid within `radius` px of (u, v) with octave in [min_level, max_level]. */
std::vector<int> featuresInGrid(const std::vector<std::vector<int>>& grid, double cell_w, double cell_h,
                                const std::vector<cv::KeyPoint>& keypoints, double u, double v, double radius,
                                int min_level, int max_level);

/** Adds `delta_px` to the disparity of every stereo match (u_right moves left by it) and
 * recomputes its depth from the old one (depth x disparity is the same bf); a match whose
 * disparity would not stay positive loses its right coordinate and depth. The close flags stay:
 * they classify the match as measured. */
void shiftDisparities(const std::vector<cv::KeyPoint>& keypoints, std::vector<double>& u_right, std::vector<double>& depth_m,
                      double delta_px);

/** Extracts left and right in parallel (deterministic: independent work) and matches them. */
Frame makeStereoFrame(long id, double time_s, const cv::Mat& left, const cv::Mat& right, const Camera& cam,
                      const features::OrbExtractor& orb, const features::StereoMatcher& stereo,
                      double* extract_ms = nullptr, double* stereo_ms = nullptr);

/** A monocular frame: features only (no right image; u_right and depth are -1). `cam` has a zero
 * baseline. */
Frame makeMonoFrame(long id, double time_s, const cv::Mat& image, const Camera& cam,
                    const features::OrbExtractor& orb, double* extract_ms = nullptr);

}  // namespace orbis::map
