// The simulator's outputs against their ground truth: stereo ORB disparities, IMU integration,
// GNSS error statistics, determinism.
#include <gtest/gtest.h>
#include <unistd.h>

#include <opencv2/features2d.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "orbis/io/Rawlog.h"
#include "orbis/sim/SensorModels.h"
#include "orbis/sim/Simulator.h"

using namespace orbis;
using namespace orbis::sim;
namespace fs = std::filesystem;

namespace {
SimConfig carConfig() {
  SimConfig c;
  c.sim.texture_size_px = 512;
  return c;
}
}  // namespace

TEST(Stereo, OrbMatchesHaveGroundTruthDisparity) {
  const SimConfig c = carConfig();
  const World world = buildWorld(c);
  const Route route = buildRoute(c);
  const CameraModel cam = cameraModel(c.camera);
  const Renderer renderer(world, cam);
  const Lighting light = lighting(c.photometry);
  const Eigen::Isometry3d T_body_left = cameraMount(c.camera);
  Eigen::Isometry3d T_lr = Eigen::Isometry3d::Identity();
  T_lr.translation().x() = c.camera.baseline_m;
  size_t total = 0, within_1px = 0;
  std::vector<double> errors;
  for (double t : {5.0, 20.0, 40.0}) {
    const Eigen::Isometry3d T_wl = route.at(t).pose() * T_body_left;
    RenderResult L, R;
    renderer.render(T_wl, light, L);
    renderer.render(T_wl * T_lr, light, R);
    Random rng(1);
    const cv::Mat left = exposeImage(L.radiance, 1.0, 1.0, 2.0, rng), right = exposeImage(R.radiance, 1.0, 1.0, 2.0, rng);
    auto orb = cv::ORB::create(2000);
    std::vector<cv::KeyPoint> kl, kr;
    cv::Mat dl, dr;
    orb->detectAndCompute(left, cv::noArray(), kl, dl);
    orb->detectAndCompute(right, cv::noArray(), kr, dr);
    ASSERT_GT(kl.size(), 500u) << "too few ORB features in a simulated image at t=" << t;
    cv::BFMatcher matcher(cv::NORM_HAMMING, true);
    std::vector<cv::DMatch> matches;
    matcher.match(dl, dr, matches);
    for (const auto& m : matches) {
      const auto& a = kl[m.queryIdx].pt;
      const auto& b = kr[m.trainIdx].pt;
      if (m.distance > 40 || std::abs(a.y - b.y) > 1.0 || a.x - b.x <= 0.5) continue;
      // Full-resolution keypoints only: coarser octaves quantise positions to 1.2^n pixels.
      if (kl[m.queryIdx].octave != 0 || kr[m.trainIdx].octave != 0) continue;
      // Ground-truth disparity from the depth buffer, away from depth edges.
      const int u = static_cast<int>(std::lround(a.x)), v = static_cast<int>(std::lround(a.y));
      if (u < 2 || v < 2 || u >= cam.width - 2 || v >= cam.height - 2) continue;
      const cv::Mat patch = L.depth(cv::Rect(u - 2, v - 2, 5, 5));
      double mn, mx;
      cv::minMaxLoc(patch, &mn, &mx);
      if (!std::isfinite(mx) || mx > 1.03 * mn) continue;
      // Depth at the sub-pixel keypoint: ray through (a.x, a.y) hits the plane seen at (u, v).
      const double z = L.depth.at<float>(v, u);
      const double gt = cam.fx * c.camera.baseline_m / z;
      const double err = (a.x - b.x) - gt;
      errors.push_back(std::abs(err));
      ++total;
      if (std::abs(err) < 1.0) ++within_1px;
    }
  }
  // Measured: 533 level-0 matches, median error 0.26 px (integer keypoint positions), 98.7%
  // within 1 px; the bounds leave a margin for texture changes.
  ASSERT_GT(total, 300u);
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  const double median = errors[errors.size() / 2];
  std::printf("stereo: %zu matches, median |disparity error| %.3f px, %.1f%% within 1 px\n", total, median,
              100.0 * within_1px / total);
  EXPECT_LT(median, 0.5);
  EXPECT_GT(static_cast<double>(within_1px) / total, 0.8);
}

