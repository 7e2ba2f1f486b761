/** \file Factors.h
 * Residuals of the pose graph, templated for Ceres automatic differentiation.
 *
 * A vertex is a keyframe's camera-to-world similarity S_wc = (s, R, t): x_world = s R x_cam + t,
 * stored as three parameter blocks: the rotation as an Eigen quaternion (x, y, z, w; on
 * ceres::EigenQuaternionManifold), the translation (the camera centre) and the log of the scale
 * (held constant for SE(3) graphs: stereo maps, or any map anchored by GPS).
 * The SLAM-to-ENU alignment of a map (GPS priors) is a similarity of the same three blocks.
 */
#pragma once

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace orbis::backend {

/** Relative pose between vertices i and j: the measured S_ij = S_wi^-1 S_wj (pose of j in i's
 * frame). Residual (7): rotation error 2 vec(q_meas^-1 q_est), translation error, log-scale
 * error, each whitened by its standard deviation. */
struct RelativePoseFactor {
  RelativePoseFactor(const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double log_scale, double sigma_rot_rad,
                     double sigma_trans, double sigma_log_scale)
      : q_inv_(q.conjugate()), t_(t), ls_(log_scale), w_rot_(1 / sigma_rot_rad), w_t_(1 / sigma_trans), w_s_(1 / sigma_log_scale) {}

  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* lsi, const T* qj, const T* tj, const T* lsj, T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi), Qj(qj);
    const Eigen::Map<const V> Ti(ti), Tj(tj);
    const Q q_est = Qi.conjugate() * Qj;
    const V t_est = (Qi.conjugate() * (Tj - Ti)) * ceres::exp(-lsi[0]);
    Q dq = q_inv_.cast<T>() * q_est;
    if (dq.w() < T(0)) dq.coeffs() = -dq.coeffs();
    for (int k = 0; k < 3; ++k) {
      r[k] = T(2.0 * w_rot_) * dq.vec()[k];
      r[3 + k] = T(w_t_) * (t_est[k] - T(t_[k]));
    }
    r[6] = T(w_s_) * (lsj[0] - lsi[0] - T(ls_));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double log_scale, double sigma_rot_rad,
                                     double sigma_trans, double sigma_log_scale) {
    return new ceres::AutoDiffCostFunction<RelativePoseFactor, 7, 4, 3, 1, 4, 3, 1>(
        new RelativePoseFactor(q, t, log_scale, sigma_rot_rad, sigma_trans, sigma_log_scale));
  }
  Eigen::Quaterniond q_inv_;
  Eigen::Vector3d t_;
  double ls_, w_rot_, w_t_, w_s_;
};

/** The same relative pose for SE(3) graphs (no scale blocks: fewer parameters, faster). Residual (6). */
struct RelativeSe3Factor {
  RelativeSe3Factor(const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double sigma_rot_rad, double sigma_trans)
      : q_inv_(q.conjugate()), t_(t), w_rot_(1 / sigma_rot_rad), w_t_(1 / sigma_trans) {}
  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* qj, const T* tj, T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi), Qj(qj);
    const Eigen::Map<const V> Ti(ti), Tj(tj);
    Q dq = q_inv_.cast<T>() * (Qi.conjugate() * Qj);
    if (dq.w() < T(0)) dq.coeffs() = -dq.coeffs();
    const V t_est = Qi.conjugate() * (Tj - Ti);
    for (int k = 0; k < 3; ++k) {
      r[k] = T(2.0 * w_rot_) * dq.vec()[k];
      r[3 + k] = T(w_t_) * (t_est[k] - T(t_[k]));
    }
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double sigma_rot_rad, double sigma_trans) {
    return new ceres::AutoDiffCostFunction<RelativeSe3Factor, 6, 4, 3, 4, 3>(new RelativeSe3Factor(q, t, sigma_rot_rad, sigma_trans));
  }
  Eigen::Quaterniond q_inv_;
  Eigen::Vector3d t_;
  double w_rot_, w_t_;
};

