#include "ImuAssist.h"

namespace orbis::pipeline {

ImuAssist::ImuAssist(const inertial::ImuParams& params, const Rectification& rect, bool has_imu)
    : params_(params), active_(params.enabled && has_imu), metric_(!rect.camera.monocular()) {
  // X_rect = R_rect_left X_left, X_left = R_left_vehicle X_vehicle.
  R_cam_vehicle_ = rect.R_rect_left * rect.T_vehicle_left.linear().transpose();
}

void ImuAssist::addImu(const inertial::ImuSample& s) {
  if (active_) gyro_.add(s);
}

void ImuAssist::fillPrior(double time_s, tracking::FramePrior& prior) {
  if (!active_ || !params_.gyro_motion_model || last_frame_s_ < 0) return;
  const auto R_v = gyro_.rotation(last_frame_s_, time_s);
  if (!R_v) return;
  prior.R_since = R_cam_vehicle_ * *R_v * R_cam_vehicle_.transpose();
  prior.rotation_since_s = last_frame_s_;
  ++frames_with_rotation_;
}

void ImuAssist::frameDone(double time_s) {
  last_frame_s_ = time_s;
  gyro_.forgetBefore(time_s - 1.0);
}

void ImuAssist::onEvent(const map::Event& e, map::ConstraintSink& sink) {
  if (!active_ || e.kind != map::EventKind::KeyFrameInserted || e.keyframes.empty()) return;
  ++frames_;
  const auto& kf = e.keyframes.front();
  if (inertial::sampleAt(e.sensors.imu, kf.time_s, params_.sync_mode, params_.sync_tolerance_s)) ++frames_synchronised_;
  if (!params_.gravity_priors) return;
  Recent r;
  r.id = kf.id;
  r.time_s = kf.time_s;
  r.T_cw = kf.T_cw;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (const auto& m : e.sensors.imu)
    if (m.has_accel && m.accel_m_s2.allFinite()) sum += m.R_vehicle_imu * m.accel_m_s2, ++n;
  if (n > 0) r.mean_force_vehicle = sum / n;
  auto& q = recent_[e.map];
  q.push_back(r);
  if (q.size() > 3) q.pop_front();
  if (q.size() < 3) return;
  // The prior is for the middle keyframe, with its neighbours' centres for the acceleration.
  const Recent &k0 = q[0], &k1 = q[1], &k2 = q[2];
  if (!k1.mean_force_vehicle) {
    ++keyframes_without_imu_;
    return;
  }
  const Eigen::Vector3d f_cam = R_cam_vehicle_ * *k1.mean_force_vehicle;
  Eigen::Vector3d a_cam = Eigen::Vector3d::Zero();
  if (metric_) {
    const double d01 = k1.time_s - k0.time_s, d12 = k2.time_s - k1.time_s;
    if (!(d01 > 0 && d12 > 0)) return;
    const Eigen::Vector3d c0 = k0.T_cw.inverse().translation(), c1 = k1.T_cw.inverse().translation(), c2 = k2.T_cw.inverse().translation();
    const Eigen::Vector3d a_world = ((c2 - c1) / d12 - (c1 - c0) / d01) / (0.5 * (d01 + d12));
    if (a_world.norm() > params_.gravity_max_accel_m_s2) {
      ++keyframes_accelerating_;
      return;
    }
    a_cam = k1.T_cw.linear() * a_world;
  }
  const Eigen::Vector3d g_cam = a_cam - f_cam;  // f = a - g
  if (std::abs(g_cam.norm() - params_.gravity_m_s2) > params_.gravity_max_deviation_m_s2) {
    ++keyframes_accelerating_;
    return;
  }
  map::GravityPrior p;
  p.keyframe = k1.id;
  p.down_camera = g_cam.normalized();
  p.sigma_rad = params_.gravity_sigma_deg * M_PI / 180;
  sink.addGravityPriors(e.map, {p});
  ++keyframes_with_gravity_;
}

nlohmann::json ImuAssist::json() const {
  return {{"enabled", params_.enabled},
          {"active", active_},
          {"gyro_samples", gyro_.added()},
          {"frames_with_gyro_rotation", frames_with_rotation_},
          {"keyframes", frames_},
          {"keyframes_with_reading_at_their_time", frames_synchronised_},
          {"keyframes_with_gravity_prior", keyframes_with_gravity_},
          {"keyframes_skipped_accelerating", keyframes_accelerating_},
          {"keyframes_without_imu", keyframes_without_imu_}};
}

}  // namespace orbis::pipeline
