#include "orbis/inertial/Imu.h"

#include <algorithm>
#include <cmath>

namespace orbis::inertial {

void ImuParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "use the log's IMU (when it has one) in tracking and the back-end");
  t.add("sync_mode", sync_mode, "the IMU reading at a frame time: interpolate between the samples around it, or the nearest sample").oneOf({"interpolate", "nearest"});
  t.add("sync_tolerance_s", sync_tolerance_s, "nearest sample: largest distance to the frame time (orchard paper: 1 ms)").min(0);
  t.add("gyro_motion_model", gyro_motion_model, "the gyro-integrated rotation since the last frame replaces the motion model's rotation (fast turns)");
  t.add("gravity_priors", gravity_priors, "gravity from the accelerometer at each keyframe as a roll/pitch prior in the pose graph and in local bundle adjustment (off: measured harmful on the simulated city, doc/backend.md)");
  t.add("gravity_sigma_deg", gravity_sigma_deg, "standard deviation of a gravity prior").min(1e-3);
  t.add("gravity_max_deviation_m_s2", gravity_max_deviation_m_s2, "skip keyframes whose gravity estimate differs from 1 g by more").min(0);
  t.add("gravity_max_accel_m_s2", gravity_max_accel_m_s2, "skip keyframes whose velocity (keyframe centres over the window before and after) changes faster: the accelerometer measures acceleration minus gravity").min(0);
  t.add("gravity_window_s", gravity_window_s, "window around a keyframe for its velocity change, mean force and turn").min(0.1);
  t.add("gravity_max_turn_deg", gravity_max_turn_deg, "skip keyframes turning more than this over the window (gyro)").min(0);
  t.add("gravity_m_s2", gravity_m_s2, "local gravity").range(9.7, 9.9);
  t.add("wait_for_imu", wait_for_imu, "do not track frames before the first IMU sample");
}

namespace {
Eigen::Vector3d vehicleAccel(const ImuSample& s) { return s.R_vehicle_imu * s.accel_m_s2; }
Eigen::Vector3d vehicleGyro(const ImuSample& s) { return s.R_vehicle_imu * s.gyro_rad_s; }
bool finite(const ImuSample& s) {
  return (!s.has_accel || s.accel_m_s2.allFinite()) && (!s.has_gyro || s.gyro_rad_s.allFinite()) && std::isfinite(s.time_s);
}
}  // namespace

std::optional<ImuSample> sampleAt(const std::vector<ImuSample>& samples, double t, const std::string& mode, double tolerance_s) {
  const ImuSample* before = nullptr;
  const ImuSample* after = nullptr;
  const ImuSample* nearest = nullptr;
  for (const auto& s : samples) {
    if (!finite(s)) continue;
    if (s.time_s <= t && (!before || s.time_s >= before->time_s)) before = &s;
    if (s.time_s >= t && (!after || s.time_s < after->time_s)) after = &s;
    if (!nearest || std::abs(s.time_s - t) < std::abs(nearest->time_s - t)) nearest = &s;
  }
  auto inVehicle = [](const ImuSample& s) {
    ImuSample out = s;
    out.accel_m_s2 = vehicleAccel(s);
    out.gyro_rad_s = vehicleGyro(s);
    out.R_vehicle_imu = Eigen::Matrix3d::Identity();
    return out;
  };
  if (mode == "interpolate" && before && after && after->time_s - before->time_s <= GyroIntegrator::kMaxGapS &&
      before->has_accel == after->has_accel && before->has_gyro == after->has_gyro) {
    const double span = after->time_s - before->time_s;
    const double a = span > 0 ? (t - before->time_s) / span : 0.0;
    ImuSample out = inVehicle(*before);
    out.time_s = t;
    out.accel_m_s2 = (1 - a) * vehicleAccel(*before) + a * vehicleAccel(*after);
    out.gyro_rad_s = (1 - a) * vehicleGyro(*before) + a * vehicleGyro(*after);
    return out;
  }
  if (nearest && std::abs(nearest->time_s - t) <= tolerance_s) return inVehicle(*nearest);
  return std::nullopt;
}

std::optional<Eigen::Vector3d> gravityDirection(const std::vector<ImuSample>& samples, double g, double max_deviation) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (const auto& s : samples) {
    if (!s.has_accel || !finite(s)) continue;
    sum += vehicleAccel(s);
    ++n;
  }
  if (n == 0) return std::nullopt;
  const Eigen::Vector3d mean = sum / n;
  if (std::abs(mean.norm() - g) > max_deviation) return std::nullopt;
  return -mean.normalized();  // the accelerometer measures the reaction to gravity (up)
}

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
