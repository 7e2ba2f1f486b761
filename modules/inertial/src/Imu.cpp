#include "orbis/inertial/Imu.h"

#include <algorithm>

namespace orbis::inertial {

bool GyroIntegrator::add(const ImuSample& s) {
  if (!s.has_gyro || !s.gyro_rad_s.allFinite() || (!samples_.empty() && s.time_s <= samples_.back().time_s)) return false;
  samples_.push_back({s.time_s, s.R_vehicle_imu * s.gyro_rad_s});
  ++added_;
  return true;
}

std::optional<Eigen::Matrix3d> GyroIntegrator::rotation(double t0, double t1) const {
  if (samples_.size() < 2 || t1 <= t0) return std::nullopt;
  auto it = std::upper_bound(samples_.begin(), samples_.end(), t0, [](double v, const Rate& g) { return v < g.time_s; });
  if (it == samples_.begin() || it == samples_.end()) return std::nullopt;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  double t = t0;
  for (; it != samples_.end() && t < t1; ++it) {
    const double t_next = std::min(it->time_s, t1);
    if (it->time_s - (it - 1)->time_s > kMaxGapS) return std::nullopt;
    const Eigen::Vector3d w = (it - 1)->rate;  // the rate holds until the next sample
    const double angle = w.norm() * (t_next - t);
    if (angle > 0) R = R * Eigen::AngleAxisd(angle, w.normalized()).toRotationMatrix();
    t = t_next;
  }
  if (t < t1 - 1e-9) return std::nullopt;  // samples stop before t1
  return R;
}

void GyroIntegrator::forgetBefore(double time_s) {
  if (time_s <= 0) return;
  while (samples_.size() > 2 && samples_[1].time_s <= time_s) samples_.pop_front();
}

}  // namespace orbis::inertial
