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
  /** KeyFrameInserted: a gravity prior for the keyframe before it. The accelerometer measures
   * f = a - g: the vehicle's acceleration a (central difference of the three keyframe centres
   * around it, metric maps) is taken out, g = a - f; keyframes accelerating harder than
   * gravity_max_accel_m_s2, or whose |f| is off 1 g by more than gravity_max_deviation_m_s2 after
   * that, get no prior. */
  void onEvent(const map::Event& event, map::ConstraintSink& sink);
  nlohmann::json json() const;

 private:
  struct Recent {
    long id = -1;
    double time_s = 0;
    Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
    std::optional<Eigen::Vector3d> mean_force_vehicle;  ///< mean specific force of its frame's samples
  };
  inertial::ImuParams params_;
  bool active_ = false, metric_ = true;
  std::map<int, std::deque<Recent>> recent_;  ///< per map: the last three keyframes
  Eigen::Matrix3d R_cam_vehicle_ = Eigen::Matrix3d::Identity();
  inertial::GyroIntegrator gyro_;
  double last_frame_s_ = -1;
  size_t frames_with_rotation_ = 0, keyframes_with_gravity_ = 0, keyframes_accelerating_ = 0, keyframes_without_imu_ = 0;
  size_t frames_synchronised_ = 0, frames_ = 0;
};

}  // namespace orbis::pipeline