namespace {
/** Strapdown integration of IMU samples from the true initial state; returns final position. */
Eigen::Vector3d integrate(const Route& route, ImuModel& imu, double rate, double T, double g, double* rot_err_deg) {
  const double dt = 1.0 / rate;
  KinematicState k0 = route.at(0);
  Eigen::Matrix3d R = k0.pose().linear();
  Eigen::Vector3d v = k0.velocity, p = k0.position;
  ImuSample prev = imu.sample(0, k0, 0);
  const int n = static_cast<int>(std::lround(T * rate));
  for (int i = 1; i <= n; ++i) {
    const double t = i * dt;
    const ImuSample s = imu.sample(t, route.at(t), dt);
    // Trapezoidal: average of consecutive samples over the interval.
    const Eigen::Vector3d w = 0.5 * (prev.gyro + s.gyro), f = 0.5 * (prev.accel + s.accel);
    const Eigen::Matrix3d R_mid = R * Eigen::AngleAxisd(0.5 * w.norm() * dt, w.normalized()).toRotationMatrix();
    const Eigen::Vector3d a = R_mid * f - Eigen::Vector3d(0, 0, g);
    p += v * dt + 0.5 * a * dt * dt;
    v += a * dt;
    if (w.norm() > 0) R = R * Eigen::AngleAxisd(w.norm() * dt, w.normalized()).toRotationMatrix();
    prev = s;
  }
  const Eigen::Matrix3d Rt = route.at(n * dt).pose().linear();
  if (rot_err_deg) *rot_err_deg = Eigen::AngleAxisd(Rt.transpose() * R).angle() * 180 / M_PI;
  return p;
}
}  // namespace

TEST(Imu, NoiseFreeIntegrationReturnsTheMotion) {
  SimConfig c = carConfig();
  c.imu.gyro_noise_density = c.imu.gyro_random_walk = c.imu.accel_noise_density = c.imu.accel_random_walk = 0;
  const Route route = buildRoute(c);
  ImuModel imu(c.imu, 1);
  double rot = 0;
  // 30 s from the start includes the first corner.
  const Eigen::Vector3d p = integrate(route, imu, c.imu.rate_hz, 30.0, c.imu.gravity_m_s2, &rot);
  const Eigen::Vector3d truth = route.at(30.0).position;
  std::printf("noise-free IMU: %.4f m after 30 s (%.1f m travelled), rotation %.5f deg\n", (p - truth).norm(),
              route.at(30.0).s, rot);
  // What remains is the sampling of the yaw-rate step where a straight meets an arc (the route
  // has no clothoids): a few mm per corner, far below the noise bounds of the next test.
  EXPECT_LT((p - truth).norm(), 0.3);
  EXPECT_LT(rot, 0.1);
}

TEST(Imu, NoisyIntegrationErrorMatchesTheNoiseModel) {
  SimConfig c = carConfig();
  const Route route = buildRoute(c);
  const double T = 10.0;
  // Predicted 1-sigma position error per axis after T seconds (standard strapdown results):
  // accelerometer white noise, accelerometer bias walk, and gyro white noise tilting gravity.
  const double qa = c.imu.accel_noise_density, ba = c.imu.accel_random_walk, qg = c.imu.gyro_noise_density;
  const double bg = c.imu.gyro_random_walk, g = c.imu.gravity_m_s2;
  const double s_white = qa * std::pow(T, 1.5) / std::sqrt(3.0);
  const double s_walk = ba * std::pow(T, 2.5) / std::sqrt(20.0);
  const double s_tilt = g * qg * std::pow(T, 2.5) / std::sqrt(20.0);
  const double s_gbias = g * bg * std::pow(T, 3.5) / std::sqrt(252.0);
  // Two tilt axes affect the horizontal plane; per-axis sum of variances, times 3 axes.
  const double per_axis = std::sqrt(s_white * s_white + s_walk * s_walk + s_tilt * s_tilt + s_gbias * s_gbias);
  double sq = 0;
  const int runs = 24;
  for (int seed = 0; seed < runs; ++seed) {
    ImuModel imu(c.imu, 1000 + seed);
    const Eigen::Vector3d p = integrate(route, imu, c.imu.rate_hz, T, g, nullptr);
    sq += (p - route.at(T).position).squaredNorm();
  }
  const double rms = std::sqrt(sq / runs);
  const double predicted = std::sqrt(3.0) * per_axis;
  std::printf("noisy IMU: rms 3-D error %.3f m after %.0f s over %d seeds, predicted %.3f m\n", rms, T, runs, predicted);
  EXPECT_GT(rms, 0.5 * predicted);
  EXPECT_LT(rms, 2.0 * predicted);
}

