#include "ImuAssist.h"

#include "orbis/core/Log.h"

#include <cmath>

namespace orbis::pipeline {

ImuAssist::ImuAssist(const inertial::ImuParams& params, const Rectification& rect, bool has_imu)
    : params_(params), active_(params.enabled && has_imu), metric_(!rect.camera.monocular()) {
  // X_rect = R_rect_left X_left, X_left = R_left_vehicle X_vehicle.
  R_cam_vehicle_ = rect.R_rect_left * rect.T_vehicle_left.linear().transpose();
}

void ImuAssist::addImu(const inertial::ImuSample& s) {
  ++samples_;
  const bool finite = std::isfinite(s.time_s) && (!s.has_accel || s.accel_m_s2.allFinite()) && (!s.has_gyro || s.gyro_rad_s.allFinite());
  if (!finite) {
    if (samples_not_finite_++ == 0)
      core::logWarn("IMU sample at " + std::to_string(s.time_s) + " s has a non-finite reading: dropped (such samples are counted "
                    "in summary.json imu.samples_not_finite)");
    return;
  }
  if (s.time_s <= last_sample_s_) {
    if (samples_out_of_order_++ == 0)
      core::logWarn("IMU sample at " + std::to_string(s.time_s) + " s is not after the one before (" + std::to_string(last_sample_s_) +
                    " s): dropped (counted in summary.json imu.samples_out_of_order)");
    return;
  }
  last_sample_s_ = s.time_s;
  if (!active_) return;
  gyro_.add(s);
  if (!params_.gravity_priors || !s.has_accel || !s.has_gyro || !s.accel_m_s2.allFinite() || !s.gyro_rad_s.allFinite()) return;
  std::lock_guard<std::mutex> lock(readings_mutex_);
  if (!readings_.empty() && s.time_s <= readings_.back().time_s) return;
  inertial::ImuSample v = s;  // kept in the vehicle frame
  v.accel_m_s2 = s.R_vehicle_imu * s.accel_m_s2;
  v.gyro_rad_s = s.R_vehicle_imu * s.gyro_rad_s;
  v.R_vehicle_imu = Eigen::Matrix3d::Identity();
  readings_.push_back(v);
  while (!readings_.empty() && readings_.front().time_s < s.time_s - 4 * params_.gravity_window_s - 1) readings_.pop_front();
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
  auto& q = recent_[e.map];
  q.push_back({kf.id, kf.time_s, kf.T_cw, false});
  tryGravity(q, e.map, sink);
  const double W = params_.gravity_window_s;
  while (q.size() > 2 && q[1].time_s < kf.time_s - 3 * W) q.pop_front();
}

void ImuAssist::tryGravity(std::deque<Recent>& q, int map, map::ConstraintSink& sink) {
  const double W = params_.gravity_window_s;
  const Recent& last = q.back();
  auto centre = [](const Recent& r) -> Eigen::Vector3d { return r.T_cw.inverse().translation(); };
  for (auto& k : q) {
    if (k.done || k.time_s > last.time_s - W) continue;
    // A keyframe at least W before k (the oldest that close), and the newest one after k.
    const Recent* before = nullptr;
    for (const auto& a : q)
      if (a.time_s <= k.time_s - W) before = &a;
    if (!before) continue;  // not enough history yet; later keyframes cannot give it any
    k.done = true;
    if (metric_) {
      const Eigen::Vector3d v_before = (centre(k) - centre(*before)) / (k.time_s - before->time_s);
      const Eigen::Vector3d v_after = (centre(last) - centre(k)) / (last.time_s - k.time_s);
      const double accel = (v_after - v_before).norm() / (0.5 * (last.time_s - before->time_s));
      if (accel > params_.gravity_max_accel_m_s2) {
        core::logDebug("gravity: keyframe at " + std::to_string(k.time_s) + " accelerates " + std::to_string(accel) + " m/s^2 (" +
                       std::to_string(before->time_s) + " .. " + std::to_string(last.time_s) + ", v " + std::to_string(v_before.norm()) +
                       " -> " + std::to_string(v_after.norm()) + ")");
        ++keyframes_accelerating_;
        continue;
      }
    }
    std::vector<inertial::ImuSample> window;
    double turned = 0;
    {
      std::lock_guard<std::mutex> lock(readings_mutex_);
      for (const auto& r : readings_) {
        if (r.time_s < k.time_s - 0.5 * W || r.time_s > k.time_s + 0.5 * W) continue;
        if (!window.empty()) turned += r.gyro_rad_s.norm() * (r.time_s - window.back().time_s);
        window.push_back(r);
      }
    }
    if (window.size() < 3) {
      ++keyframes_without_imu_;
      continue;
    }
    if (turned > params_.gravity_max_turn_deg * M_PI / 180) {
      ++keyframes_turning_;
      continue;
    }
    const auto down = inertial::gravityDirection(window, params_.gravity_m_s2, params_.gravity_max_deviation_m_s2);
    if (!down) {
      ++keyframes_off_one_g_;
      continue;
    }
    map::GravityPrior p;
    p.keyframe = k.id;
    p.down_camera = R_cam_vehicle_ * *down;
    p.sigma_rad = params_.gravity_sigma_deg * M_PI / 180;
    core::logDebug("gravity prior at " + std::to_string(k.time_s) + ": " + std::to_string(p.down_camera.x()) + " " +
                   std::to_string(p.down_camera.y()) + " " + std::to_string(p.down_camera.z()));
    sink.addGravityPriors(map, {p});
    ++keyframes_with_gravity_;
  }
}

nlohmann::json ImuAssist::json() const {
  return {{"enabled", params_.enabled},
          {"active", active_},
          {"samples", samples_},
          {"samples_not_finite", samples_not_finite_},
          {"samples_out_of_order", samples_out_of_order_},
          {"gyro_samples", gyro_.added()},
          {"frames_with_gyro_rotation", frames_with_rotation_},
          {"keyframes", frames_},
          {"keyframes_with_reading_at_their_time", frames_synchronised_},
          {"keyframes_with_gravity_prior", keyframes_with_gravity_},
          {"keyframes_skipped_accelerating", keyframes_accelerating_},
          {"keyframes_skipped_turning", keyframes_turning_},
          {"keyframes_skipped_force_off_1g", keyframes_off_one_g_},
          {"keyframes_without_imu", keyframes_without_imu_}};
}

}  // namespace orbis::pipeline
