#include "orbis/sim/SimParams.h"

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"

namespace orbis::sim {

std::vector<Interval> parseIntervals(const std::string& text, const std::string& key) {
  std::vector<Interval> out;
  for (const auto& item : core::split(text, ",", true)) {
    const std::string t = core::trim(item);
    if (t.empty()) continue;
    const auto plus = t.find('+');
    auto a = core::parseDouble(t.substr(0, plus == std::string::npos ? t.size() : plus));
    auto b = plus == std::string::npos ? std::nullopt : core::parseDouble(t.substr(plus + 1));
    if (!a || !b || *a < 0 || *b <= 0)
      throw core::ConfigError(key + ": '" + t + "' is not 'start_s+length_s' with start >= 0, length > 0");
    out.push_back({*a, *b});
  }
  return out;
}

bool inAny(const std::vector<Interval>& intervals, double t) {
  for (const auto& i : intervals)
    if (i.contains(t)) return true;
  return false;
}

namespace {
void checkIntervals(const std::string& text, const std::string& key, std::vector<std::string>& problems) {
  try {
    parseIntervals(text, key);
  } catch (const core::ConfigError& e) {
    problems.push_back(e.what());
  }
}
}  // namespace

void SimParams::describe(core::ParamTable& t) {
  t.add("scenario", scenario, "world and route family").oneOf({"car", "uav", "orchard", "highway"});
  t.add("seed", seed, "random seed: same INI and seed give byte-identical output").min(0);
  t.add("duration_s", duration_s, "stop after this long (0 = the whole route)").min(0);
  t.add("start_time_s", start_time_s, "Unix time of the first sample").min(0);
  t.add("origin_latitude_deg", origin_latitude_deg, "geo-origin of the local ENU frame").range(-90, 90);
  t.add("origin_longitude_deg", origin_longitude_deg, "geo-origin of the local ENU frame").range(-180, 180);
  t.add("origin_altitude_m", origin_altitude_m, "geo-origin altitude (ellipsoidal)");
  t.add("texture_size_px", texture_size_px, "side of each procedural texture").range(64, 4096);
  t.add("png_compression", png_compression, "PNG compression of written images (0-9)").range(0, 9);
}

void SimWorldParams::describe(core::ParamTable& t) {
  t.add("city_blocks_x", city_blocks_x, "car: blocks along x (east)").range(1, 100);
  t.add("city_blocks_y", city_blocks_y, "car: blocks along y (north)").range(1, 100);
  t.add("city_block_m", city_block_m, "car: block side").min(10);
  t.add("city_street_width_m", city_street_width_m, "car: street width between facades").min(6);
  t.add("city_building_height_min_m", city_building_height_min_m, "car: lowest building").min(2);
  t.add("city_building_height_max_m", city_building_height_max_m, "car: highest building").min(2);
  t.add("city_facade_textures", city_facade_textures, "car: distinct facade textures (1: every facade alike)").range(1, 64);
  t.add("city_style", city_style,
        "car: city (blocks of buildings), market (stalls of many textures on every sidewalk in front of the buildings: dense, "
        "cluttered, close) or open_field (grass of little contrast, sparse trees, posts, bales and sheds along the streets' lines)")
      .oneOf({"city", "market", "open_field"});
  t.add("city_repeated_blocks", city_repeated_blocks, "car: every block built alike (layout, heights, texture placement): a city whose places repeat, for false-loop tests");
  t.add("field_size_x_m", field_size_x_m, "uav: terrain size east").min(50);
  t.add("field_size_y_m", field_size_y_m, "uav: terrain size north").min(50);
  t.add("field_buildings", field_buildings, "uav: number of buildings").min(0);
  t.add("field_trees", field_trees, "uav: number of trees").min(0);
  t.add("field_texture", field_texture,
        "uav: grass (grass and soil patches, for low flights) or crops (farmland: cover varying at every scale, wheel "
        "tracks, patches and clumps, as survey photos from 100 m show)")
      .oneOf({"grass", "crops"});
  t.add("field_texels_per_m", field_texels_per_m, "uav: texels per metre of the field textures (12: detail for 40 m flights; about 4 for 100 m and more)").range(0.5, 200);
  t.add("orchard_rows", orchard_rows, "orchard: tree rows").range(2, 200);
  t.add("orchard_row_spacing_m", orchard_row_spacing_m, "orchard: distance between rows").min(2);
  t.add("orchard_tree_spacing_m", orchard_tree_spacing_m, "orchard: distance between trees").min(0.5);
  t.add("orchard_row_length_m", orchard_row_length_m, "orchard: row length").min(5);
  t.add("highway_length_m", highway_length_m, "highway: road length (the route drives all of it)").min(100);
  t.add("highway_road_width_m", highway_road_width_m, "highway: asphalt width").min(4);
  t.add("highway_post_spacing_m", highway_post_spacing_m, "highway: roadside posts on both edges, this far apart").min(2);
  t.add("highway_trees_per_km", highway_trees_per_km, "highway: trees 8-30 m from the road edge").min(0);
  t.add("highway_buildings_per_km", highway_buildings_per_km, "highway: buildings 50-300 m from the road").min(0);
  t.add("highway_hills_per_km", highway_hills_per_km, "highway: hills 150-450 m from the road").min(0);
  t.add("highway_max_bend_deg", highway_max_bend_deg, "highway: largest heading change between straights").range(0, 60);
  t.add("highway_bend_radius_m", highway_bend_radius_m, "highway: radius of the bends").min(20);
}

void SimRouteParams::describe(core::ParamTable& t) {
  t.add("type", type, "car: loop | random; uav: lawnmower; orchard: rows; highway: road").oneOf({"loop", "random", "lawnmower", "rows", "road"});
  t.add("laps", laps, "loop: laps around the block ring (revisits for loop closure)").range(1, 1000);
  t.add("loop_start_fraction", loop_start_fraction, "loop: start point along the ring (0..1)").range(0, 1);
  t.add("loop_clockwise", loop_clockwise, "loop: drive clockwise (a second agent in the other direction)");
  t.add("random_length_m", random_length_m, "random: route length").min(50);
  t.add("max_speed_m_s", max_speed_m_s, "top speed").min(0.1);
  t.add("max_turn_speed_m_s", max_turn_speed_m_s, "speed cap in turns").min(0.1);
  t.add("max_accel_m_s2", max_accel_m_s2, "longitudinal acceleration limit").min(0.05);
  t.add("max_lateral_accel_m_s2", max_lateral_accel_m_s2, "lateral acceleration limit in turns").min(0.05);
  t.add("turn_radius_m", turn_radius_m, "radius of corners").min(0.5);
  t.add("lane_offset_m", lane_offset_m, "car: drive this far right of the street centre").min(0);
  t.add("row_offset_m", row_offset_m, "orchard: shift the path between the rows north by this much (a second pass beside the first)").range(-2, 2);
  t.add("altitude_m", altitude_m, "uav: flight height above ground").min(2);
  t.add("line_spacing_m", line_spacing_m, "uav: distance between survey lines").min(2);
  t.add("fast_turns", fast_turns, "hard segments: intervals 'start_s+length_s' with 2.5x turn speed");
  t.add("attitude_sigma_deg", attitude_sigma_deg, "roll and pitch noise about the route's attitude (a fixed wing without gimbal; 0 = none; not with the IMU)").range(0, 45);
  t.add("heading_sigma_deg", heading_sigma_deg, "heading noise about the route's direction (crab angle, gusts; 0 = none; not with the IMU)").range(0, 45);
  t.add("attitude_period_s", attitude_period_s, "typical period of the attitude noise").min(0.5);
}

void SimRouteParams::checkConsistency(std::vector<std::string>& problems) const {
  checkIntervals(fast_turns, "fast_turns", problems);
}

void SimCameraParams::describe(core::ParamTable& t) {
  t.add("stereo", stereo, "stereo pair (true) or monocular (false)");
  t.add("label", label, "sensor label in the rawlog");
  t.add("width_px", width_px, "image width").range(32, 8192);
  t.add("height_px", height_px, "image height").range(32, 8192);
  t.add("fx_px", fx_px, "focal length x").min(1);
  t.add("fy_px", fy_px, "focal length y").min(1);
  t.add("cx_px", cx_px, "principal point x (0 = centre)").min(0);
  t.add("cy_px", cy_px, "principal point y (0 = centre)").min(0);
  t.add("k1", k1, "radial distortion k1 of the output images");
  t.add("k2", k2, "radial distortion k2");
  t.add("p1", p1, "tangential distortion p1");
  t.add("p2", p2, "tangential distortion p2");
  t.add("baseline_m", baseline_m, "stereo baseline").min(0.01);
  t.add("rate_hz", rate_hz, "frame rate").range(0.1, 200);
  t.add("mount_x_m", mount_x_m, "camera position on the vehicle (forward)");
  t.add("mount_y_m", mount_y_m, "camera position on the vehicle (left)");
  t.add("mount_z_m", mount_z_m, "camera position on the vehicle (up)");
  t.add("mount_pitch_down_deg", mount_pitch_down_deg, "camera tilt towards the ground").range(-90, 90);
  t.add("nadir", nadir, "camera looks straight down (UAV survey)");
  t.add("capture_distance_m", capture_distance_m, "photo survey: one photo every this many metres along the route instead of rate_hz (0 = by rate)").min(0);
  t.add("capture_jitter_m", capture_jitter_m, "photo survey: each capture distance varies by up to this much (irregular intervals)").min(0);
  t.add("drop_frames", drop_frames, "hard segments: intervals without frames");
  t.add("low_rate", low_rate, "hard segments: intervals keeping every 4th frame");
  t.add("stereo_as_two_images", stereo_as_two_images,
        "write the stereo pair as two CObservationImage labelled <label>_LEFT and <label>_RIGHT, as two rawlog-grabber "
        "cameras record it (run it with [sensors] stereo_left / stereo_right)");
  t.add("right_delay_ms", right_delay_ms, "two images: the right image's time stamp this much after the left one's").range(0, 100);
  t.add("calibration_in_log", calibration_in_log,
        "false leaves the images' calibration empty (as rawlog-grabber records them) and writes <stem>_calibration.ini "
        "(MRPT's TStereoCamera INI with prefix CAMERA_PARAMS, or a TCamera section CAMERA_PARAMS when monocular, as "
        "rawlog-edit --camera-params reads them) for "
        "[sensors] calibration_file");
  t.add("calibration_error_focal_percent", calibration_error_focal_percent,
        "the log's focal lengths are this many percent larger than the rendering camera's (calibration error)")
      .range(-20, 20);
  t.add("calibration_error_baseline_percent", calibration_error_baseline_percent,
        "the log's stereo baseline is this many percent larger than the rendering rig's (calibration error)")
      .range(-20, 20);
}

void SimPhotometryParams::describe(core::ParamTable& t) {
  t.add("exposure_variation", exposure_variation, "relative amplitude of slow exposure changes").range(0, 0.9);
  t.add("exposure_period_s", exposure_period_s, "period of the exposure changes").min(0.1);
  t.add("noise_sigma_dn", noise_sigma_dn, "Gaussian sensor noise in grey levels (0-255)").range(0, 50);
  t.add("sun_azimuth_deg", sun_azimuth_deg, "sun direction, clockwise from north").range(0, 360);
  t.add("sun_elevation_deg", sun_elevation_deg, "sun elevation").range(0, 90);
  t.add("ambient", ambient, "ambient share of the illumination").range(0, 1);
  t.add("motion_blur_samples", motion_blur_samples, "renders averaged over the exposure (0 = no blur)").range(0, 32);
  t.add("exposure_time_s", exposure_time_s, "exposure time for motion blur").range(0, 0.2);
  t.add("dark", dark, "hard segments: intervals rendered at 15% gain");
  t.add("low_texture", low_texture, "hard segments: intervals with 10% contrast (fog)");
}

void SimImuParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "write IMU observations");
  t.add("label", label, "sensor label");
  t.add("rate_hz", rate_hz, "sample rate").range(10, 2000);
  t.add("gyro_noise_density", gyro_noise_density, "gyro white noise [rad/s/sqrt(Hz)]").min(0);
  t.add("gyro_random_walk", gyro_random_walk, "gyro bias random walk [rad/s^2/sqrt(Hz)]").min(0);
  t.add("accel_noise_density", accel_noise_density, "accelerometer white noise [m/s^2/sqrt(Hz)]").min(0);
  t.add("accel_random_walk", accel_random_walk, "accelerometer bias random walk [m/s^3/sqrt(Hz)]").min(0);
  t.add("gravity_m_s2", gravity_m_s2, "gravity magnitude").range(9.7, 9.9);
}

void SimGpsParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "write GNSS observations");
  t.add("label", label, "sensor label");
  t.add("rate_hz", rate_hz, "fix rate").range(0.1, 50);
  t.add("fix_quality", fix_quality, "NMEA quality of good fixes (1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float)").range(1, 8);
  t.add("sigma_horizontal_m", sigma_horizontal_m, "horizontal noise per axis").min(0);
  t.add("sigma_vertical_m", sigma_vertical_m, "vertical noise").min(0);
  t.add("correlation_time_s", correlation_time_s, "Gauss-Markov correlation of the noise (0 = white)").min(0);
  t.add("hdop", hdop, "reported HDOP of good fixes").min(0.1);
  t.add("lever_x_m", lever_x_m, "antenna on the vehicle (forward)");
  t.add("lever_y_m", lever_y_m, "antenna on the vehicle (left)");
  t.add("lever_z_m", lever_z_m, "antenna on the vehicle (up)");
  t.add("outages", outages, "GPS-denied intervals (tunnels): quality-0 fixes");
  t.add("canyons", canyons, "street-canyon intervals: larger noise, HDOP and multipath jumps");
  t.add("canyon_sigma_factor", canyon_sigma_factor, "noise multiplier in canyons").min(1);
  t.add("canyon_hdop", canyon_hdop, "reported HDOP in canyons").min(0.1);
  t.add("canyon_jump_probability", canyon_jump_probability, "chance of a multipath jump per fix in canyons").range(0, 1);
  t.add("canyon_jump_m", canyon_jump_m, "size of a multipath jump").min(0);
}

void SimLidarParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "write LiDAR point clouds (CObservationPointCloud)");
  t.add("label", label, "sensor label");
  t.add("rate_hz", rate_hz, "scan rate").range(0.1, 50);
  t.add("beams", beams, "vertical channels").range(1, 256);
  t.add("elevation_min_deg", elevation_min_deg, "lowest beam").range(-40, 40);
  t.add("elevation_max_deg", elevation_max_deg, "highest beam").range(-40, 40);
  t.add("azimuth_steps", azimuth_steps, "points per channel and revolution").range(8, 8192);
  t.add("max_range_m", max_range_m, "longest range returned").min(1);
  t.add("range_noise_m", range_noise_m, "Gaussian range noise").min(0);
  t.add("mount_x_m", mount_x_m, "LiDAR on the vehicle (forward)");
  t.add("mount_y_m", mount_y_m, "LiDAR on the vehicle (left)");
  t.add("mount_z_m", mount_z_m, "LiDAR on the vehicle (up)");
  t.add("mount_yaw_deg", mount_yaw_deg, "LiDAR yaw on the vehicle").range(-180, 180);
}

void SimLidarParams::checkConsistency(std::vector<std::string>& problems) const {
  if (elevation_min_deg > elevation_max_deg) problems.push_back("elevation_min_deg must not exceed elevation_max_deg");
}

void SimStreetImagesParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "write <stem>_street_images/ with a CSV of lat/lon/heading");
  t.add("spacing_m", spacing_m, "distance along the route between images").min(0.5);
  t.add("sun_azimuth_deg", sun_azimuth_deg, "sun of the other time of day").range(0, 360);
  t.add("sun_elevation_deg", sun_elevation_deg, "sun elevation of the other time of day").range(0, 90);
  t.add("ambient", ambient, "ambient share of the other time of day").range(0, 1);
  t.add("gain", gain, "exposure gain of the other time of day").range(0.05, 3);
  t.add("lateral_offset_m", lateral_offset_m, "images taken this far left of the vehicle's path");
  t.add("jpeg_quality", jpeg_quality, "JPEG quality").range(10, 100);
}

void SimOdometryParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "write odometry with drift (CObservationOdometry and <stem>_odometry.tum)");
  t.add("label", label, "sensor label");
  t.add("rate_hz", rate_hz, "odometry rate").range(0.5, 200);
  t.add("scale_error_percent", scale_error_percent, "error of every distance travelled (2: 2 % too long)").range(-50, 50);
  t.add("yaw_rate_bias_deg_s", yaw_rate_bias_deg_s, "initial bias of the heading rate").range(-10, 10);
  t.add("yaw_rate_bias_walk_deg_s_sqrt_s", yaw_rate_bias_walk_deg_s_sqrt_s, "random walk of that bias").min(0);
  t.add("noise_m_sqrt_m", noise_m_sqrt_m, "white noise on each step's translation, per sqrt(metre) travelled").min(0);
  t.add("noise_yaw_deg_sqrt_s", noise_yaw_deg_sqrt_s, "white noise on each step's heading, per sqrt(second)").min(0);
}

void SimConfig::load(const core::IniDocument& doc) {
  odometry.loadAndValidate(doc);
  lidar.loadAndValidate(doc);
  street.loadAndValidate(doc);
  sim.loadAndValidate(doc);
  world.loadAndValidate(doc);
  route.loadAndValidate(doc);
  camera.loadAndValidate(doc);
  photometry.loadAndValidate(doc);
  imu.loadAndValidate(doc);
  gps.loadAndValidate(doc);
  for (const auto& [text, key] : std::vector<std::pair<std::string, std::string>>{
           {camera.drop_frames, "[sim_camera] drop_frames"}, {camera.low_rate, "[sim_camera] low_rate"},
           {photometry.dark, "[sim_photometry] dark"}, {photometry.low_texture, "[sim_photometry] low_texture"},
           {gps.outages, "[sim_gps] outages"}, {gps.canyons, "[sim_gps] canyons"}})
    parseIntervals(text, key);
}

}  // namespace orbis::sim
