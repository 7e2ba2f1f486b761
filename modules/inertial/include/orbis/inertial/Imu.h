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
#include <string>
#include <vector>

#include "orbis/core/Params.h"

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

/** [imu]: how IMU samples reach tracking and the back-end (as the orchard stereo paper uses them). */
struct ImuParams : core::ParamsBase<ImuParams> {
  bool enabled = true;
  std::string sync_mode = "interpolate";   ///< the sample at a frame time: interpolate | nearest
  double sync_tolerance_s = 0.001;         ///< nearest: largest distance to the frame time (orchard paper: 1 ms)
  bool gyro_motion_model = true;           ///< the gyro's rotation since the last frame replaces the motion model's
  bool gravity_priors = false;             ///< accelerometer gravity at keyframes -> roll/pitch priors (back-end); off: measured harmful on the simulated car (doc/backend.md)
  double gravity_sigma_deg = 2.0;          ///< their standard deviation
  double gravity_max_deviation_m_s2 = 0.3; ///< skip a keyframe whose gravity estimate is this far from 1 g
  double gravity_max_accel_m_s2 = 0.15;    ///< skip a keyframe whose velocity changes faster (keyframe centres over the window)
  double gravity_window_s = 1.0;           ///< the window around a keyframe for its velocity change and mean force
  double gravity_max_turn_deg = 3.0;       ///< skip a keyframe turning more over the window (gyro)
  double gravity_m_s2 = 9.80665;
  bool wait_for_imu = false;               ///< frames before the first IMU sample are not tracked
  std::string section() const override { return "imu"; }
  std::string description() const override { return "IMU in odometry: gyro rotation in the motion model, gravity priors, synchronisation"; }
  void describe(core::ParamTable& t) override;
};

/** The IMU reading at `time_s` from samples in time order: linear interpolation between the two
 * samples around it (at most GyroIntegrator::kMaxGapS apart), or the nearest sample when it is
 * within `tolerance_s` (mode "nearest", or "interpolate" when no pair brackets the time).
 * nullopt otherwise. Non-finite samples are skipped. The result is in the vehicle frame. */
std::optional<ImuSample> sampleAt(const std::vector<ImuSample>& samples, double time_s, const std::string& mode, double tolerance_s);

/** Gravity's direction (unit, "down") in the vehicle frame from the mean specific force of the
 * accelerometer samples (vehicle frame); nullopt without samples, or when the mean's magnitude is
 * more than `max_deviation_m_s2` from `gravity_m_s2` (the vehicle accelerates). */
std::optional<Eigen::Vector3d> gravityDirection(const std::vector<ImuSample>& samples, double gravity_m_s2, double max_deviation_m_s2);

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
