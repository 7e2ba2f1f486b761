/** \file SensorModels.h
 * IMU and GNSS measurement models driven by the exact vehicle state.
 *  - IMU: angular rate and specific force in the body frame, with white noise of the given
 *    density (sigma = density * sqrt(rate)) and random-walk biases.
 *  - GNSS: antenna position (lever arm) plus white or Gauss-Markov noise, outages reported as
 *    quality-0 fixes, street canyons with larger noise, HDOP and multipath jumps.
 */
#pragma once

#include <Eigen/Core>

#include "orbis/io/Gps.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/sim/Random.h"
#include "orbis/sim/Route.h"
#include "orbis/sim/SimParams.h"

namespace orbis::sim {

struct ImuSample {
  double t = 0;
  Eigen::Vector3d gyro, accel;            ///< measured
  Eigen::Vector3d true_gyro, true_accel;  ///< noise-free
  Eigen::Vector3d gyro_bias, accel_bias;
};

class ImuModel {
 public:
  ImuModel(const SimImuParams& p, uint64_t seed);
  /** `dt` since the previous sample drives the bias random walk. */
  ImuSample sample(double t, const KinematicState& k, double dt);

 private:
  SimImuParams p_;
  Random rng_;
  Eigen::Vector3d bg_ = Eigen::Vector3d::Zero(), ba_ = Eigen::Vector3d::Zero();
};

struct GpsSample {
  io::GpsFix fix;                 ///< what the receiver reports
  Eigen::Vector3d true_enu;       ///< true antenna position
  Eigen::Vector3d reported_enu;   ///< reported position in ENU (NaN when no fix)
  bool outage = false, canyon = false, jump = false;
};

class GpsModel {
 public:
  GpsModel(const SimGpsParams& p, const io::LocalEnuFrame& frame, uint64_t seed);
  GpsSample sample(double t_rel, double t_unix, const KinematicState& k, double dt);

 private:
  SimGpsParams p_;
  io::LocalEnuFrame frame_;
  Random rng_;
  std::vector<Interval> outages_, canyons_;
  Eigen::Vector3d error_ = Eigen::Vector3d::Zero();
  bool first_ = true;
};

}  // namespace orbis::sim