TEST(Gps, ErrorStatisticsMatchTheConfiguration) {
  SimConfig c = carConfig();
  c.gps.outages = "100+30";
  c.gps.canyons = "200+100";
  c.gps.canyon_jump_probability = 0.1;
  c.route.laps = 4;
  const Route route = buildRoute(c);
  const io::LocalEnuFrame frame(c.sim.origin_latitude_deg, c.sim.origin_longitude_deg, c.sim.origin_altitude_m);
  GpsModel gps(c.gps, frame, 5);
  const double dt = 1.0 / c.gps.rate_hz;
  std::vector<double> ex, ey, ez, cx;
  size_t outage_fixes = 0, outage_total = 0, jumps = 0, canyon_fixes = 0;
  for (double t = 0; t < std::min(route.duration(), 400.0); t += dt) {
    const auto s = gps.sample(t, 1e9 + t, route.at(t), dt);
    if (t >= 100 && t < 130) {
      ++outage_total;
      if (s.fix.fix_quality == 0) ++outage_fixes;
      continue;
    }
    ASSERT_EQ(s.fix.fix_quality, c.gps.fix_quality);
    // Reported lat/lon converted back: what a consumer sees.
    const Eigen::Vector3d enu = frame.toEnu(s.fix.latitude_deg, s.fix.longitude_deg, s.fix.altitude_m);
    const Eigen::Vector3d e = enu - s.true_enu;
    if (s.canyon) {
      ++canyon_fixes;
      if (s.jump) ++jumps;
      else cx.push_back(e.x());
      EXPECT_DOUBLE_EQ(s.fix.hdop, c.gps.canyon_hdop);
      continue;
    }
    EXPECT_DOUBLE_EQ(s.fix.hdop, c.gps.hdop);
    ex.push_back(e.x());
    ey.push_back(e.y());
    ez.push_back(e.z());
  }
  auto stdev = [](const std::vector<double>& v) {
    double m = 0, s = 0;
    for (double x : v) m += x;
    m /= v.size();
    for (double x : v) s += (x - m) * (x - m);
    return std::sqrt(s / (v.size() - 1));
  };
  std::printf("GNSS: %zu open-sky fixes, sigma e/n/u %.3f %.3f %.3f m; %zu canyon fixes, %zu jumps\n", ex.size(),
              stdev(ex), stdev(ey), stdev(ez), canyon_fixes, jumps);
  ASSERT_GT(ex.size(), 1000u);
  // Sample std of n >= 1000 normals is within 10% of sigma with overwhelming probability.
  EXPECT_NEAR(stdev(ex), c.gps.sigma_horizontal_m, 0.1 * c.gps.sigma_horizontal_m);
  EXPECT_NEAR(stdev(ey), c.gps.sigma_horizontal_m, 0.1 * c.gps.sigma_horizontal_m);
  EXPECT_NEAR(stdev(ez), c.gps.sigma_vertical_m, 0.1 * c.gps.sigma_vertical_m);
  EXPECT_NEAR(stdev(cx), c.gps.sigma_horizontal_m * c.gps.canyon_sigma_factor, 0.2 * c.gps.sigma_horizontal_m * c.gps.canyon_sigma_factor);
  EXPECT_EQ(outage_fixes, outage_total);
  EXPECT_EQ(outage_total, 150u);  // 30 s at 5 Hz
  EXPECT_EQ(canyon_fixes, 500u);  // 100 s at 5 Hz
  // Jumps: binomial(500, 0.1): mean 50, sd 6.7.
  EXPECT_GT(jumps, 25u);
  EXPECT_LT(jumps, 75u);
}

