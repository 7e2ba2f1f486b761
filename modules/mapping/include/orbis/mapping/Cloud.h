/** \file Cloud.h
 * Dense point clouds for the maps: stereo disparity (OpenCV SGBM or block matching) to 3D points
 * in the camera frame, and the filters RTAB-Map applies to them: voxel-grid downsampling,
 * statistical outlier removal (mean distance to the k nearest neighbours against the cloud's
 * mean and standard deviation, as PCL's StatisticalOutlierRemoval) and ground segmentation by the
 * angle between the local surface normal and "up". All deterministic.
 */
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/map/Frame.h"

namespace orbis::mapping {

struct CloudParams : core::ParamsBase<CloudParams> {
  std::string matcher = "sgbm";  ///< sgbm | sgbm3 | bm (OpenCV StereoSGBM, its 3-way mode, StereoBM)
  int block_size = 5;            ///< matching window (odd)
  double min_depth_m = 1.0;      ///< nearer points are dropped; sets the disparity search range
  double max_depth_m = 20.0;     ///< farther points are dropped (depth noise grows with z^2)
  int decimation = 2;            ///< images downscaled by this before matching (RTAB-Map's depth decimation)
  int pixel_step = 2;            ///< take every n-th pixel of the disparity image in u and v
  bool colour = true;            ///< colour points from the left image (grey when it is grey)
  double voxel_m = 0.05;         ///< voxel-grid leaf of each keyframe's cloud and of the assembled map; 0: none
  int outlier_k = 50;            ///< statistical outlier removal: neighbours (PCL's tutorial default); 0: off
  double outlier_std = 1.0;      ///< ... a point whose mean neighbour distance exceeds mean + this x std is removed
  double ground_max_angle_deg = 30;   ///< ground: surface normal within this angle of up
  double ground_max_height_m = 0.3;   ///< ... and at most this high above the map's ground plane (z = 0)
  int normal_k = 12;                  ///< neighbours for the surface normal
  double neighbour_radius_m = 0.25;   ///< neighbour search radius (outlier removal, normals)
  std::string section() const override { return "cloud"; }
  std::string description() const override { return "dense stereo clouds per keyframe: disparity, depth range, voxel and outlier filters, ground segmentation"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
};

struct PointCloud {
  std::vector<Eigen::Vector3f> xyz;
  std::vector<std::array<uint8_t, 3>> rgb;  ///< empty, or one per point
  size_t size() const { return xyz.size(); }
  bool empty() const { return xyz.empty(); }
  bool coloured() const { return !rgb.empty(); }
  void append(const PointCloud& other);
};

/** Points of a rectified stereo pair in the left camera's frame (z forward), between the depth
 * limits, every `pixel_step` pixels; coloured from `left` when asked. The right image may be grey
 * when the left is colour. Throws core::InputError on a pair of different sizes. */
PointCloud stereoCloud(const cv::Mat& left, const cv::Mat& right, const map::Camera& camera, const CloudParams& p);
/** The same with `disparity_offset_px` (full-resolution pixels) added to every disparity: the
 * stereo offset of the keyframe's map (map::Map::disparityOffset). */
PointCloud stereoCloud(const cv::Mat& left, const cv::Mat& right, const map::Camera& camera, const CloudParams& p,
                       double disparity_offset_px);

/** The centroid (and mean colour) of the points in each cubic voxel of side `leaf_m`, in the order
 * of the voxels' first points. leaf_m <= 0 returns the cloud unchanged. */
PointCloud voxelDownsample(const PointCloud& cloud, double leaf_m);

/** The k nearest neighbours of every point within `radius_m` (excluding itself), nearest first,
 * ties by index; a point may get fewer than k. Deterministic. */
std::vector<std::vector<int>> nearestNeighbours(const PointCloud& cloud, int k, double radius_m);

/** Statistical outlier removal: keeps the points whose mean distance to their k nearest
 * neighbours is at most mean + std_mul x std over the cloud. Neighbours are searched within
 * `radius_m`; missing ones count as at that distance, and a point without any is removed. */
PointCloud removeStatisticalOutliers(const PointCloud& cloud, int k, double std_mul, double radius_m);

struct FilteredCloud {
  PointCloud cloud;
  std::vector<Eigen::Vector3f> normals;  ///< one per point of `cloud`
};

/** removeStatisticalOutliers, then estimateNormals over each kept point's `normal_k` nearest kept
 * neighbours: the same result as the two calls, with one neighbour search where normal_k <=
 * outlier_k (the kept points' lists are taken from the outlier search's). */
FilteredCloud filterWithNormals(const PointCloud& cloud, int outlier_k, double std_mul, int normal_k, double radius_m,
                                const Eigen::Vector3f& viewpoint);

/** Unit surface normals (PCA of each point and its neighbours), oriented towards `viewpoint`;
 * zero for a point with fewer than 3 neighbours. */
std::vector<Eigen::Vector3f> estimateNormals(const PointCloud& cloud, const std::vector<std::vector<int>>& neighbours,
                                             const Eigen::Vector3f& viewpoint);

/** Ground labels for a cloud in a gravity-aligned frame (z up): normal within `max_angle_deg` of
 * +z (either sign) and z <= max_height_m. */
std::vector<bool> segmentGround(const PointCloud& cloud, const std::vector<Eigen::Vector3f>& normals, double max_angle_deg,
                                double max_height_m);

}  // namespace orbis::mapping
