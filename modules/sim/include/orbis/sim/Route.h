/** \file Route.h
 * Smooth vehicle motion along a polyline of waypoints: corners become circular arcs, the speed
 * follows a profile limited by top speed, lateral and longitudinal acceleration, and every
 * quantity (pose, velocity, acceleration, yaw rate) is evaluated analytically, so the simulated
 * IMU is exact up to its noise model.
 */
#pragma once

#include <Eigen/Geometry>

#include <vector>

namespace orbis::sim {

struct SpeedLimits {
  double max_speed_m_s = 10;
  double max_turn_speed_m_s = 5;       ///< cap inside arcs (also limited by lateral acceleration)
  double max_accel_m_s2 = 1.5;
  double max_lateral_accel_m_s2 = 3.0;
  double start_speed_m_s = 0.5;
  /** Time windows [start, end) (s) in which turn speed and lateral limits are raised 2.5x:
   * the "fast turns" hard segments. Applied on a second pass, so they hold approximately. */
  std::vector<std::pair<double, double>> fast_windows_s;
};

struct KinematicState {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< world, body origin
  double yaw = 0;                                       ///< heading, rad (0 = +x, CCW)
  double roll = 0, pitch = 0;                           ///< rad, about body x then y (0 on every route; attitude noise)
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();   ///< world
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();
  double yaw_rate = 0;
  double speed = 0, s = 0;
  Eigen::Isometry3d pose() const;  ///< body (x forward, y left, z up) to world: Rz(yaw) Ry(pitch) Rx(roll)
};

class Route {
 public:
  /** `waypoints` at height `z_m`; corners rounded with `turn_radius_m` (reduced where segments
   * are short). Throws core::ConfigError for fewer than 2 distinct waypoints. */
  Route(const std::vector<Eigen::Vector2d>& waypoints, double z_m, double turn_radius_m, const SpeedLimits& limits);

  double duration() const { return times_.back(); }
  double length() const { return s_.back(); }
  KinematicState at(double t) const;

 private:
  struct Segment {
    bool arc = false;
    double s0 = 0, length = 0;
    Eigen::Vector2d start, direction;  // lines
    Eigen::Vector2d centre;            // arcs
    double radius = 0, angle0 = 0, turn = 0;  // turn: +1 left (CCW), -1 right
  };
  void geometry(double s, Eigen::Vector2d& p, double& heading, double& curvature) const;
  std::vector<Segment> segments_;
  double z_ = 0;
  // Speed profile on a fine grid of arc length: v^2 is linear in s inside each cell.
  std::vector<double> s_, v_, times_;
};

/** Right-hand-traffic lane offset of a rectilinear polyline (miter joins). */
std::vector<Eigen::Vector2d> offsetPolyline(const std::vector<Eigen::Vector2d>& points, double right_offset_m);

}  // namespace orbis::sim