TEST(Simulator, SameSeedGivesByteIdenticalOutput) {
  SimConfig c = carConfig();
  c.sim.duration_s = 1.0;
  c.sim.texture_size_px = 128;
  c.camera.width_px = 160;
  c.camera.height_px = 120;
  c.camera.fx_px = c.camera.fy_px = 125;
  const fs::path dir = fs::temp_directory_path() / ("orbis_sim_det_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto a = simulate(c, (dir / "a" / "s.rawlog").string());
  const auto b = simulate(c, (dir / "b" / "s.rawlog").string());
  EXPECT_EQ(a.frames, 11u);
  EXPECT_EQ(a.imu_samples, 201u);
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  size_t compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir / "a")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), dir / "a");
    EXPECT_EQ(bytes(e.path()), bytes(dir / "b" / rel)) << rel;
    ++compared;
  }
  EXPECT_GT(compared, 20u);
  c.sim.seed = 2;
  const auto d = simulate(c, (dir / "c" / "s.rawlog").string());
  EXPECT_NE(bytes(dir / "a/s_Images/000005_left.png"), bytes(dir / "c/s_Images/000005_left.png"));
  fs::remove_all(dir);
}

TEST(Route, LoopRevisitsAndRespectsLimits) {
  SimConfig c = carConfig();
  const Route route = buildRoute(c);
  double max_lat = 0, max_speed = 0;
  for (double t = 0; t < route.duration(); t += 0.05) {
    const auto k = route.at(t);
    max_speed = std::max(max_speed, k.speed);
    max_lat = std::max(max_lat, std::abs(k.speed * k.yaw_rate));
  }
  EXPECT_LE(max_speed, c.route.max_speed_m_s + 1e-9);
  EXPECT_LE(max_lat, c.route.max_lateral_accel_m_s2 + 1e-6);
  // Two laps: the car passes the start again after one lap.
  const auto start = route.at(0).position;
  double closest = 1e9;
  for (double t = route.duration() * 0.4; t < route.duration() * 0.6; t += 0.1)
    closest = std::min(closest, (route.at(t).position - start).norm());
  EXPECT_LT(closest, 1.0);
}

#include "orbis/sim/Lidar.h"

TEST(Lidar, RangesToGroundAndWallAreExact) {
  World w;
  const int tex = w.addTexture(makeTexture(TextureKind::Asphalt, 1, 64, 10));
  w.addGround(-200, -200, 200, 200, 0.0, tex);
  // A wall facing the sensor 20 m ahead (x = 20), from y = -50 to 50.
  Quad wall;
  wall.origin = {20, -50, 0};
  wall.u = {0, 100, 0};
  wall.v = {0, 0, 30};
  wall.texture = tex;
  w.quads.push_back(wall);
  SimLidarParams p;
  p.range_noise_m = 0;
  p.beams = 16;
  p.azimuth_steps = 720;
  LidarModel lidar(w, p);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0, 0, 1.9);
  Random rng(1);
  const auto pts = lidar.scan(T, rng);
  ASSERT_GT(pts.size(), 5000u);
  double worst_ground = 0, worst_wall = 0;
  size_t ground = 0, on_wall = 0;
  for (const auto& q : pts) {
    const Eigen::Vector3d pw = T * q.cast<double>();
    // Points closer to the wall plane than to the ground plane belong to the wall.
    if (std::abs(pw.x() - 20) < std::abs(pw.z())) {
      worst_wall = std::max(worst_wall, std::abs(pw.x() - 20));
      ++on_wall;
    } else {
      worst_ground = std::max(worst_ground, std::abs(pw.z()));
      ++ground;
    }
  }
  std::printf("lidar: %zu points, %zu on the ground (max error %.4f m), %zu on the wall (max error %.4f m)\n",
              pts.size(), ground, worst_ground, on_wall, worst_wall);
  EXPECT_GT(ground, 3000u);
  EXPECT_GT(on_wall, 500u);
  EXPECT_LT(worst_ground, 0.01);
  EXPECT_LT(worst_wall, 0.01);
  // Every point is on one of the two surfaces.
  EXPECT_EQ(ground + on_wall, pts.size());
}