/** GPS position prior in ENU: the antenna, at `lever` (metres, camera frame) from the camera
 * centre, is measured at `enu`. The camera centre goes through the map's alignment
 * A = (s_a, R_a, t_a) (world -> ENU); the lever is metric, so only rotated:
 *   enu_pred = s_a R_a t_i + t_a + R_a R_i lever.
 * Residual (3): (enu_pred - enu) / sigma per axis (horizontal, horizontal, vertical). */
struct PositionPriorFactor {
  PositionPriorFactor(const Eigen::Vector3d& enu, const Eigen::Vector3d& lever, const Eigen::Vector3d& sigma)
      : enu_(enu), lever_(lever), w_(sigma.cwiseInverse()) {}
  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* qa, const T* ta, const T* lsa, T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi), Qa(qa);
    const Eigen::Map<const V> Ti(ti), Ta(ta);
    const V pred = Qa * (Ti * ceres::exp(lsa[0]) + Qi * lever_.cast<T>()) + Ta;
    for (int k = 0; k < 3; ++k) r[k] = T(w_[k]) * (pred[k] - T(enu_[k]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& enu, const Eigen::Vector3d& lever, const Eigen::Vector3d& sigma) {
    return new ceres::AutoDiffCostFunction<PositionPriorFactor, 3, 4, 3, 4, 3, 1>(new PositionPriorFactor(enu, lever, sigma));
  }
  Eigen::Vector3d enu_, lever_, w_;
};

/** A position prior directly in the world frame (a source that already knows the map frame):
 * the point `lever` of the camera frame (world units) should be at `position`. Residual (3). */
struct WorldPositionFactor {
  WorldPositionFactor(const Eigen::Vector3d& position, const Eigen::Vector3d& lever, double sigma)
      : p_(position), lever_(lever), w_(1 / sigma) {}
  template <typename T>
  bool operator()(const T* qi, const T* ti, const T* lsi, T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi);
    const Eigen::Map<const V> Ti(ti);
    const V pred = Qi * lever_.cast<T>() * ceres::exp(lsi[0]) + Ti;
    for (int k = 0; k < 3; ++k) r[k] = T(w_) * (pred[k] - T(p_[k]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& position, const Eigen::Vector3d& lever, double sigma) {
    return new ceres::AutoDiffCostFunction<WorldPositionFactor, 3, 4, 3, 1>(new WorldPositionFactor(position, lever, sigma));
  }
  Eigen::Vector3d p_, lever_;
  double w_;
};

/** IMU gravity on roll and pitch (RTAB-Map's gravity links): the unit gravity direction measured
 * in the camera frame, `down_camera`, against the world's gravity direction g_w (a unit vector
 * block on ceres::SphereManifold<3>, shared by every keyframe of a map) seen from the camera:
 * residual (3) = (R_i^T g_w - down_camera) / sigma; for small errors its norm is the tilt error
 * in radians (yaw is not observed). */
struct GravityFactor {
  GravityFactor(const Eigen::Vector3d& down_camera, double sigma_rad) : d_(down_camera.normalized()), w_(1 / sigma_rad) {}
  template <typename T>
  bool operator()(const T* qi, const T* gw, T* r) const {
    using Q = Eigen::Quaternion<T>;
    using V = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Q> Qi(qi);
    const Eigen::Map<const V> G(gw);
    const V g_cam = Qi.conjugate() * G;
    for (int k = 0; k < 3; ++k) r[k] = T(w_) * (g_cam[k] - T(d_[k]));
    return true;
  }
  static ceres::CostFunction* create(const Eigen::Vector3d& down_camera, double sigma_rad) {
    return new ceres::AutoDiffCostFunction<GravityFactor, 3, 4, 3>(new GravityFactor(down_camera, sigma_rad));
  }
  Eigen::Vector3d d_;
  double w_;
};

}  // namespace orbis::backend
