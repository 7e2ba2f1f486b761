/** \file Imu.h
 * IMU samples as the log streams them, and gyro integration: the vehicle's rotation between two
 * times from the angular rates (GPS-SLAM's prior attitude; the back-end's gravity priors and IMU
 * odometry come next). Samples are kept in the vehicle frame (the IMU's mounting rotation from the
 * log applied once, on arrival).
 */
#pragma once

#include <Eigen/Geometry>

#include <deque>
#include <optional>

namespace orbis::inertial {

/** One IMU observation (MRPT CObservationIMU), IMU frame. */
struct ImuSample {
  double time_s = 0;
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();
  bool has_gyro = false;
  Eigen::Vector3d accel_m_s2 = Eigen::Vector3d::Zero();
  bool has_accel = false;
  Eigen::Matrix3d R_vehicle_imu = Eigen::Matrix3d::Identity();  ///< the IMU's rotation on the vehicle
};

/** Angular rates in time order (vehicle frame) and their integration. */
class GyroIntegrator {
 public:
  /** Largest gap between two samples that the integration bridges. */
  static constexpr double kMaxGapS = 0.1;
  /** Adds a sample with gyro rates; non-finite rates and samples not after the last are skipped
   * (returns false for those). */
  bool add(const ImuSample& sample);
  /** Rotation of the vehicle from t0 to t1 (R_v0_v1), each rate held until the next sample;
   * nullopt when the samples do not cover [t0, t1] or leave a gap over kMaxGapS. */
  std::optional<Eigen::Matrix3d> rotation(double t0, double t1) const;
  /** Drops samples older than `time_s` (keeping the one at or before it), to bound memory on long
   * logs; nothing is dropped when `time_s` <= 0. */
  void forgetBefore(double time_s);
  size_t size() const { return samples_.size(); }
  /** Samples ever added (the ones forgotten included). */
  size_t added() const { return added_; }
  double lastTime() const { return samples_.empty() ? -1e300 : samples_.back().time_s; }

 private:
  struct Rate {
    double time_s;
    Eigen::Vector3d rate;  ///< vehicle frame, rad/s
  };
  std::deque<Rate> samples_;
  size_t added_ = 0;
};

}  // namespace orbis::inertial
