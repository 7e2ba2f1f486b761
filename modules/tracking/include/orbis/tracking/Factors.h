/** \file Factors.h
 * Reprojection residuals for Ceres, shared by pose-only optimisation and local bundle adjustment.
 * Pose parameters: 6 values, angle-axis rotation then translation, of T_cw (world to camera).
 * Residuals are whitened by the keypoint's pyramid level: sqrt(1 / scale^2).
 *  - Stereo: (u, v, u_right) with u_right = u - bf / z.
 *  - Mono:   (u, v).
 */
#pragma once

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Core>

namespace orbis::tracking {

struct Intrinsics {
  double fx, fy, cx, cy, bf;
};

template <typename T>
inline void projectStereo(const T* pose, const T* point, const Intrinsics& K, T* uvr) {
  T pc[3];
  ceres::AngleAxisRotatePoint(pose, point, pc);
  pc[0] += pose[3];
  pc[1] += pose[4];
  pc[2] += pose[5];
  const T inv_z = T(1.0) / pc[2];
  uvr[0] = T(K.fx) * pc[0] * inv_z + T(K.cx);
  uvr[1] = T(K.fy) * pc[1] * inv_z + T(K.cy);
  uvr[2] = uvr[0] - T(K.bf) * inv_z;
}

/** Reprojection residuals (n = 3: u, v, u_right; n = 2: u, v) of point X seen from `pose`, with
 * analytic Jacobians (row-major n x 6 and n x 3; either may be null): d(R X)/dr = -R [X]x J_r(r)
 * with J_r the right Jacobian of SO(3) at the angle-axis r. The same values as the templated
 * factors below, several times cheaper than differentiating them with jets. */
void evaluateReprojection(const double* pose, const double* X, const Intrinsics& K, const double* obs, double w, double w_right,
                          int n, double* residuals, double* J_pose, double* J_point);

/** Analytic-Jacobian cost of a reprojection: N residuals (3 stereo, 2 mono), the point a variable
 * (bundle adjustment) or a constant (`FixedPoint`: pose-only optimisation). */
template <int N, bool FixedPoint>
class ReprojectionCost;
template <int N>
class ReprojectionCost<N, false> : public ceres::SizedCostFunction<N, 6, 3> {
 public:
  ReprojectionCost(const Eigen::Vector3d& obs, const Intrinsics& K, double w, double w_right) : obs_(obs), K_(K), w_(w), wr_(w_right) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    evaluateReprojection(params[0], params[1], K_, obs_.data(), w_, wr_, N, residuals, jacobians ? jacobians[0] : nullptr,
                         jacobians ? jacobians[1] : nullptr);
    return true;
  }

 private:
  Eigen::Vector3d obs_;
  Intrinsics K_;
  double w_, wr_;
};
template <int N>
class ReprojectionCost<N, true> : public ceres::SizedCostFunction<N, 6> {
 public:
  ReprojectionCost(const Eigen::Vector3d& obs, const Eigen::Vector3d& X, const Intrinsics& K, double w, double w_right)
      : obs_(obs), X_(X), K_(K), w_(w), wr_(w_right) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    evaluateReprojection(params[0], X_.data(), K_, obs_.data(), w_, wr_, N, residuals, jacobians ? jacobians[0] : nullptr, nullptr);
    return true;
  }

 private:
  Eigen::Vector3d obs_, X_;
  Intrinsics K_;
  double w_, wr_;
};

/** Stereo observation; pose and point both variables (bundle adjustment). `right_scale` scales
 * the whitening of the right-image residual alone: below 1 for far points, whose disparity of a
 * pixel or two says little about their depth. */
