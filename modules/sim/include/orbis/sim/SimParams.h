/** \file SimParams.h
 * Every knob of `orbis simulate`, one INI section per concern. Time windows ("hard segments",
 * GPS outages, street canyons) are lists "start_s+length_s, ..." relative to the start.
 */
#pragma once

#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::sim {

struct Interval {
  double start_s = 0, length_s = 0;
  bool contains(double t) const { return t >= start_s && t < start_s + length_s; }
};
/** Parses "10+30, 100+5" (start_s+length_s); throws ConfigError naming `key`. */
std::vector<Interval> parseIntervals(const std::string& text, const std::string& key);
bool inAny(const std::vector<Interval>& intervals, double t);

struct SimParams : core::ParamsBase<SimParams> {
  std::string scenario = "car";  ///< car | uav | orchard | highway
  int seed = 1;
  double duration_s = 0;         ///< 0 = the whole route
  double start_time_s = 1700000000.0;  ///< Unix time of the first sample
  double origin_latitude_deg = 36.7213, origin_longitude_deg = -4.4214, origin_altitude_m = 20.0;
  int texture_size_px = 512;
  int png_compression = 1;
  std::string section() const override { return "sim"; }
  std::string description() const override { return "Simulator: scenario, seed, geo-origin (orbis simulate)"; }
  void describe(core::ParamTable& t) override;
};

struct SimWorldParams : core::ParamsBase<SimWorldParams> {
  int city_blocks_x = 4, city_blocks_y = 3;
  double city_block_m = 60, city_street_width_m = 14;
  double city_building_height_min_m = 6, city_building_height_max_m = 24;
  int city_facade_textures = 8;
  bool city_repeated_blocks = false;
  std::string city_style = "city";  ///< city | market | open_field (car scenario)
  double field_size_x_m = 400, field_size_y_m = 300;
  int field_buildings = 12, field_trees = 150;
  double field_texels_per_m = 12;  ///< detail of the fields' textures: fewer texels per metre, coarser detail
  std::string field_texture = "grass";  ///< "grass" (grass and soil patches) or "crops" (farmland seen from survey heights)
  int orchard_rows = 6;
  double orchard_row_spacing_m = 5.0, orchard_tree_spacing_m = 3.0, orchard_row_length_m = 90;
  double highway_length_m = 1500, highway_road_width_m = 11, highway_post_spacing_m = 50;
  double highway_trees_per_km = 30, highway_buildings_per_km = 12, highway_hills_per_km = 8;
  double highway_max_bend_deg = 20, highway_bend_radius_m = 400;
  std::string section() const override { return "sim_world"; }
  std::string description() const override { return "Simulated world geometry"; }
  void describe(core::ParamTable& t) override;
};

