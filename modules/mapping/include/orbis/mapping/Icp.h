/** \file Icp.h
 * Point-to-plane ICP between two LiDAR clouds (RTAB-Map's ICP refinement of proximity links, the
 * registration of LiDAR SLAM loop closures): every source point is paired with its nearest
 * target point within a correspondence distance that shrinks over the iterations, and the error
 * along the target's surface normal (PCA of its neighbours) is minimised by Gauss-Newton with a
 * Huber kernel. The result carries the 6x6 Hessian of the final pairs, from which the caller
 * judges whether the geometry constrains every direction (a straight street of flat facades
 * leaves the motion along it free).
 */
#pragma once

#include <Eigen/Geometry>

#include <vector>

namespace orbis::mapping {

struct IcpParams {
  int max_iterations = 40;
  double max_correspondence_start_m = 2.0;  ///< pairing distance of the first iteration...
  double max_correspondence_end_m = 0.3;    ///< ...shrinking geometrically to this one (and kept)
  double normal_radius_m = 1.0;             ///< target normals: PCA over the (up to 20) nearest target points this near
  int normal_min_neighbours = 5;
  double max_planarity = 0.15;              ///< a target point is used when its smallest PCA eigenvalue is at most this share of their sum
  double huber_m = 0.1;                     ///< Huber kernel on the point-to-plane distance
  size_t max_source_points = 4000;          ///< a larger source is thinned by an even stride (the pairs, inliers and Hessian are the thinned set's)
  double converged_step_m = 1e-4;           ///< stop once a step moves less than this (and rotates less than 1e-5 rad)
};

struct IcpResult {
  bool valid = false;            ///< enough pairs to solve (>= 6 and the normal equations non-singular)
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  int iterations = 0;
  size_t pairs = 0;              ///< pairs within max_correspondence_end_m at the result
  double inlier_fraction = 0;    ///< pairs / source points
  double rmse_m = 0;             ///< point-to-plane RMS over the pairs
  /** Sum of J^T J over the final pairs, unweighted; parameters (rotation x y z, translation x y
   * z), rotation applied on the left in the target frame. */
  Eigen::Matrix<double, 6, 6> hessian = Eigen::Matrix<double, 6, 6>::Zero();
  /** The smallest eigenvalue of the translation block of `hessian` over its largest (0: a
   * direction free, 1: all equally constrained). */
  double translation_conditioning = 0;
  double rotation_conditioning = 0;
};

/** Registers `source` onto `target` from `initial` (x_target = T * x_source); non-finite points
 * of either are ignored. Deterministic. */
IcpResult icpPointToPlane(const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
                          const Eigen::Isometry3d& initial, const IcpParams& params = {});

}  // namespace orbis::mapping