struct StereoFactor {
  StereoFactor(const Eigen::Vector3d& obs, const Intrinsics& K, double sqrt_info, double right_scale = 1.0)
      : obs_(obs), K_(K), w_(sqrt_info), wr_(sqrt_info * right_scale) {}
  template <typename T>
  bool operator()(const T* pose, const T* point, T* r) const {
    T p[3];
    projectStereo(pose, point, K_, p);
    r[0] = T(w_) * (p[0] - T(obs_[0]));
    r[1] = T(w_) * (p[1] - T(obs_[1]));
    r[2] = T(wr_) * (p[2] - T(obs_[2]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& obs, const Intrinsics& K, double sqrt_info, double right_scale = 1.0) {
    return new ReprojectionCost<3, false>(obs, K, sqrt_info, sqrt_info * right_scale);
  }
  /** The same with Jacobians from automatic differentiation (the reference the tests compare). */
  static ceres::CostFunction* createAutoDiff(const Eigen::Vector3d& obs, const Intrinsics& K, double sqrt_info, double right_scale = 1.0) {
    return new ceres::AutoDiffCostFunction<StereoFactor, 3, 6, 3>(new StereoFactor(obs, K, sqrt_info, right_scale));
  }
  Eigen::Vector3d obs_;
  Intrinsics K_;
  double w_, wr_;
};

/** Monocular observation; pose and point both variables. */
struct MonoFactor {
  MonoFactor(const Eigen::Vector2d& obs, const Intrinsics& K, double sqrt_info) : obs_(obs), K_(K), w_(sqrt_info) {}
  template <typename T>
  bool operator()(const T* pose, const T* point, T* r) const {
    T p[3];
    projectStereo(pose, point, K_, p);
    r[0] = T(w_) * (p[0] - T(obs_[0]));
    r[1] = T(w_) * (p[1] - T(obs_[1]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector2d& obs, const Intrinsics& K, double sqrt_info) {
    return new ReprojectionCost<2, false>(Eigen::Vector3d(obs.x(), obs.y(), 0), K, sqrt_info, 0);
  }
  static ceres::CostFunction* createAutoDiff(const Eigen::Vector2d& obs, const Intrinsics& K, double sqrt_info) {
    return new ceres::AutoDiffCostFunction<MonoFactor, 2, 6, 3>(new MonoFactor(obs, K, sqrt_info));
  }
  Eigen::Vector2d obs_;
  Intrinsics K_;
  double w_;
};

/** Pose-only version of a bundle-adjustment factor: the point is a fixed constant (tracking). */
template <class Factor>
struct FixedPointFactor {
  FixedPointFactor(const Factor& factor, const Eigen::Vector3d& point) : factor_(factor), X_(point) {}
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const T X[3] = {T(X_[0]), T(X_[1]), T(X_[2])};
    return factor_(pose, X, r);
  }
  Factor factor_;
  Eigen::Vector3d X_;
};

/** Pose-only stereo observation of a fixed point. */
struct StereoPoseFactor {
  static ceres::CostFunction* create(const Eigen::Vector3d& obs, const Eigen::Vector3d& X, const Intrinsics& K, double w,
                                     double right_scale = 1.0) {
    return new ReprojectionCost<3, true>(obs, X, K, w, w * right_scale);
  }
  static ceres::CostFunction* createAutoDiff(const Eigen::Vector3d& obs, const Eigen::Vector3d& X, const Intrinsics& K, double w,
                                             double right_scale = 1.0) {
    using F = FixedPointFactor<StereoFactor>;
    return new ceres::AutoDiffCostFunction<F, 3, 6>(new F(StereoFactor(obs, K, w, right_scale), X));
  }
};

/** Pose-only monocular observation of a fixed point. */
struct MonoPoseFactor {
  static ceres::CostFunction* create(const Eigen::Vector2d& obs, const Eigen::Vector3d& X, const Intrinsics& K, double w) {
    return new ReprojectionCost<2, true>(Eigen::Vector3d(obs.x(), obs.y(), 0), X, K, w, 0);
  }
  static ceres::CostFunction* createAutoDiff(const Eigen::Vector2d& obs, const Eigen::Vector3d& X, const Intrinsics& K, double w) {
    using F = FixedPointFactor<MonoFactor>;
    return new ceres::AutoDiffCostFunction<F, 2, 6>(new F(MonoFactor(obs, K, w), X));
  }
};

/** T_cw <-> 6-vector (angle-axis, translation). */
void poseToParams(const Eigen::Isometry3d& T_cw, double* params);
Eigen::Isometry3d paramsToPose(const double* params);

/** Position prior on a point of the camera frame (the GPS antenna at `lever`): the point's world
 * position R^T (lever - t) should be `target`; whitened by 1 / sigma. */
struct PositionPriorFactor {
  PositionPriorFactor(const Eigen::Vector3d& lever, const Eigen::Vector3d& target, double inv_sigma)
      : lever_(lever), target_(target), w_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const T minus_rotation[3] = {-pose[0], -pose[1], -pose[2]};
    const T d[3] = {T(lever_[0]) - pose[3], T(lever_[1]) - pose[4], T(lever_[2]) - pose[5]};
    T world[3];
    ceres::AngleAxisRotatePoint(minus_rotation, d, world);
    for (int i = 0; i < 3; ++i) r[i] = T(w_) * (world[i] - T(target_[i]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& lever, const Eigen::Vector3d& target, double inv_sigma) {
    return new ceres::AutoDiffCostFunction<PositionPriorFactor, 3, 6>(new PositionPriorFactor(lever, target, inv_sigma));
  }
  Eigen::Vector3d lever_, target_;
  double w_;
};

/** Gravity prior on a camera's attitude (the odometry's gravity term, as RTAB-Map's local bundle
 * adjustment takes it): the world's down direction seen from the camera, R_cw g_w, should be the
 * accelerometer's `down_camera`; the residual (3) is their difference over sigma (for small
 * errors its norm is the tilt error in radians over sigma; heading is free). */
struct GravityPoseFactor {
  GravityPoseFactor(const Eigen::Vector3d& down_world, const Eigen::Vector3d& down_camera, double inv_sigma_rad)
      : g_(down_world.normalized()), d_(down_camera.normalized()), w_(inv_sigma_rad) {}
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const T g[3] = {T(g_[0]), T(g_[1]), T(g_[2])};
    T c[3];
    ceres::AngleAxisRotatePoint(pose, g, c);
    for (int i = 0; i < 3; ++i) r[i] = T(w_) * (c[i] - T(d_[i]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& down_world, const Eigen::Vector3d& down_camera, double inv_sigma_rad) {
    return new ceres::AutoDiffCostFunction<GravityPoseFactor, 3, 6>(new GravityPoseFactor(down_world, down_camera, inv_sigma_rad));
  }
  Eigen::Vector3d g_, d_;
  double w_;
};

}  // namespace orbis::tracking
