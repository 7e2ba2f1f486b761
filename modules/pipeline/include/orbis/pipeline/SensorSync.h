/** \file SensorSync.h
 * Pairs each camera frame with the GPS and IMU data of its time as the log streams, with no pass
 * over the log beforehand. A frame is held back until the log has moved `lookahead_s` past it (or
 * ends), so that the GPS fixes after the frame, which interpolation and the prior's smoothing
 * window need, have arrived; then it is released with every GPS and IMU observation received
 * since the previous release (in log order: the consumer feeds them to GPS assistance and the
 * gyro integrator before tracking the frame) and its own sensor data: the IMU samples since the
 * previous frame and the GPS position at its time (interpolated, or the nearest fix within a
 * tolerance). Results match an offline pass over the whole track as long as the log's disorder
 * stays within `log_disorder_s`.
 */
#pragma once

#include <deque>
#include <optional>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/inertial/Imu.h"
#include "orbis/io/Gps.h"
#include "orbis/pipeline/FrameSource.h"

namespace orbis::pipeline {

struct SyncParams : core::ParamsBase<SyncParams> {
  double lookahead_s = 3.0;       ///< hold a frame until the log is this far past it
  double log_disorder_s = 0.5;    ///< how late (in time stamp) an observation may come in the log
  std::string gps_mode = "interpolate";  ///< interpolate | nearest: the frame's own GPS position
  double gps_nearest_tolerance_s = 0.2;  ///< nearest: the fix must be this close to the frame
  int max_held_frames = 200;      ///< frames held at most (a log whose clock stalls): released early beyond
  std::string section() const override { return "sync"; }
  std::string description() const override { return "Sensor synchronisation while the log streams (GPS and IMU to camera frames)"; }
  void describe(core::ParamTable& t) override;
};

/** A GPS observation as it came (the receiver's fix, possibly without position). */
struct GpsObservation {
  io::GpsFix fix;
  Eigen::Vector3d antenna_in_vehicle = Eigen::Vector3d::Zero();
};

struct SyncedFrame {
  PreparedFrame frame;
  std::vector<GpsObservation> gps;          ///< received since the previous release, log order
  std::vector<inertial::ImuSample> imu;     ///< received since the previous release, log order
  std::vector<inertial::ImuSample> imu_since_previous_frame;  ///< time in (previous frame, this frame]
};

class SensorSync {
 public:
  /** `gnss` for the fix filter and interpolation gap of the frame's own GPS position. */
  SensorSync(const SyncParams& params, const gnss::GnssParams& gnss);
  void addGps(const io::GpsFix& fix, const Eigen::Vector3d& antenna_in_vehicle);
  void addImu(const inertial::ImuSample& sample);
  void addTime(double time_s);
  void addFrame(PreparedFrame&& frame);
  /** Frames whose lookahead has passed (all of them at the end of the log), oldest first. */
  std::vector<SyncedFrame> release(bool end_of_log = false);
  size_t held() const { return frames_.size(); }
  /** Frames released early (max_held_frames) or at the end before their lookahead passed. */
  int releasedEarly() const { return released_early_; }

 private:
  SyncParams params_;
  std::deque<PreparedFrame> frames_;
  std::vector<GpsObservation> gps_;
  std::vector<inertial::ImuSample> imu_;
  std::deque<inertial::ImuSample> imu_pending_;  ///< not yet given to a frame
  gnss::FixFilter filter_;
  gnss::GpsTrack track_;
  double latest_time_ = -1e300, latest_gps_time_ = -1e300;
  double last_frame_time_ = -1e300;
  int released_early_ = 0;
};

}  // namespace orbis::pipeline
