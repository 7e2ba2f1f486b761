/** \file Sim3.h
 * One similarity type for the whole project: x' = s R x + t. It moves points, camera poses
 * (T_wc and T_cw) and map frames; the back-end's loop corrections, GPS-SLAM's move of a monocular
 * map into ENU and trajectory alignment in eval all go through it, so the arithmetic (and with it
 * the bits of every result) is written once.
 */
#pragma once

#include <Eigen/Geometry>

#include <ostream>
#include <vector>

namespace orbis::core {

struct Sim3 {
  double scale = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Sim3() = default;
  Sim3(double s, const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) : scale(s), R(rotation), t(translation) {}
  static Sim3 identity() { return {}; }
  /** A rigid transform as a similarity of scale 1. */
  static Sim3 fromIsometry(const Eigen::Isometry3d& T) { return {1.0, T.linear(), T.translation()}; }
  /** The rigid part (the scale dropped). */
  Eigen::Isometry3d isometry() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R;
    T.translation() = t;
    return T;
  }

  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return scale * (R * p) + t; }
  /** A direction or displacement: rotated and scaled, not translated. */
  Eigen::Vector3d applyVector(const Eigen::Vector3d& d) const { return scale * (R * d); }
  /** The inverse map applied to a point: R^T (p - t) / s. */
  Eigen::Vector3d applyInverse(const Eigen::Vector3d& p) const { return R.transpose() * (p - t) / scale; }
  /** A camera pose (camera -> world) in the moved world: [R R_wc | s R C + t]. */
  Eigen::Isometry3d applyToPose(const Eigen::Isometry3d& T_wc) const {
    Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
    out.linear() = R * T_wc.linear();
    out.translation() = apply(T_wc.translation());
    return out;
  }
  /** The same for a world -> camera pose. */
  Eigen::Isometry3d applyToCameraPose(const Eigen::Isometry3d& T_cw) const { return applyToPose(T_cw.inverse()).inverse(); }

  Sim3 inverse() const { return {1.0 / scale, R.transpose(), -(R.transpose() * t) / scale}; }
  /** (a * b)(x) = a(b(x)). */
  Sim3 operator*(const Sim3& b) const { return {scale * b.scale, R * b.R, scale * (R * b.t) + t}; }
  bool isApprox(const Sim3& o, double tolerance = 1e-9) const {
    return std::abs(scale - o.scale) <= tolerance && R.isApprox(o.R, tolerance) && (t - o.t).norm() <= tolerance * (1 + t.norm());
  }
  bool isIdentity(double tolerance = 1e-12) const { return isApprox(Sim3(), tolerance); }
};

std::ostream& operator<<(std::ostream& os, const Sim3& s);

/** The least-squares similarity dst ~ s R src + t of paired points (Umeyama 1991; Eigen's
 * implementation), rigid (s = 1) unless `with_scale`. The one Umeyama of the project: eval's
 * trajectory alignment and gnss's SLAM-to-ENU alignment both call it. Throws core::Error with
 * fewer than 2 pairs or mismatched sizes; 3 non-collinear pairs make the rotation unique. */
Sim3 umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale);
Sim3 umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst, bool with_scale);

/** 95% chi-square quantiles of a reprojection error: 2 degrees of freedom (a monocular
 * observation) and 3 (a stereo one, with the right image's x). ORB-SLAM's thresholds. */
constexpr double kChi2Mono95 = 5.991;
constexpr double kChi2Stereo95 = 7.815;
/** 1 degree of freedom: a point's distance to its epipolar line (two-view initialisation). */
constexpr double kChi2Epipolar95 = 3.841;
/** The same two quantiles as ORB-SLAM2's triangulation and fusion checks write them (rounded to
 * 5.99 and 7.8), used there. Replacing them by the exact ones changes trajectories: on the 1 km
 * simulated car KITTI t_rel went 0.177% -> 0.190%, on the hard car with the GPS outage ATE
 * 0.27 m -> 0.69 m, KITTI snippet unchanged (bench/identity.sh + orbis eval); one sample each, so
 * noise rather than a trend, but no reason to change either. */
constexpr double kChi2MonoRounded = 5.99;
constexpr double kChi2StereoRounded = 7.8;

}  // namespace orbis::core