struct SimRouteParams : core::ParamsBase<SimRouteParams> {
  std::string type = "loop";  ///< loop | random (car), lawnmower (uav), rows (orchard), road (highway)
  int laps = 2;
  double loop_start_fraction = 0.05;  ///< where on the ring the loop starts (0..1 of its length)
  bool loop_clockwise = false;
  double random_length_m = 1000;
  double max_speed_m_s = 10, max_turn_speed_m_s = 5, max_accel_m_s2 = 1.5, max_lateral_accel_m_s2 = 3;
  double turn_radius_m = 7, lane_offset_m = 3;
  double row_offset_m = 0;  ///< orchard: every row's path shifted north by this (a second pass beside the first)
  double altitude_m = 40, line_spacing_m = 30;
  std::string fast_turns;   ///< intervals with turn speed/lateral limits raised x2.5
  /** Attitude noise of a fixed wing without gimbal: roll and pitch (and heading) wander about
   * the route's attitude, smooth over `attitude_period_s`; 0 = none. */
  double attitude_sigma_deg = 0, heading_sigma_deg = 0, attitude_period_s = 8;
  std::string section() const override { return "sim_route"; }
  std::string description() const override { return "Vehicle route and speed profile"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
};

struct SimCameraParams : core::ParamsBase<SimCameraParams> {
  bool stereo = true;
  std::string label = "CAMERA";
  int width_px = 640, height_px = 480;
  double fx_px = 500, fy_px = 500, cx_px = 0, cy_px = 0;  ///< 0 = image centre
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  double baseline_m = 0.5;
  double rate_hz = 10;
  double mount_x_m = 1.5, mount_y_m = 0, mount_z_m = 1.6, mount_pitch_down_deg = 0;
  bool nadir = false;  ///< looking straight down (UAV)
  /** A photo survey: one photo every `capture_distance_m` along the route (+- the jitter) instead
   * of frames at `rate_hz`; 0 = by rate. */
  double capture_distance_m = 0, capture_jitter_m = 0;
  std::string drop_frames;  ///< intervals without camera frames
  std::string low_rate;     ///< intervals where only every 4th frame is kept
  /** The stereo pair as two CObservationImage labelled <label>_LEFT and <label>_RIGHT (as two
   * rawlog-grabber CCameraSensor sections record it), the right one `right_delay_ms` later. */
  bool stereo_as_two_images = false;
  double right_delay_ms = 0;
  /** false: the images carry no calibration (as rawlog-grabber's CCameraSensor writes them) and
   * <stem>_calibration.ini holds it (MRPT's TStereoCamera INI, prefix CAMERA_PARAMS, or TCamera
   * section CAMERA_PARAMS for a monocular camera, as rawlog-edit --camera-params reads them). */
  bool calibration_in_log = true;
  /** The calibration the log states differs from the camera that renders (a real rig's
   * calibration error, the main source of a stereo odometry's drift): focal lengths and
   * baseline stated this many percent too large. */
  double calibration_error_focal_percent = 0, calibration_error_baseline_percent = 0;
  std::string section() const override { return "sim_camera"; }
  std::string description() const override { return "Simulated camera (stereo or mono) and its mount"; }
  void describe(core::ParamTable& t) override;
};

struct SimPhotometryParams : core::ParamsBase<SimPhotometryParams> {
  double exposure_variation = 0.15, exposure_period_s = 40;
  double noise_sigma_dn = 2.0;
  double sun_azimuth_deg = 135, sun_elevation_deg = 50, ambient = 0.45;
  int motion_blur_samples = 0;  ///< 0 = off; else renders averaged over the exposure
  double exposure_time_s = 0.01;
  std::string dark;          ///< intervals rendered at 15% gain
  std::string low_texture;   ///< intervals with contrast reduced to 10% (fog)
  std::string section() const override { return "sim_photometry"; }
  std::string description() const override { return "Exposure, illumination, noise and hard photometric segments"; }
  void describe(core::ParamTable& t) override;
};

struct SimImuParams : core::ParamsBase<SimImuParams> {
  bool enabled = true;
  std::string label = "IMU";
  double rate_hz = 200;
  double gyro_noise_density = 1.6968e-4, gyro_random_walk = 1.9393e-5;  ///< rad/s/sqrt(Hz), rad/s^2/sqrt(Hz)
  double accel_noise_density = 2.0e-3, accel_random_walk = 3.0e-3;      ///< m/s^2/sqrt(Hz), m/s^3/sqrt(Hz)
  double gravity_m_s2 = 9.81;
  std::string section() const override { return "sim_imu"; }
  std::string description() const override { return "Simulated IMU at the vehicle origin (EuRoC ADIS16448 noise)"; }
  void describe(core::ParamTable& t) override;
};

struct SimGpsParams : core::ParamsBase<SimGpsParams> {
  bool enabled = true;
  std::string label = "GPS";
  double rate_hz = 5;
  int fix_quality = 1;
  double sigma_horizontal_m = 1.5, sigma_vertical_m = 3.0, correlation_time_s = 0;
  double hdop = 0.9;
  double lever_x_m = 0, lever_y_m = 0, lever_z_m = 1.8;
  std::string outages;        ///< intervals with no fix (quality 0 reported)
  std::string canyons;        ///< intervals with degraded fixes and multipath jumps
  double canyon_sigma_factor = 4, canyon_hdop = 4.0, canyon_jump_probability = 0.05, canyon_jump_m = 25;
  std::string section() const override { return "sim_gps"; }
  std::string description() const override { return "Simulated GNSS receiver (NMEA GGA + RMC)"; }
  void describe(core::ParamTable& t) override;
};

struct SimLidarParams : core::ParamsBase<SimLidarParams> {
  bool enabled = false;
  std::string label = "LIDAR";
  double rate_hz = 10;
  int beams = 16;
  double elevation_min_deg = -15, elevation_max_deg = 15;
  int azimuth_steps = 900;
  double max_range_m = 100, range_noise_m = 0.02;
  double mount_x_m = 0.5, mount_y_m = 0, mount_z_m = 1.9, mount_yaw_deg = 0;
  std::string section() const override { return "sim_lidar"; }
  std::string description() const override { return "Simulated spinning LiDAR (point clouds ray-cast against the world)"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
};

struct SimStreetImagesParams : core::ParamsBase<SimStreetImagesParams> {
  bool enabled = false;
  double spacing_m = 10;
  double sun_azimuth_deg = 260, sun_elevation_deg = 15, ambient = 0.3, gain = 0.8;
  double lateral_offset_m = 1.0;
  int jpeg_quality = 90;
  std::string section() const override { return "sim_street_images"; }
  std::string description() const override {
    return "Geo-tagged street-level images along the route under another appearance (appearance-map input)";
  }
  void describe(core::ParamTable& t) override;
};

/** Wheel or visual odometry with drift (an external pose source, as the ZED odometry the
 * CALC-CSLAM paper fed each vehicle): the true motion between two samples, in the vehicle frame,
 * with a scale error on the distance, a yaw-rate bias that walks, and white noise, accumulated
 * from the first pose. Written as CObservationOdometry (the planar x, y, yaw) and as
 * <stem>_odometry.tum (the full pose of the vehicle, the same drift). */
struct SimOdometryParams : core::ParamsBase<SimOdometryParams> {
  bool enabled = false;
  std::string label = "ODOMETRY";
  double rate_hz = 20;
  double scale_error_percent = 2.0;        ///< every distance travelled is this much too long
  double yaw_rate_bias_deg_s = 0.02;       ///< initial gyro-like bias on the heading rate
  double yaw_rate_bias_walk_deg_s_sqrt_s = 0.002;  ///< its random walk
  double noise_m_sqrt_m = 0.005;           ///< white noise on each step's translation, per sqrt(metre)
  double noise_yaw_deg_sqrt_s = 0.01;      ///< white noise on each step's heading, per sqrt(second)
  std::string section() const override { return "sim_odometry"; }
  std::string description() const override {
    return "Simulated odometry with drift (an external pose source: CObservationOdometry + <stem>_odometry.tum)";
  }
  void describe(core::ParamTable& t) override;
};

/** All simulator sections. */
struct SimConfig {
  SimParams sim;
  SimWorldParams world;
  SimRouteParams route;
  SimCameraParams camera;
  SimPhotometryParams photometry;
  SimImuParams imu;
  SimGpsParams gps;
  SimLidarParams lidar;
  SimStreetImagesParams street;
  SimOdometryParams odometry;
  void load(const core::IniDocument& doc);
};

}  // namespace orbis::sim
