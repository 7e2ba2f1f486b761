/** \file ImuAssist.h
 * The IMU inside `orbis run` (the orchard stereo paper's use of it): the gyro's rotation between
 * frames for the tracker's motion model (FramePrior::R_since), and at each new keyframe the
 * gravity direction from the accelerometer, turned into a roll/pitch prior of the keyframe's
 * camera and sent to the constraint sinks (the back-end's pose graph takes it).
 */
#pragma once

#include <nlohmann/json.hpp>

#include <deque>
#include <map>
#include <mutex>
#include <optional>

#include "orbis/inertial/Imu.h"
#include "orbis/map/Constraints.h"
#include "orbis/map/Events.h"
#include "orbis/pipeline/FrameSource.h"
#include "orbis/tracking/TrackingParams.h"

namespace orbis::pipeline {

class ImuAssist {
 public:
  ImuAssist(const inertial::ImuParams& params, const Rectification& rect, bool has_imu);
  bool active() const { return active_; }
  void addImu(const inertial::ImuSample& sample);
  /** True while frames wait for the first IMU sample ([imu] wait_for_imu). */
  bool waiting() const { return active_ && params_.wait_for_imu && gyro_.added() == 0; }
  /** The gyro rotation since the previous frame into the frame's prior. */
  void fillPrior(double time_s, tracking::FramePrior& prior);
  /** After each frame (tracked or not). */
  void frameDone(double time_s);
  /** KeyFrameInserted: gravity priors for keyframes at least gravity_window_s older. The
   * accelerometer measures f = a - g, so only keyframes where the vehicle holds its velocity get
   * one: the change between the mean velocities (keyframe centres) over the window before and
   * after must stay under gravity_max_accel_m_s2 (metric maps), the gyro must turn less than
   * gravity_max_turn_deg over the window, and the mean |f| over it must be 1 g within
   * gravity_max_deviation_m_s2. The prior is the mean f over the window, rotated into the camera.
   * (Differencing keyframe centres over a frame or two is too noisy to take the acceleration out:
   * 1 cm over 0.2 s is 0.5 m/s^2, 3 degrees of tilt.) */
  void onEvent(const map::Event& event, map::ConstraintSink& sink);
  nlohmann::json json() const;

 private:
  struct Recent {
    long id = -1;
    double time_s = 0;
    Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
    bool done = false;
  };
  void tryGravity(std::deque<Recent>& q, int map, map::ConstraintSink& sink);
  mutable std::mutex readings_mutex_;  ///< readings_ is filled by the tracking thread, read by event delivery
  std::deque<inertial::ImuSample> readings_;  ///< vehicle frame (R_vehicle_imu applied)
  inertial::ImuParams params_;
  bool active_ = false, metric_ = true;
  std::map<int, std::deque<Recent>> recent_;  ///< per map: the keyframes of the last few seconds
  Eigen::Matrix3d R_cam_vehicle_ = Eigen::Matrix3d::Identity();
  inertial::GyroIntegrator gyro_;
  double last_frame_s_ = -1;
  size_t frames_with_rotation_ = 0, keyframes_with_gravity_ = 0, keyframes_accelerating_ = 0, keyframes_without_imu_ = 0;
  size_t keyframes_turning_ = 0, keyframes_off_one_g_ = 0;
  size_t frames_synchronised_ = 0, frames_ = 0;
  size_t samples_ = 0, samples_not_finite_ = 0, samples_out_of_order_ = 0;  ///< every sample of the log's IMU
  double last_sample_s_ = -1e300;
};

}  // namespace orbis::pipeline
