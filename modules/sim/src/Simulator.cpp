#include "orbis/sim/Simulator.h"

#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/config/CConfigFileMemory.h>
#include <mrpt/img/TStereoCamera.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <mrpt/poses/CPose3DQuat.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>

#include "orbis/core/Error.h"
#include "orbis/io/PoseConversions.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"
#include "orbis/sim/Lidar.h"
#include "orbis/sim/SensorModels.h"

#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CObservationPointCloud.h>

namespace fs = std::filesystem;

namespace orbis::sim {
namespace {

CityLayout cityLayout(const SimWorldParams& w) {
  CityLayout L;
  L.blocks_x = w.city_blocks_x;
  L.blocks_y = w.city_blocks_y;
  L.block_m = w.city_block_m;
  L.street_width_m = w.city_street_width_m;
  L.building_height_min_m = w.city_building_height_min_m;
  L.building_height_max_m = std::max(w.city_building_height_min_m, w.city_building_height_max_m);
  L.facade_textures = w.city_facade_textures;
  L.repeated_blocks = w.city_repeated_blocks;
  L.style = w.city_style;
  return L;
}

HighwayLayout highwayLayout(const SimWorldParams& w) {
  HighwayLayout L;
  L.length_m = w.highway_length_m;
  L.road_width_m = w.highway_road_width_m;
  L.post_spacing_m = w.highway_post_spacing_m;
  L.trees_per_km = w.highway_trees_per_km;
  L.buildings_per_km = w.highway_buildings_per_km;
  L.hills_per_km = w.highway_hills_per_km;
  L.max_bend_deg = w.highway_max_bend_deg;
  L.bend_radius_m = w.highway_bend_radius_m;
  return L;
}

uint64_t worldSeed(const SimConfig& c) { return static_cast<uint64_t>(c.sim.seed) * 1000003ULL + 17; }

}  // namespace

World buildWorld(const SimConfig& c) {
  const uint64_t seed = worldSeed(c);
  if (c.sim.scenario == "highway") return makeHighwayWorld(highwayLayout(c.world), seed, c.sim.texture_size_px);
  if (c.sim.scenario == "car") return makeCityWorld(cityLayout(c.world), seed, c.sim.texture_size_px);
  if (c.sim.scenario == "uav") {
    FieldLayout L;
    L.size_x_m = c.world.field_size_x_m;
    L.size_y_m = c.world.field_size_y_m;
    L.buildings = c.world.field_buildings;
    L.trees = c.world.field_trees;
    L.texels_per_m = c.world.field_texels_per_m;
    L.crops = c.world.field_texture == "crops";
    return makeUavWorld(L, seed, c.sim.texture_size_px);
  }
  OrchardLayout L;
  L.rows = c.world.orchard_rows;
  L.row_spacing_m = c.world.orchard_row_spacing_m;
  L.tree_spacing_m = c.world.orchard_tree_spacing_m;
  L.row_length_m = c.world.orchard_row_length_m;
  return makeOrchardWorld(L, seed, c.sim.texture_size_px);
}

Route buildRoute(const SimConfig& c) {
  const auto& r = c.route;
  SpeedLimits limits;
  limits.max_speed_m_s = r.max_speed_m_s;
  limits.max_turn_speed_m_s = r.max_turn_speed_m_s;
  limits.max_accel_m_s2 = r.max_accel_m_s2;
  limits.max_lateral_accel_m_s2 = r.max_lateral_accel_m_s2;
  for (const auto& w : parseIntervals(r.fast_turns, "[sim_route] fast_turns"))
    limits.fast_windows_s.emplace_back(w.start_s, w.start_s + w.length_s);
  std::vector<Eigen::Vector2d> wp;
  double z = 0;
  if (c.sim.scenario == "car") {
    if (r.type != "loop" && r.type != "random")
      throw core::ConfigError("[sim_route] type = " + r.type + ": the car scenario drives 'loop' or 'random'");
    const CityLayout L = cityLayout(c.world);
    const double x0 = L.streetCoordinate(0), x1 = L.streetCoordinate(L.blocks_x);
    const double y0 = L.streetCoordinate(0), y1 = L.streetCoordinate(L.blocks_y);
    if (r.type == "loop") {
      // Around the ring of outer streets, from a point at loop_start_fraction of its length.
      std::vector<Eigen::Vector2d> ring{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
      if (r.loop_clockwise) std::reverse(ring.begin() + 1, ring.end());
      const double perimeter = 2 * ((x1 - x0) + (y1 - y0));
      double d = r.loop_start_fraction * perimeter;
      size_t edge = 0;
      while (edge < 3 && d > (ring[(edge + 1) % 4] - ring[edge]).norm()) {
        d -= (ring[(edge + 1) % 4] - ring[edge]).norm();
        ++edge;
      }
      const Eigen::Vector2d start = ring[edge] + d * (ring[(edge + 1) % 4] - ring[edge]).normalized();
      wp.push_back(start);
      for (int lap = 0; lap < r.laps; ++lap) {
        for (size_t k = 1; k <= 4; ++k) wp.push_back(ring[(edge + k) % 4]);
        wp.push_back(start);
      }
    } else {
      Random rng(static_cast<uint64_t>(c.sim.seed) * 7919 + 3);
      int ix = 0, iy = 0, dx = 1, dy = 0;
      double len = 0;
      const double pitch = L.block_m + L.street_width_m;
      wp.push_back({L.streetCoordinate(0), L.streetCoordinate(0)});
      while (len < r.random_length_m) {
        // Choose among straight, left, right (never a U-turn), staying on the grid.
        std::vector<std::pair<int, int>> options;
        for (auto [ndx, ndy] : {std::pair{dx, dy}, std::pair{-dy, dx}, std::pair{dy, -dx}}) {
          const int nx = ix + ndx, ny = iy + ndy;
          if (nx >= 0 && nx <= L.blocks_x && ny >= 0 && ny <= L.blocks_y) options.push_back({ndx, ndy});
        }
        if (options.empty()) options.push_back({-dx, -dy});
        const auto [ndx, ndy] = options[static_cast<size_t>(rng.uniformInt(0, static_cast<int>(options.size()) - 1))];
        dx = ndx, dy = ndy;
        ix += dx, iy += dy;
        wp.push_back({L.streetCoordinate(ix), L.streetCoordinate(iy)});
        len += pitch;
      }
    }
    wp = offsetPolyline(wp, r.lane_offset_m);
  } else if (c.sim.scenario == "highway") {
    if (r.type != "road") throw core::ConfigError("[sim_route] type = " + r.type + ": the highway scenario drives 'road'");
    // The centre line up to the asked length, in the right-hand lane.
    const auto line = highwayCentreLine(highwayLayout(c.world), worldSeed(c));
    double len = 0;
    wp.push_back(line[0]);
    for (size_t i = 1; i < line.size() && len < c.world.highway_length_m; ++i) {
      const double seg = (line[i] - line[i - 1]).norm();
      const double take = std::min(seg, c.world.highway_length_m - len);
      wp.push_back(line[i - 1] + take * (line[i] - line[i - 1]) / seg);
      len += take;
    }
    wp = offsetPolyline(wp, r.lane_offset_m);
  } else if (c.sim.scenario == "uav") {
    z = r.altitude_m;
    // Lines far enough inside the terrain that the camera never sees past its edge.
    const double margin = std::max(30.0, 0.75 * r.altitude_m);
    const double hx = c.world.field_size_x_m / 2 - margin, hy = c.world.field_size_y_m / 2 - margin;
    if (hx <= 0 || hy <= 0)
      throw core::ConfigError("[sim_world] field_size_x_m / field_size_y_m: the terrain is too small for survey lines " +
                              std::to_string(margin) + " m inside its edges at altitude_m = " + std::to_string(r.altitude_m));
    bool east = true;
    for (double y = -hy; y <= hy + 1e-9; y += r.line_spacing_m) {
      wp.push_back({east ? -hx : hx, y});
      wp.push_back({east ? hx : -hx, y});
      east = !east;
    }
  } else {
    z = 0;
    const double spacing = c.world.orchard_row_spacing_m;
    bool east = true;
    for (int row = 0; row + 1 < c.world.orchard_rows; ++row) {
      const double y = (row + 0.5) * spacing + r.row_offset_m;
      wp.push_back({east ? -8.0 : c.world.orchard_row_length_m + 8, y});
      wp.push_back({east ? c.world.orchard_row_length_m + 8 : -8.0, y});
      east = !east;
    }
  }
  const double radius = c.sim.scenario == "orchard"   ? c.world.orchard_row_spacing_m / 2
                        : c.sim.scenario == "uav"     ? r.line_spacing_m / 2
                        : c.sim.scenario == "highway" ? c.world.highway_bend_radius_m
                                                      : r.turn_radius_m;
  return Route(wp, z, radius, limits);
}

Eigen::Isometry3d cameraMount(const SimCameraParams& p) {
  Eigen::Matrix3d R;
  if (p.nadir) {
    R.col(0) = Eigen::Vector3d(0, -1, 0);
    R.col(1) = Eigen::Vector3d(-1, 0, 0);
    R.col(2) = Eigen::Vector3d(0, 0, -1);
  } else {
    const double a = p.mount_pitch_down_deg * M_PI / 180;
    R.col(0) = Eigen::Vector3d(0, -1, 0);
    R.col(1) = Eigen::Vector3d(-std::sin(a), 0, -std::cos(a));
    R.col(2) = Eigen::Vector3d(std::cos(a), 0, -std::sin(a));
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(p.mount_x_m, p.mount_y_m, p.mount_z_m);
  return T;
}

CameraModel cameraModel(const SimCameraParams& p) {
  CameraModel c;
  c.width = p.width_px;
  c.height = p.height_px;
  c.fx = p.fx_px;
  c.fy = p.fy_px;
  c.cx = p.cx_px > 0 ? p.cx_px : (p.width_px - 1) / 2.0;
  c.cy = p.cy_px > 0 ? p.cy_px : (p.height_px - 1) / 2.0;
  c.k1 = p.k1, c.k2 = p.k2, c.p1 = p.p1, c.p2 = p.p2;
  return c;
}

Lighting lighting(const SimPhotometryParams& p) {
  Lighting l;
  const double az = p.sun_azimuth_deg * M_PI / 180, el = p.sun_elevation_deg * M_PI / 180;
  l.sun_direction = Eigen::Vector3d(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
  l.ambient = p.ambient;
  return l;
}

cv::Mat exposeImage(const cv::Mat& radiance, double gain, double contrast, double noise, Random& rng) {
  cv::Mat out(radiance.rows, radiance.cols, CV_8U);
  for (int r = 0; r < radiance.rows; ++r) {
    const float* in = radiance.ptr<float>(r);
    uint8_t* o = out.ptr<uint8_t>(r);
    for (int c = 0; c < radiance.cols; ++c) {
      const double v = 255.0 * gain * (0.5 + contrast * (in[c] - 0.5)) + (noise > 0 ? rng.gaussian(noise) : 0.0);
      o[c] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return out;
}

namespace {
std::string stemOf(const std::string& rawlog) {
  fs::path p(rawlog);
  std::string name = p.filename().string();
  if (name.size() > 7 && name.substr(name.size() - 7) == ".rawlog") name = name.substr(0, name.size() - 7);
  return (p.parent_path() / name).string();
}

void writeGrid(const World& w, const std::string& stem, std::vector<std::string>& files) {
  const double res = 0.2;
  const int cols = static_cast<int>(std::ceil((w.max_x - w.min_x) / res));
  const int rows = static_cast<int>(std::ceil((w.max_y - w.min_y) / res));
  cv::Mat img(rows, cols, CV_8U, cv::Scalar(254));
  for (const auto& f : w.footprints) {
    // Row 0 of a map_server image is the top (largest y).
    const int c0 = static_cast<int>(std::floor((f.x0 - w.min_x) / res)), c1 = static_cast<int>(std::ceil((f.x1 - w.min_x) / res));
    const int r0 = rows - static_cast<int>(std::ceil((f.y1 - w.min_y) / res)), r1 = rows - static_cast<int>(std::floor((f.y0 - w.min_y) / res));
    cv::rectangle(img, cv::Rect(cv::Point(std::max(0, c0), std::max(0, r0)), cv::Point(std::min(cols, c1), std::min(rows, r1))),
                  cv::Scalar(0), cv::FILLED);
  }
  const std::string pgm = stem + "_grid.pgm";
  if (!cv::imwrite(pgm, img)) throw core::Error(pgm + ": cannot write");
  std::ofstream yaml(stem + "_grid.yaml");
  yaml << "image: " << fs::path(pgm).filename().string() << "\nresolution: " << res << "\norigin: [" << w.min_x << ", "
       << w.min_y << ", 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
  files.push_back(pgm);
  files.push_back(stem + "_grid.yaml");
}
}  // namespace

namespace {
/** Images along the route every spacing_m, under another sun, ambient and exposure, slightly
 * off the vehicle's path: the geo-tagged input of an appearance map. */
void writeStreetImages(const SimConfig& c, const World& world, const Route& route, double duration,
                       const CameraModel& cam, const std::string& stem, std::vector<std::string>& files) {
  const fs::path dir = stem + "_street_images";
  fs::create_directories(dir);
  const Renderer renderer(world, cam);
  SimPhotometryParams other = c.photometry;
  other.sun_azimuth_deg = c.street.sun_azimuth_deg;
  other.sun_elevation_deg = c.street.sun_elevation_deg;
  other.ambient = c.street.ambient;
  const Lighting light = lighting(other);
  const io::LocalEnuFrame frame(c.sim.origin_latitude_deg, c.sim.origin_longitude_deg, c.sim.origin_altitude_m);
  const Eigen::Isometry3d T_body_cam = cameraMount(c.camera);
  std::ofstream csv(dir / "street_images.csv");
  csv << "file,latitude_deg,longitude_deg,altitude_m,heading_deg,true_east_m,true_north_m,true_up_m\n";
  const double end_s = route.at(duration).s;
  size_t n = 0;
  double t = 0;
  for (double s = 0; s <= end_s; s += c.street.spacing_m) {
    while (t < duration && route.at(t).s < s) t += 0.01;
    KinematicState k = route.at(t);
    Eigen::Isometry3d T_wb = k.pose();
    T_wb.translation() += T_wb.linear() * Eigen::Vector3d(0, c.street.lateral_offset_m, 0);
    const Eigen::Isometry3d T_wc = T_wb * T_body_cam;
    RenderResult rr;
    renderer.render(T_wc, light, rr);
    Random rng = Random::derived(static_cast<uint64_t>(c.sim.seed), 0x5555, n);
    const cv::Mat img = exposeImage(rr.radiance, c.street.gain, 1.0, c.photometry.noise_sigma_dn, rng);
    char name[32];
    std::snprintf(name, sizeof(name), "%05zu.jpg", n);
    if (!cv::imwrite((dir / name).string(), img, {cv::IMWRITE_JPEG_QUALITY, c.street.jpeg_quality}))
      throw core::Error((dir / name).string() + ": cannot write");
    const Eigen::Vector3d p = T_wc.translation();
    const Eigen::Vector3d geo = frame.toGeodetic(p);
    const Eigen::Vector3d forward = T_wc.linear().col(2);
    double heading = std::atan2(forward.x(), forward.y()) * 180 / M_PI;  // clockwise from north
    if (heading < 0) heading += 360;
    char line[256];
    std::snprintf(line, sizeof(line), "%s,%.9f,%.9f,%.3f,%.2f,%.3f,%.3f,%.3f\n", name, geo.x(), geo.y(), geo.z(), heading,
                  p.x(), p.y(), p.z());
    csv << line;
    ++n;
  }
  files.push_back((dir / "street_images.csv").string());
}
}  // namespace

namespace {
/** Smooth attitude noise: per axis a sum of three sinusoids with periods around `period_s` and
 * random phases (stateless, so any time can be asked in any order), scaled to `sigma` rad. */
class AttitudeNoise {
 public:
  AttitudeNoise(const SimRouteParams& r, uint64_t seed) {
    Random rng = Random::derived(seed, 0x6666, 0);
    const double sig[3] = {r.attitude_sigma_deg, r.attitude_sigma_deg, r.heading_sigma_deg};
    for (int a = 0; a < 3; ++a) {
      sigma_[a] = sig[a] * M_PI / 180;
      for (int k = 0; k < 3; ++k) {
        omega_[a][k] = 2 * M_PI / (r.attitude_period_s * rng.uniform(0.4, 1.6));
        phase_[a][k] = rng.uniform(0, 2 * M_PI);
      }
    }
  }
  bool active() const { return sigma_[0] > 0 || sigma_[2] > 0; }
  void apply(double t, KinematicState& k) const {
    double v[3];
    for (int a = 0; a < 3; ++a) {
      double sum = 0;
      for (int i = 0; i < 3; ++i) sum += std::sin(omega_[a][i] * t + phase_[a][i]);
      v[a] = sigma_[a] * std::sqrt(2.0 / 3.0) * sum;  // a sinusoid's variance is 1/2
    }
    k.roll += v[0], k.pitch += v[1], k.yaw += v[2];
  }

 private:
  double sigma_[3] = {0, 0, 0}, omega_[3][3] = {}, phase_[3][3] = {};
};

/** Photo times of a survey: when the route has covered each next capture distance (+- jitter). */
std::vector<double> captureTimes(const SimCameraParams& cam, const Route& route, double duration, uint64_t seed) {
  std::vector<double> times;
  Random rng = Random::derived(seed, 0x7777, 0);
  const double end_s = route.at(duration).s;
  for (double s = 0; s <= end_s + 1e-9;) {
    double lo = 0, hi = duration;  // route.at(t).s grows with t
    for (int i = 0; i < 60 && s > 0; ++i) {
      const double mid = 0.5 * (lo + hi);
      (route.at(mid).s < s ? lo : hi) = mid;
    }
    const double t = s > 0 ? hi : 0.0;
    if (!times.empty() && t <= times.back()) break;  // the route stopped
    times.push_back(t);
    s += std::max(0.5, cam.capture_distance_m + (cam.capture_jitter_m > 0 ? rng.uniform(-cam.capture_jitter_m, cam.capture_jitter_m) : 0.0));
  }
  return times;
}
}  // namespace

namespace {

/** Odometry with drift ([sim_odometry]): each step is the true motion between two samples in the
 * vehicle frame with its distance scaled by (1 + scale error), white noise on translation and
 * heading, and a heading-rate bias that walks; the steps are chained from the identity (the
 * odometry's own frame is the vehicle's first pose). */
class OdometryModel {
 public:
  OdometryModel(const SimOdometryParams& p, uint64_t seed)
      : p_(p), rng_(Random::derived(seed, 0x0D0D, 0)), bias_rad_s_(p.yaw_rate_bias_deg_s * M_PI / 180) {}
  Eigen::Isometry3d step(const Eigen::Isometry3d& T_world_body, double dt) {
    if (first_) {
      first_ = false;
      previous_ = T_world_body;
      return pose_;
    }
    const Eigen::Isometry3d d = previous_.inverse() * T_world_body;
    previous_ = T_world_body;
    const double dist = d.translation().norm();
    Eigen::Vector3d t = d.translation() * (1 + 0.01 * p_.scale_error_percent);
    const double sigma_t = p_.noise_m_sqrt_m * std::sqrt(dist);
    t += Eigen::Vector3d(rng_.gaussian(sigma_t), rng_.gaussian(sigma_t), rng_.gaussian(sigma_t));
    bias_rad_s_ += rng_.gaussian(p_.yaw_rate_bias_walk_deg_s_sqrt_s * M_PI / 180 * std::sqrt(dt));
    const double yaw = bias_rad_s_ * dt + rng_.gaussian(p_.noise_yaw_deg_sqrt_s * M_PI / 180 * std::sqrt(dt));
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    step.linear() = d.linear() * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    step.translation() = t;
    pose_ = pose_ * step;
    return pose_;
  }

 private:
  SimOdometryParams p_;
  Random rng_;
  double bias_rad_s_;
  bool first_ = true;
  Eigen::Isometry3d previous_ = Eigen::Isometry3d::Identity(), pose_ = Eigen::Isometry3d::Identity();
};

}  // namespace

SimResult simulate(const SimConfig& c, const std::string& out_rawlog, const std::function<void(double)>& progress,
                   const std::atomic<bool>* stop) {
  const uint64_t seed = static_cast<uint64_t>(c.sim.seed);
  const AttitudeNoise attitude(c.route, seed);
  if (attitude.active() && c.imu.enabled)
    throw core::ConfigError("[sim_route] attitude_sigma_deg / heading_sigma_deg: the simulated IMU does not measure attitude "
                            "noise; set [sim_imu] enabled = false (a photo survey without IMU)");
  const World world = buildWorld(c);
  const Route route = buildRoute(c);
  const double duration = c.sim.duration_s > 0 ? std::min(c.sim.duration_s, route.duration()) : route.duration();
  // The vehicle's state at t: the route's, with the attitude noise.
  auto stateAt = [&](double t) {
    KinematicState k = route.at(t);
    if (attitude.active()) attitude.apply(t, k);
    return k;
  };
  const std::vector<double> captures =
      c.camera.capture_distance_m > 0 ? captureTimes(c.camera, route, duration, seed) : std::vector<double>{};
  const CameraModel cam = cameraModel(c.camera);
  const Renderer renderer(world, cam);
  const Lighting light = lighting(c.photometry);
  const Eigen::Isometry3d T_body_left = cameraMount(c.camera);
  Eigen::Isometry3d T_left_right = Eigen::Isometry3d::Identity();
  T_left_right.translation() = Eigen::Vector3d(c.camera.baseline_m, 0, 0);
  // What the log states (a calibration error, if asked) and what renders.
  Eigen::Isometry3d T_left_right_stated = T_left_right;
  T_left_right_stated.translation().x() *= 1 + c.camera.calibration_error_baseline_percent / 100;
  const double focal_stated = 1 + c.camera.calibration_error_focal_percent / 100;
  const io::LocalEnuFrame frame(c.sim.origin_latitude_deg, c.sim.origin_longitude_deg, c.sim.origin_altitude_m);
  const auto drops = parseIntervals(c.camera.drop_frames, "[sim_camera] drop_frames");
  const auto low_rate = parseIntervals(c.camera.low_rate, "[sim_camera] low_rate");
  const auto dark = parseIntervals(c.photometry.dark, "[sim_photometry] dark");
  const auto foggy = parseIntervals(c.photometry.low_texture, "[sim_photometry] low_texture");

  SimResult result;
  result.rawlog = out_rawlog;
  result.duration_s = duration;
  result.route_length_m = route.at(duration).s;
  const std::string stem = stemOf(out_rawlog);
  io::RawlogWriter writer(out_rawlog);
  const std::string images_dir = writer.imagesDir();

  mrpt::img::TCamera tcam;
  tcam.ncols = static_cast<uint32_t>(cam.width);
  tcam.nrows = static_cast<uint32_t>(cam.height);
  tcam.setIntrinsicParamsFromValues(cam.fx * focal_stated, cam.fy * focal_stated, cam.cx, cam.cy);
  if (cam.distorted()) tcam.setDistortionPlumbBob(cam.k1, cam.k2, cam.p1, cam.p2);

  ImuModel imu(c.imu, seed);
  GpsModel gps(c.gps, frame, seed);
  const double t0 = c.sim.start_time_s;
  const double cam_dt = 1.0 / c.camera.rate_hz, imu_dt = 1.0 / c.imu.rate_hz, gps_dt = 1.0 / c.gps.rate_hz;
  size_t cam_k = 0, imu_k = 0, gps_k = 0, lidar_k = 0;
  std::unique_ptr<LidarModel> lidar;
  if (c.lidar.enabled) lidar = std::make_unique<LidarModel>(world, c.lidar);
  const double lidar_dt = 1.0 / c.lidar.rate_hz;
  OdometryModel odometry(c.odometry, seed);
  const double odo_dt = 1.0 / c.odometry.rate_hz;
  size_t odo_k = 0;
  io::Trajectory odometry_poses;
  io::Trajectory gt_camera, gt_body;
  std::ofstream gps_truth(stem + "_gps_truth.csv");
  gps_truth << "time_s,true_latitude_deg,true_longitude_deg,true_altitude_m,true_east_m,true_north_m,true_up_m,"
               "fix_quality,reported_east_m,reported_north_m,reported_up_m,hdop,outage,canyon,jump\n";
  double last_progress = -1;

  auto renderAt = [&](double t, const Eigen::Isometry3d& T_body_cam, Random& rng, double gain, double contrast) {
    RenderResult rr;
    const int samples = std::max(1, c.photometry.motion_blur_samples);
    cv::Mat acc;
    for (int s = 0; s < samples; ++s) {
      const double ts = samples == 1 ? t : t - c.photometry.exposure_time_s * (0.5 - (s + 0.5) / samples);
      renderer.render(stateAt(ts).pose() * T_body_cam, light, rr);
      if (s == 0)
        acc = rr.radiance.clone();
      else
        acc += rr.radiance;
    }
    if (samples > 1) acc /= samples;
    return exposeImage(acc, gain, contrast, c.photometry.noise_sigma_dn, rng);
  };

  while (true) {
    const double tc = captures.empty() ? cam_k * cam_dt : cam_k < captures.size() ? captures[cam_k] : 1e300;
    const double ti = c.imu.enabled ? imu_k * imu_dt : 1e300, tg = c.gps.enabled ? gps_k * gps_dt : 1e300;
    const double tl = lidar ? lidar_k * lidar_dt : 1e300;
    const double to = c.odometry.enabled ? odo_k * odo_dt : 1e300;
    const double t = std::min({tc, ti, tg, tl, to});
    if (t > duration + 1e-9) break;
    if (stop && stop->load()) {
      result.interrupted = true;
      result.duration_s = t;
      result.route_length_m = route.at(t).s;
      break;
    }
    const KinematicState k = stateAt(t);
    if (ti <= t) {
      const auto s = imu.sample(t, k, imu_k == 0 ? 0.0 : imu_dt);
      mrpt::obs::CObservationIMU obs;
      obs.sensorLabel = c.imu.label;
      obs.timestamp = io::fromUnixSeconds(t0 + t);
      using namespace mrpt::obs;
      obs.set(IMU_WX, s.gyro.x());
      obs.set(IMU_WY, s.gyro.y());
      obs.set(IMU_WZ, s.gyro.z());
      obs.set(IMU_X_ACC, s.accel.x());
      obs.set(IMU_Y_ACC, s.accel.y());
      obs.set(IMU_Z_ACC, s.accel.z());
      writer.write(obs);
      ++imu_k;
      ++result.imu_samples;
      continue;
    }
    if (tg <= t) {
      const auto s = gps.sample(t, t0 + t, k, gps_dt);
      auto obs = io::makeGpsObservation(s.fix, c.gps.label);
      obs->sensorPose = mrpt::poses::CPose3D(c.gps.lever_x_m, c.gps.lever_y_m, c.gps.lever_z_m, 0, 0, 0);
      writer.write(*obs);
      const Eigen::Vector3d geo = frame.toGeodetic(s.true_enu);
      char line[512];
      std::snprintf(line, sizeof(line), "%.6f,%.9f,%.9f,%.4f,%.4f,%.4f,%.4f,%d,%.4f,%.4f,%.4f,%.2f,%d,%d,%d\n", t0 + t,
                    geo.x(), geo.y(), geo.z(), s.true_enu.x(), s.true_enu.y(), s.true_enu.z(), s.fix.fix_quality,
                    s.reported_enu.x(), s.reported_enu.y(), s.reported_enu.z(), s.fix.hdop, s.outage, s.canyon, s.jump);
      gps_truth << line;
      ++gps_k;
      ++result.gps_fixes;
      continue;
    }
    if (to <= t) {
      const Eigen::Isometry3d T = odometry.step(k.pose(), odo_k == 0 ? 0.0 : odo_dt);
      mrpt::obs::CObservationOdometry obs;
      obs.sensorLabel = c.odometry.label;
      obs.timestamp = io::fromUnixSeconds(t0 + t);
      obs.odometry = mrpt::poses::CPose2D(T.translation().x(), T.translation().y(), std::atan2(T.linear()(1, 0), T.linear()(0, 0)));
      writer.write(obs);
      odometry_poses.push_back({io::toUnixSeconds(obs.timestamp), T});
      ++odo_k;
      ++result.odometry_samples;
      continue;
    }
    if (tl <= t) {
      Random rng = Random::derived(seed, 0x4444, lidar_k);
      const auto pts = lidar->scan(k.pose() * lidar->mount(), rng);
      auto map = mrpt::maps::CSimplePointsMap::Create();
      map->reserve(pts.size());
      for (const auto& q : pts) map->insertPointFast(q.x(), q.y(), q.z());
      mrpt::obs::CObservationPointCloud obs;
      obs.sensorLabel = c.lidar.label;
      obs.timestamp = io::fromUnixSeconds(t0 + t);
      obs.sensorPose = io::toMrptPose(lidar->mount());
      obs.pointcloud = map;
      writer.write(obs);
      ++lidar_k;
      ++result.lidar_scans;
      continue;
    }
    // Camera frame.
    const size_t index = cam_k++;
    if (inAny(drops, t) || (inAny(low_rate, t) && index % 4 != 0)) continue;
    const double gain = (1 + c.photometry.exposure_variation * std::sin(2 * M_PI * t / c.photometry.exposure_period_s)) *
                        (inAny(dark, t) ? 0.15 : 1.0);
    const double contrast = inAny(foggy, t) ? 0.1 : 1.0;
    const Eigen::Isometry3d T_world_left = k.pose() * T_body_left;
    char name[64];
    std::snprintf(name, sizeof(name), "%06zu", index);
    const std::vector<int> png{cv::IMWRITE_PNG_COMPRESSION, c.sim.png_compression};
    const mrpt::Clock::time_point stamp = io::fromUnixSeconds(t0 + t);
    if (c.camera.stereo) {
      Random rng_l = Random::derived(seed, 0x3333, 2 * index), rng_r = Random::derived(seed, 0x3333, 2 * index + 1);
      auto right_future = std::async(std::launch::async, [&] { return renderAt(t, T_body_left * T_left_right, rng_r, gain, contrast); });
      const cv::Mat left = renderAt(t, T_body_left, rng_l, gain, contrast);
      const cv::Mat right = right_future.get();
      const std::string ln = std::string(name) + "_left.png", rn = std::string(name) + "_right.png";
      if (!cv::imwrite((fs::path(images_dir) / ln).string(), left, png) || !cv::imwrite((fs::path(images_dir) / rn).string(), right, png))
        throw core::Error(images_dir + ": cannot write images");
      if (c.camera.stereo_as_two_images) {
        mrpt::obs::CObservationImage l, r;
        l.sensorLabel = c.camera.label + "_LEFT";
        r.sensorLabel = c.camera.label + "_RIGHT";
        l.timestamp = stamp;
        r.timestamp = io::fromUnixSeconds(t0 + t + 1e-3 * c.camera.right_delay_ms);
        l.image.setExternalStorage(ln);
        r.image.setExternalStorage(rn);
        if (c.camera.calibration_in_log) l.cameraParams = r.cameraParams = tcam;
        l.cameraPose = io::toMrptPose(T_body_left);
        r.cameraPose = io::toMrptPose(T_body_left * T_left_right_stated);
        writer.write(l);
        writer.write(r);
      } else {
      mrpt::obs::CObservationStereoImages obs;
      obs.sensorLabel = c.camera.label;
      obs.timestamp = stamp;
      obs.imageLeft.setExternalStorage(ln);
      obs.imageRight.setExternalStorage(rn);
      obs.hasImageRight = true;
      if (c.camera.calibration_in_log) obs.leftCamera = obs.rightCamera = tcam;
      obs.cameraPose = mrpt::poses::CPose3DQuat(io::toMrptPose(T_body_left));
      obs.rightCameraPose = mrpt::poses::CPose3DQuat(io::toMrptPose(T_left_right_stated));
      writer.write(obs);
      }
    } else {
      Random rng = Random::derived(seed, 0x3333, 2 * index);
      const cv::Mat img = renderAt(t, T_body_left, rng, gain, contrast);
      const std::string n = std::string(name) + ".png";
      if (!cv::imwrite((fs::path(images_dir) / n).string(), img, png)) throw core::Error(images_dir + ": cannot write images");
      mrpt::obs::CObservationImage obs;
      obs.sensorLabel = c.camera.label;
      obs.timestamp = stamp;
      obs.image.setExternalStorage(n);
      if (c.camera.calibration_in_log) obs.cameraParams = tcam;
      obs.cameraPose = io::toMrptPose(T_body_left);
      writer.write(obs);
    }
    ++result.frames;
    const double ts = io::toUnixSeconds(stamp);
    gt_camera.push_back({ts, T_world_left});
    gt_body.push_back({ts, k.pose()});
    if (progress && t / duration - last_progress >= 0.01) {
      last_progress = t / duration;
      progress(last_progress);
    }
  }
  writer.close();
  io::writeTum(stem + "_gt_camera.tum", gt_camera);
  io::writeTum(stem + "_gt_body.tum", gt_body);
  if (c.odometry.enabled) io::writeTum(stem + "_odometry.tum", odometry_poses);
  {
    std::ofstream origin(stem + "_origin.txt");
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%.9f %.9f %.4f\n", c.sim.origin_latitude_deg, c.sim.origin_longitude_deg, c.sim.origin_altitude_m);
    origin << "# latitude_deg longitude_deg altitude_m of the ENU origin (x east, y north, z up)\n" << buf;
  }
  result.files = {stem + "_gt_camera.tum", stem + "_gt_body.tum", stem + "_gps_truth.csv", stem + "_origin.txt"};
  if (c.odometry.enabled) result.files.push_back(stem + "_odometry.tum");
  if (!c.camera.calibration_in_log) {
    // The calibration as a calibration tool saves it, for [sensors] calibration_file.
    mrpt::config::CConfigFileMemory cfg;
    if (c.camera.stereo) {
      mrpt::img::TStereoCamera calib;
      calib.leftCamera = calib.rightCamera = tcam;
      calib.rightCameraPose = mrpt::math::TPose3DQuat(mrpt::poses::CPose3DQuat(io::toMrptPose(T_left_right_stated)).asTPose());
      calib.saveToConfigFile("CAMERA_PARAMS", cfg);
    } else {
      tcam.saveToConfigFile("CAMERA_PARAMS", cfg);
    }
    const std::string file = stem + "_calibration.ini";
    std::ofstream f(file);
    f << "# Calibration of the camera " << c.camera.label << " of " << fs::path(stem).filename().string() << ".rawlog (MRPT's "
      << (c.camera.stereo ? "TStereoCamera" : "TCamera") << " format)\n"
      << cfg.getContent();
    if (!f) throw core::Error(file + ": cannot write");
    result.files.push_back(file);
  }
  writeGrid(world, stem, result.files);
  if (result.interrupted) return result;  // the street images of the whole route are not wanted then
  if (c.street.enabled) writeStreetImages(c, world, route, duration, cam, stem, result.files);
  if (progress) progress(1.0);
  return result;
}

}  // namespace orbis::sim