TEST(Simulator, StreetImagesAreGeoTaggedAlongTheRoute) {
  SimConfig c = carConfig();
  c.sim.duration_s = 6.0;
  c.sim.texture_size_px = 128;
  c.camera.width_px = 160;
  c.camera.height_px = 120;
  c.camera.fx_px = c.camera.fy_px = 125;
  c.imu.enabled = false;
  c.street.enabled = true;
  c.street.spacing_m = 5;
  const fs::path dir = fs::temp_directory_path() / ("orbis_sim_street_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto r = simulate(c, (dir / "s.rawlog").string());
  std::ifstream csv(dir / "s_street_images" / "street_images.csv");
  std::string line;
  std::getline(csv, line);
  size_t rows = 0;
  const io::LocalEnuFrame frame(c.sim.origin_latitude_deg, c.sim.origin_longitude_deg, c.sim.origin_altitude_m);
  while (std::getline(csv, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 8u);
    EXPECT_TRUE(fs::exists(dir / "s_street_images" / f[0]));
    const Eigen::Vector3d enu = frame.toEnu(std::stod(f[1]), std::stod(f[2]), std::stod(f[3]));
    EXPECT_LT((enu - Eigen::Vector3d(std::stod(f[5]), std::stod(f[6]), std::stod(f[7]))).norm(), 1e-3);
    ++rows;
  }
  EXPECT_EQ(rows, static_cast<size_t>(std::floor(r.route_length_m / 5.0)) + 1);
  fs::remove_all(dir);
}

#include "orbis/core/Error.h"
#include "orbis/io/Trajectory.h"

TEST(Highway, TheRouteDrivesTheRoadAtSpeedAndNothingStandsOnIt) {
  SimConfig c;
  c.sim.scenario = "highway";
  c.sim.texture_size_px = 64;
  c.route.type = "road";
  c.route.max_speed_m_s = 25;
  c.route.max_turn_speed_m_s = 25;
  c.world.highway_length_m = 1200;
  const Route route = buildRoute(c);
  const World world = buildWorld(c);
  EXPECT_NEAR(route.at(route.duration()).s, 1200, 5);
  double top = 0, far_objects = 0;
  for (double t = 0; t < route.duration(); t += 0.5) {
    const auto k = route.at(t);
    top = std::max(top, k.speed);
    // Nothing but the road and fields within 3 m of the lane (posts stand 1 m beyond the edge).
    EXPECT_GT(world.distanceToSurface(k.position + Eigen::Vector3d(0, 0, 1.0)), 0.9) << "t " << t;
  }
  EXPECT_NEAR(top, 25, 1e-6);
  // Most of the texture is far: buildings and hills lie 50-450 m from the road.
  for (const auto& q : world.quads)
    if ((q.u.norm() > 10 || q.v.norm() > 10) && q.origin.z() == 0 && q.u.z() == 0 && q.v.z() != 0) ++far_objects;
  EXPECT_GT(far_objects, 20);
  // Bends so wide that their arcs take whole straights: arcs meet end to start, nothing degenerates.
  c.world.highway_bend_radius_m = 1e5;
  const Route wide = buildRoute(c);
  for (double t = 0; t < wide.duration(); t += 1.0) EXPECT_TRUE(wide.at(t).position.allFinite()) << "t " << t;
  for (const auto& q : buildWorld(c).quads) EXPECT_TRUE(q.origin.allFinite() && q.u.allFinite() && q.v.allFinite());
  c.route.type = "loop";
  EXPECT_THROW(buildRoute(c), core::ConfigError);
}

TEST(Survey, PhotosEveryCaptureDistanceWithAttitudeNoiseAndNoImu) {
  SimConfig c;
  c.sim.scenario = "uav";
  c.sim.texture_size_px = 64;
  c.world.field_size_x_m = 500;
  c.world.field_size_y_m = 300;
  c.world.field_texels_per_m = 4;
  c.route.type = "lawnmower";
  c.route.altitude_m = 100;
  c.route.line_spacing_m = 60;
  c.route.max_speed_m_s = c.route.max_turn_speed_m_s = 7;
  c.route.attitude_sigma_deg = 4;
  c.route.heading_sigma_deg = 6;
  c.camera.stereo = false;
  c.camera.nadir = true;
  c.camera.width_px = 160;
  c.camera.height_px = 120;
  c.camera.fx_px = c.camera.fy_px = 120;
  c.camera.capture_distance_m = 40;
  c.camera.capture_jitter_m = 5;
  c.camera.mount_x_m = 0;
  c.camera.mount_z_m = -0.1;
  c.sim.duration_s = 200;
  const fs::path dir = fs::temp_directory_path() / ("orbis_sim_survey_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  // Attitude noise is not in the simulated IMU: refused with it.
  EXPECT_THROW(simulate(c, (dir / "x.rawlog").string()), core::ConfigError);
  c.imu.enabled = false;
  const auto r = simulate(c, (dir / "s.rawlog").string());
  const auto gt = io::readTum((dir / "s_gt_body.tum").string());
  ASSERT_EQ(gt.size(), r.frames);
  ASSERT_GT(gt.size(), 20u);
  double max_tilt = 0, max_heading_step = 0;
  for (size_t i = 1; i < gt.size(); ++i) {
    const double d = (gt[i].pose.translation() - gt[i - 1].pose.translation()).norm();
    // Along the lines photos are 35-45 m apart (shorter across the arcs of the turns).
    EXPECT_LT(d, 45.5) << "photo " << i;
    if (i > 1) {
      EXPECT_GT(d, 20.0) << "photo " << i;
    }
    const Eigen::Vector3d up = gt[i].pose.linear().col(2);
    max_tilt = std::max(max_tilt, std::acos(std::clamp(up.z(), -1.0, 1.0)) * 180 / M_PI);
    const Eigen::Vector3d a = gt[i - 1].pose.linear().col(0), b = gt[i].pose.linear().col(0);
    max_heading_step = std::max(max_heading_step, std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180 / M_PI);
  }
  EXPECT_GT(max_tilt, 3.0);          // the platform is not level
  EXPECT_LT(max_tilt, 25.0);
  EXPECT_GT(max_heading_step, 4.0);  // the heading swings between photos
  fs::remove_all(dir);
}

TEST(Survey, FarmlandTextureGivesMatchablePhotosFortyMetresApart) {
  // Two nadir photos 40 m apart from 100 m, 3 degrees of tilt between them: ORB matches
  // (mutual best, ratio 0.8) checked against the true ground point of each keypoint. The farmland
  // texture must give many right matches; the low-flight grass texture, speckles on flat grey at
  // this height, gives few (why the photo-survey scenario uses crops).
  auto rightMatches = [](const std::string& texture) {
    SimConfig c;
    c.sim.scenario = "uav";
    c.sim.texture_size_px = 512;
    c.world.field_size_x_m = 400;
    c.world.field_size_y_m = 300;
    c.world.field_texels_per_m = 4;
    c.world.field_texture = texture;
    c.camera.nadir = true;
    c.camera.width_px = 640;
    c.camera.height_px = 480;
    c.camera.fx_px = c.camera.fy_px = 480;
    const World world = buildWorld(c);
    const CameraModel cam = cameraModel(c.camera);
    const Renderer renderer(world, cam);
    const Lighting light = lighting(c.photometry);
    // Camera looking straight down (z down), x along the flight.
    Eigen::Isometry3d A = Eigen::Isometry3d::Identity();
    A.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;
    A.translation() = Eigen::Vector3d(-20, 0, 100);
    Eigen::Isometry3d B = A;
    B.translation() = Eigen::Vector3d(20, 0, 100);
    B.linear() = B.linear() * Eigen::AngleAxisd(3 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
    RenderResult ra, rb;
    renderer.render(A, light, ra);
    renderer.render(B, light, rb);
    Random rng(5);
    const cv::Mat ia = exposeImage(ra.radiance, 1.0, 1.0, 2.0, rng), ib = exposeImage(rb.radiance, 1.0, 1.0, 2.0, rng);
    auto orb = cv::ORB::create(2000);
    std::vector<cv::KeyPoint> ka, kb;
    cv::Mat da, db;
    orb->detectAndCompute(ia, cv::noArray(), ka, da);
    orb->detectAndCompute(ib, cv::noArray(), kb, db);
    cv::BFMatcher matcher(cv::NORM_HAMMING);
    std::vector<std::vector<cv::DMatch>> ab;
    matcher.knnMatch(da, db, ab, 2);
    int right = 0;
    for (const auto& m : ab) {
      if (m.size() < 2 || m[0].distance > 0.8 * m[1].distance) continue;
      const cv::Point2f p = ka[static_cast<size_t>(m[0].queryIdx)].pt;
      const float z = ra.depth.at<float>(static_cast<int>(p.y), static_cast<int>(p.x));
      if (!std::isfinite(z)) continue;
      const Eigen::Vector3d Xc((p.x - cam.cx) / cam.fx * z, (p.y - cam.cy) / cam.fy * z, z);
      const Eigen::Vector2d q = cam.project(B.inverse() * (A * Xc));
      const cv::Point2f qb = kb[static_cast<size_t>(m[0].trainIdx)].pt;
      if (std::hypot(q.x() - qb.x, q.y() - qb.y) < 3.0) ++right;
    }
    std::printf("%s: %zu and %zu keypoints, %d right matches\n", texture.c_str(), ka.size(), kb.size(), right);
    return right;
  };
  const int crops = rightMatches("crops"), grass = rightMatches("grass");
  EXPECT_GT(crops, 150);
  EXPECT_GT(crops, 2 * grass);
}

namespace {
/** Path length of a trajectory's positions. */
double pathLength(const io::Trajectory& t) {
  double s = 0;
  for (size_t i = 1; i < t.size(); ++i) s += (t[i].pose.translation() - t[i - 1].pose.translation()).norm();
  return s;
}
/** The odometry of a 30 s car drive, and the true body poses (at the 1 Hz camera frames). */
std::pair<io::Trajectory, io::Trajectory> simulateOdometry(const SimOdometryParams& p, const std::string& name,
                                                           size_t* odometry_objects) {
  SimConfig c = carConfig();
  c.sim.duration_s = 30.0;
  c.sim.texture_size_px = 64;
  c.camera.width_px = 80;
  c.camera.height_px = 60;
  c.camera.fx_px = c.camera.fy_px = 60;
  c.camera.rate_hz = 1;
  c.imu.enabled = false;
  c.gps.enabled = false;
  c.odometry = p;
  c.odometry.enabled = true;
  const fs::path dir = fs::temp_directory_path() / ("orbis_sim_odometry_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto r = simulate(c, (dir / "s.rawlog").string());
  EXPECT_EQ(r.odometry_samples, static_cast<size_t>(30.0 * p.rate_hz) + 1);
  io::RawlogReader reader((dir / "s.rawlog").string());
  io::RawlogItem item;
  *odometry_objects = 0;
  while (reader.next(item))
    if (item.observation && item.observation->sensorLabel == p.label &&
        std::string(item.observation->GetRuntimeClass()->className) == "mrpt::obs::CObservationOdometry")
      ++*odometry_objects;
  auto odo = io::readTum((dir / "s_odometry.tum").string());
  auto gt = io::readTum((dir / "s_gt_body.tum").string());
  fs::remove_all(dir);
  return {odo, gt};
}
}  // namespace

TEST(Simulator, OdometryWithoutErrorsIsTheTrueMotion) {
  SimOdometryParams p;
  p.scale_error_percent = 0;
  p.yaw_rate_bias_deg_s = 0;
  p.yaw_rate_bias_walk_deg_s_sqrt_s = 0;
  p.noise_m_sqrt_m = 0;
  p.noise_yaw_deg_sqrt_s = 0;
  size_t objects = 0;
  const auto [odo, gt] = simulateOdometry(p, "exact", &objects);
  EXPECT_EQ(objects, odo.size());
  ASSERT_GT(odo.size(), 100u);
  EXPECT_LT(odo.front().pose.translation().norm(), 1e-12);  // its own frame: the first pose
  EXPECT_GT(pathLength(odo), 100.0);
  // Each step is the true motion: seen from the first true pose, the truth is the odometry.
  size_t compared = 0;
  for (const auto& g : gt) {
    const auto* o = io::nearestInTime(odo, g.time_s, 1e-4);
    if (!o) continue;
    const Eigen::Isometry3d rel = gt.front().pose.inverse() * g.pose;
    EXPECT_LT((rel.translation() - o->pose.translation()).norm(), 1e-6) << g.time_s;
    EXPECT_LT(Eigen::AngleAxisd(rel.linear().transpose() * o->pose.linear()).angle(), 1e-8) << g.time_s;
    ++compared;
  }
  EXPECT_GE(compared, 30u);
}

TEST(Simulator, OdometryDriftFollowsItsScaleErrorAndHeadingBias) {
  SimOdometryParams exact;
  exact.scale_error_percent = 0;
  exact.yaw_rate_bias_deg_s = 0;
  exact.yaw_rate_bias_walk_deg_s_sqrt_s = 0;
  exact.noise_m_sqrt_m = 0;
  exact.noise_yaw_deg_sqrt_s = 0;
  size_t n = 0;
  const auto truth = simulateOdometry(exact, "truth", &n).first;
  SimOdometryParams scaled = exact;
  scaled.scale_error_percent = 2;
  const auto s = simulateOdometry(scaled, "scaled", &n).first;
  ASSERT_EQ(s.size(), truth.size());
  EXPECT_NEAR(pathLength(s) / pathLength(truth), 1.02, 1e-6);
  // A heading bias alone: the distance is right, the path bends away; the end error grows with
  // the bias (0.05 deg/s over 30 s: 1.5 degrees of heading at the end).
  SimOdometryParams biased = exact;
  biased.yaw_rate_bias_deg_s = 0.05;
  const auto b = simulateOdometry(biased, "biased", &n).first;
  EXPECT_NEAR(pathLength(b) / pathLength(truth), 1.0, 1e-6);
  const Eigen::Matrix3d dR = truth.back().pose.linear().transpose() * b.back().pose.linear();
  EXPECT_NEAR(std::abs(Eigen::AngleAxisd(dR).angle()) * 180 / M_PI, 0.05 * 30, 0.05);
  const double end_error = (b.back().pose.translation() - truth.back().pose.translation()).norm();
  EXPECT_GT(end_error, 0.005 * pathLength(truth));
  // The defaults: 2 % too long, a small bias, noise: drift of a few percent of the distance.
  size_t objects = 0;
  const auto d = simulateOdometry(SimOdometryParams(), "defaults", &objects).first;
  EXPECT_EQ(objects, d.size());
  const double drift = (d.back().pose.translation() - truth.back().pose.translation()).norm() / pathLength(truth);
  EXPECT_GT(drift, 0.01);
  EXPECT_LT(drift, 0.06);
}

TEST(Worlds, MarketStallsLineTheSidewalksAndTheOpenFieldHasNoBuildings) {
  sim::CityLayout L;
  L.blocks_x = 2;
  L.blocks_y = 2;
  // Quads standing on a sidewalk strip (between a street's edge and the buildings), lower than
  // 2.5 m: the market's stalls; the city has none there.
  auto stalls = [&](const sim::World& w) {
    size_t n = 0;
    const double pitch = L.block_m + L.street_width_m, half = L.street_width_m / 2;
    for (const auto& q : w.quads) {
      if (std::abs(q.v.z()) < 1e-9 || q.origin.z() > 0.01 || q.v.z() > 2.5) continue;  // walls from the ground, low
      const Eigen::Vector3d c = q.origin + 0.5 * q.u;
      const double fx = std::fmod(std::fmod(c.x(), pitch) + pitch, pitch), fy = std::fmod(std::fmod(c.y(), pitch) + pitch, pitch);
      auto onSidewalk = [&](double f) { return (f >= half - 1e-6 && f <= half + L.sidewalk_m + 1e-6) || (f >= pitch - half - L.sidewalk_m - 1e-6 && f <= pitch - half + 1e-6); };
      n += onSidewalk(fx) || onSidewalk(fy);
    }
    return n;
  };
  const sim::World city = sim::makeCityWorld(L, 7, 256);
  L.style = "market";
  const sim::World market = sim::makeCityWorld(L, 7, 256);
  EXPECT_EQ(stalls(city), 0u);
  EXPECT_GT(stalls(market), 200u);
  EXPECT_GT(market.footprints.size(), city.footprints.size() + 100);
  L.style = "open_field";
  const sim::World field = sim::makeCityWorld(L, 7, 256);
  double tallest = 0;
  for (const auto& q : field.quads) tallest = std::max(tallest, q.origin.z() + std::max(0.0, q.v.z()));
  EXPECT_LT(tallest, 10.0);  // trees and sheds only
  EXPECT_GT(field.footprints.size(), 50u);
  // Nothing stands on the streets' centre lines (the route drives there).
  for (const auto& f : field.footprints)
    for (int i = 0; i <= L.blocks_x; ++i) EXPECT_FALSE(f.x0 <= L.streetCoordinate(i) && f.x1 >= L.streetCoordinate(i) && f.y1 - f.y0 < 50);
}
