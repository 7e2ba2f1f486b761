#include <gtest/gtest.h>

#include <mrpt/maps/CColouredPointsMap.h>
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <octomap/OcTree.h>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/map/Atlas.h"
#include "orbis/mapping/MapBuilder.h"

using namespace orbis;
namespace fs = std::filesystem;

namespace {
map::Camera camera() {
  map::Camera c;
  c.fx = c.fy = 400, c.cx = 159.5, c.cy = 119.5, c.baseline_m = 0.2, c.width = 320, c.height = 240;
  return c;
}

/** A textured wall 5 m ahead (constant disparity 400 * 0.2 / 5 = 16 px), colour left image. */
void wallPair(cv::Mat& left, cv::Mat& right) {
  cv::Mat grey(240, 320, CV_8UC1);
  cv::RNG rng(11);
  rng.fill(grey, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(grey, grey, cv::Size(3, 3), 0.8);
  cv::cvtColor(grey, left, cv::COLOR_GRAY2BGR);
  right = cv::Mat::zeros(grey.size(), grey.type());
  grey(cv::Rect(16, 0, grey.cols - 16, grey.rows)).copyTo(right(cv::Rect(0, 0, grey.cols - 16, grey.rows)));
}

map::Frame keyframe(long id, const Eigen::Isometry3d& T_wc) {
  map::Frame f;
  f.id = id;
  f.time_s = id;
  f.features.descriptors = cv::Mat::zeros(0, 32, CV_8U);
  f.T_cw = T_wc.inverse();
  f.has_pose = true;
  return f;
}

struct Scene {
  map::Atlas atlas;
  int m = atlas.createMap();
  long kf = -1;
  mapping::MappingParams mp;
  mapping::CloudParams cp;
  mapping::GridParams gp;
  mapping::OctomapParams op;
  Scene() {
    cp.outlier_k = 10;
    cp.decimation = 1;
    kf = atlas.write(m)->addKeyFrame(keyframe(0, Eigen::Isometry3d::Identity()));
  }
  map::Event inserted() const {
    map::Event e;
    e.kind = map::EventKind::KeyFrameInserted;
    e.map = m;
    e.keyframes.push_back({kf, 0, 0.0, Eigen::Isometry3d::Identity()});
    wallPair(e.left, e.right);
    return e;
  }
};

/** The camera on the vehicle: 1.5 m above the ground, looking along the vehicle's x. */
Eigen::Isometry3d vehicleCamera() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // camera z -> vehicle x, camera x -> -y, camera y -> -z
  T.translation() = Eigen::Vector3d(0, 0, 1.5);
  return T;
}
}  // namespace

TEST(MapBuilder, AWallAheadIsAnObstacleInEveryMapFile) {
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  b.onEvent(s.inserted());
  ASSERT_EQ(b.keyframeClouds(), 1u);
  const fs::path dir = fs::temp_directory_path() / "orbis_map_builder_test";
  fs::remove_all(dir);
  const auto frame = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt);
  EXPECT_EQ(frame.name, "vehicle");
  nlohmann::json j;
  {
    auto r = s.atlas.read(s.m);
    j = b.write(*r, frame, dir.string());
  }
  // The wall is 5 m ahead of the vehicle (x), 1.5 m (camera height) around its centre line.
  const auto a = b.assemble(*s.atlas.read(s.m), frame);
  ASSERT_GT(a.cloud.size(), 500u);
  double mean_x = 0;
  for (const auto& p : a.cloud.xyz) mean_x += p.x();
  EXPECT_NEAR(mean_x / static_cast<double>(a.cloud.size()), 5.0, 0.05);
  EXPECT_EQ(a.ground_points, 0u);  // a vertical wall
  EXPECT_GT(j["grid"]["occupied_cells"].get<int>(), 10);
  EXPECT_GT(j["grid"]["free_cells"].get<int>(), 100);
  // T_trajectory_map: the vehicle frame in the trajectory (camera) frame.
  const auto& T = j["T_trajectory_map"];
  ASSERT_EQ(T.size(), 16u);
  const Eigen::Isometry3d expect = vehicleCamera().inverse();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(T[static_cast<size_t>(4 * r + c)].get<double>(), expect.matrix()(r, c), 1e-9);
  // grid.yaml through MRPT's map_server loader: occupied at the wall, free before it.
  mrpt::maps::COccupancyGridMap2D g;
  ASSERT_TRUE(g.loadFromROSMapServerYAML((dir / "grid.yaml").string()));
  EXPECT_LT(g.getPos(5.0f, 0.0f), 0.3f);
  EXPECT_GT(g.getPos(2.5f, 0.0f), 0.6f);
  // octomap.bt through OctoMap: occupied at the wall, free on the way.
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary((dir / "octomap.bt").string()));
  const auto* wall = tree.search(5.0, 0.0, 1.5);
  ASSERT_NE(wall, nullptr);
  EXPECT_TRUE(tree.isNodeOccupied(wall));
  const auto* before = tree.search(2.5, 0.0, 1.5);
  ASSERT_NE(before, nullptr);
  EXPECT_FALSE(tree.isNodeOccupied(before));
  // cloud.ply: a binary PLY header with colour, and as many vertices as the summary says.
  std::ifstream ply(dir / "cloud.ply", std::ios::binary);
  std::string line, header;
  while (std::getline(ply, line) && line != "end_header") header += line + "\n";
  EXPECT_NE(header.find("format binary_little_endian 1.0"), std::string::npos);
  EXPECT_NE(header.find("element vertex " + std::to_string(j["points"]["map_after_voxel"].get<size_t>())), std::string::npos);
  EXPECT_NE(header.find("property uchar red"), std::string::npos);
  const auto start = ply.tellg();
  ply.seekg(0, std::ios::end);
  EXPECT_EQ(static_cast<size_t>(ply.tellg() - start), 15 * j["points"]["map_after_voxel"].get<size_t>());
  fs::remove_all(dir);
}

TEST(MapBuilder, MapsFollowACorrectedKeyFramePose) {
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  b.onEvent(s.inserted());
  const auto frame = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt);
  const auto before = b.assemble(*s.atlas.read(s.m), frame);
  // A correction moves the keyframe 2 m to the vehicle's left (camera -x) after its cloud was made.
  map::PoseCorrection c;
  c.map = s.m;
  c.base_generation = s.atlas.read(s.m)->generation();
  map::PoseCorrection::Entry en;
  en.T_cw_base = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.translation() = Eigen::Vector3d(-2, 0, 0);
  en.T_cw = T_wc.inverse();
  c.keyframes[s.kf] = en;
  ASSERT_TRUE(s.atlas.apply(c).applied);
  // The same map frame (the first keyframe's vehicle frame before the correction).
  const auto after = b.assemble(*s.atlas.read(s.m), frame);
  ASSERT_EQ(before.cloud.size(), after.cloud.size());
  double dy = 0;
  for (size_t i = 0; i < after.cloud.size(); ++i) dy += after.cloud.xyz[i].y() - before.cloud.xyz[i].y();
  EXPECT_NEAR(dy / static_cast<double>(after.cloud.size()), 2.0, 1e-3);
}

TEST(MapBuilder, GeoReferencedMapsTakeHeadingFromGpsAndTiltFromTheVehicle) {
  Scene s;
  // ENU alignment: a 30 degree heading, 100 m east, with a 3 degree roll error about the path.
  Eigen::Isometry3d enu = Eigen::Isometry3d::Identity();
  const Eigen::Matrix3d R_enu_vehicle = Eigen::AngleAxisd(30 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                                        Eigen::AngleAxisd(3 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  enu.linear() = R_enu_vehicle * vehicleCamera().linear();
  enu.translation() = Eigen::Vector3d(100, 0, 0);
  const auto f = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), enu);
  EXPECT_EQ(f.name, "enu");
  // The vehicle's up stays up; its forward is 30 degrees from east; its origin is where GPS puts it.
  const Eigen::Isometry3d T_map_vehicle = f.T_map_world * vehicleCamera().inverse();
  EXPECT_TRUE((T_map_vehicle.linear() * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitZ(), 1e-9));
  const Eigen::Vector3d fwd = T_map_vehicle.linear() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(std::atan2(fwd.y(), fwd.x()) * 180 / M_PI, 30.0, 1e-6);
  EXPECT_TRUE(T_map_vehicle.translation().isApprox(enu * vehicleCamera().inverse().translation(), 1e-9));
}

TEST(MapBuilder, MonocularAndDisabledRunsWriteNoMaps) {
  Scene s;
  map::Camera mono = camera();
  mono.baseline_m = 0;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, mono);
  b.onEvent(s.inserted());
  EXPECT_EQ(b.keyframeClouds(), 0u);
  const fs::path dir = fs::temp_directory_path() / "orbis_map_builder_mono";
  const auto j = b.write(*s.atlas.read(s.m), mapping::MapFrame{}, dir.string());
  EXPECT_FALSE(fs::exists(dir));
  EXPECT_TRUE(j.contains("note"));
}

TEST(MapBuilder, LidarScansArePlacedByTheVehiclesVisualPose) {
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  // A scan of a wall 5 m ahead of a LiDAR mounted 0.5 m forward and 1.9 m up on the vehicle.
  Eigen::Isometry3d T_vehicle_lidar = Eigen::Isometry3d::Identity();
  T_vehicle_lidar.translation() = Eigen::Vector3d(0.5, 0, 1.9);
  std::vector<Eigen::Vector3f> wall;
  for (float y = -2; y <= 2; y += 0.02f)
    for (float z = -1.9f; z <= 0.5f; z += 0.05f) wall.emplace_back(5.0f, y, z);  // from the ground up
  b.addScan(10.0, T_vehicle_lidar, wall);
  b.addScan(99.0, T_vehicle_lidar, wall);  // a time without a visual pose: not placed
  ASSERT_EQ(b.scans(), 2u);
  // The vehicle 3 m along its x at t = 10 (the map frame is its frame at the first keyframe).
  // The keyframe's camera is the world origin: T_world_vehicle0 = T_world_camera * T_camera_vehicle.
  const Eigen::Isometry3d T_world_vehicle0 = vehicleCamera().inverse();
  b.setVehiclePoses([&](double t) -> std::optional<Eigen::Isometry3d> {
    if (t > 20) return std::nullopt;
    Eigen::Isometry3d T = T_world_vehicle0;
    T.translate(Eigen::Vector3d(3, 0, 0));
    return T;
  });
  const auto frame = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt);
  const auto a = b.assemble(*s.atlas.read(s.m), frame);
  EXPECT_EQ(a.scans, 1u);
  EXPECT_EQ(a.keyframes, 0u);
  size_t at_wall = 0, ground = 0;
  for (size_t i = 0; i < a.cloud.size(); ++i) {
    at_wall += std::abs(a.cloud.xyz[i].x() - 8.5f) < 0.03f;
    ground += a.ground[i];
  }
  EXPECT_EQ(at_wall, a.cloud.size());
  EXPECT_GT(ground, 0u);  // the wall's foot, at most ground_max_height_m above the ground
  const double c = a.grid.cellSize();
  EXPECT_EQ(a.grid.state(static_cast<int>(std::floor((8.5 - a.grid.origin().x()) / c)), static_cast<int>(std::floor((0.0 - a.grid.origin().y()) / c))),
            mapping::OccupancyGrid::State::Occupied);
  EXPECT_EQ(a.grid.state(static_cast<int>(std::floor((6.0 - a.grid.origin().x()) / c)), static_cast<int>(std::floor((0.0 - a.grid.origin().y()) / c))),
            mapping::OccupancyGrid::State::Free);
}

TEST(MapBuilder, TheImuGravityLevelsTheMapFrame) {
  // The vehicle stands pitched 5 degrees nose-up at the first keyframe; its accelerometer says so.
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  const Eigen::Matrix3d R_world_vehicle_true = Eigen::AngleAxisd(-5 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  // The camera (world origin) on the vehicle: the vehicle frame in the world is T_world_camera * T_camera_vehicle.
  const Eigen::Isometry3d T_world_vehicle = vehicleCamera().inverse();
  // The true up, 5 degrees off the first vehicle's z; the accelerometer (at rest) measures it, 1 g,
  // in the vehicle frame.
  const Eigen::Vector3d up_true = T_world_vehicle.linear() * R_world_vehicle_true.transpose() * Eigen::Vector3d::UnitZ();
  // It accelerates at 1 m/s^2 along its forward axis (uncompensated, 5.8 degrees of false tilt),
  // one keyframe a second.
  const Eigen::Vector3d fwd_world = T_world_vehicle.linear().col(0);
  for (long k = 0; k < 12; ++k) {
    Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
    T_wc.translation() = 0.5 * 1.0 * static_cast<double>(k * k) * fwd_world;
    long id = s.kf;
    if (k > 0) id = s.atlas.write(s.m)->addKeyFrame(keyframe(k, T_wc));
    map::Event e = s.inserted();
    e.keyframes.front().id = id;
    inertial::ImuSample smp;
    smp.has_accel = true;
    smp.accel_m_s2 = T_world_vehicle.linear().transpose() * (1.0 * fwd_world + 9.81 * up_true);
    e.sensors.imu = {smp, smp};
    b.onEvent(e);
  }
  const auto up = b.upInWorld(*s.atlas.read(s.m), vehicleCamera());
  ASSERT_TRUE(up.has_value());
  EXPECT_LT(std::acos(std::min(1.0, up->dot(up_true))) * 180 / M_PI, 1e-6);
  const auto f = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt, up);
  EXPECT_EQ(f.level, "imu");
  // The map's z is the true up; its x the vehicle's forward, levelled.
  EXPECT_TRUE((f.T_map_world.linear() * up_true).isApprox(Eigen::Vector3d::UnitZ(), 1e-9));
  const Eigen::Vector3d fwd = f.T_map_world.linear() * T_world_vehicle.linear().col(0);
  EXPECT_NEAR(fwd.y(), 0.0, 1e-9);
  EXPECT_GT(fwd.x(), 0.99);
  // Fewer than 10 keyframes with IMU: no gravity, the level vehicle.
  mapping::MapBuilder few(s.mp, s.cp, s.gp, s.op, camera());
  few.onEvent(s.inserted());
  EXPECT_FALSE(few.upInWorld(*s.atlas.read(s.m), vehicleCamera()).has_value());
}

TEST(MapBuilder, LidarScansAreKeptByTravelNotByRate) {
  // Memory follows the path: a vehicle standing still keeps one scan, one moving 1 m per scan
  // keeps all of them, a turn on the spot keeps one per 5 degrees, a scan without a pose none.
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  b.setVehiclePoses([](double t) -> std::optional<Eigen::Isometry3d> {
    if (t >= 300) return std::nullopt;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (t < 100) return T;                                     // standing still
    if (t < 200) return T.translate(Eigen::Vector3d(t - 100, 0, 0)), T;  // 1 m per second
    T.translation() = Eigen::Vector3d(100, 0, 0);
    T.rotate(Eigen::AngleAxisd((t - 200) * 2.0 * M_PI / 180, Eigen::Vector3d::UnitZ()));  // 2 deg per second
    return T;
  });
  const std::vector<Eigen::Vector3f> scan{{5, 0, 0}, {5, 1, 0}};
  for (int t = 0; t < 20; ++t) b.addScan(t, Eigen::Isometry3d::Identity(), scan);
  EXPECT_EQ(b.scans(), 1u);
  for (int t = 100; t < 110; ++t) b.addScan(t, Eigen::Isometry3d::Identity(), scan);  // (t = 100 is where it stood)
  EXPECT_EQ(b.scans(), 10u);
  for (int t = 200; t <= 230; ++t) b.addScan(t, Eigen::Isometry3d::Identity(), scan);  // 60 degrees: every 3 s
  EXPECT_EQ(b.scans(), 10u + 11u);
  const size_t kept = b.scans();
  b.addScan(400, Eigen::Isometry3d::Identity(), scan);
  EXPECT_EQ(b.scans(), kept);
  EXPECT_EQ(b.scans() + b.scansSkipped(), 20u + 10u + 31u + 1u);
}

TEST(MapBuilder, TheBackgroundWorkerMakesTheSameMapsAsTheFrameThread) {
  // Ten keyframes 0.3 m apart, more than the worker's queue holds: the same clouds, in the same
  // order, whether they are made on the caller's thread or on the worker.
  Scene s;
  std::vector<long> kfs{s.kf};
  for (long i = 1; i < 10; ++i) {
    Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
    T_wc.translation().x() = 0.3 * static_cast<double>(i);
    kfs.push_back(s.atlas.write(s.m)->addKeyFrame(keyframe(i, T_wc)));
  }
  auto build = [&](bool background) {
    mapping::MappingParams mp = s.mp;
    mp.background = background;
    auto b = std::make_unique<mapping::MapBuilder>(mp, s.cp, s.gp, s.op, camera());
    EXPECT_EQ(b->background(), background);
    for (long k : kfs) {
      map::Event e = s.inserted();
      e.keyframes.front().id = k;
      b->onEvent(e);
    }
    return b;
  };
  const auto inline_builder = build(false), worker_builder = build(true);
  EXPECT_EQ(worker_builder->keyframeClouds(), kfs.size());  // waits for the worker
  const auto frame = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt);
  const auto a = inline_builder->assemble(*s.atlas.read(s.m), frame), b = worker_builder->assemble(*s.atlas.read(s.m), frame);
  ASSERT_GT(a.cloud.size(), 500u);
  ASSERT_EQ(a.cloud.size(), b.cloud.size());
  for (size_t i = 0; i < a.cloud.size(); ++i) ASSERT_EQ(a.cloud.xyz[i], b.cloud.xyz[i]) << i;
  ASSERT_EQ(a.grid.width(), b.grid.width());
  ASSERT_EQ(a.grid.height(), b.grid.height());
  for (int y = 0; y < a.grid.height(); ++y)
    for (int x = 0; x < a.grid.width(); ++x) ASSERT_EQ(a.grid.probability(x, y), b.grid.probability(x, y));
}

TEST(MapBuilder, TheBackgroundWorkersErrorReachesTheCallerOnce) {
  // A keyframe whose right image has another size: the worker's error is reported by the next
  // call that waits for it (here finish()), once, and the builder goes on with later keyframes.
  Scene s;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  ASSERT_TRUE(b.background());
  map::Event bad = s.inserted();
  cv::resize(bad.right, bad.right, cv::Size(160, 120));
  b.onEvent(bad);
  try {
    b.finish();
    FAIL() << "the worker's error was not reported";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("differ in size"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(b.finish());  // reported once
  b.onEvent(s.inserted());
  EXPECT_EQ(b.keyframeClouds(), 1u);
}

TEST(MapBuilder, TwoAgentsScansMergeIntoOneMapByTheirCorrectedPoses) {
  // Two agents' builders in one merged SLAM world. Each scans the same wall 5 m ahead of its
  // LiDAR; agent B stands 10 m to the side and its pose came through a correction (a known
  // rigid transform applied to its uncorrected pose), so p' = T_correction T p must hold for
  // its points. Agent B also makes no stereo clouds ([mapping] stereo_clouds = false).
  Scene s;
  mapping::MappingParams lidar_only = s.mp;
  lidar_only.stereo_clouds = false;
  mapping::MapBuilder a(s.mp, s.cp, s.gp, s.op, camera());
  mapping::MapBuilder b(lidar_only, s.cp, s.gp, s.op, camera());
  a.onEvent(s.inserted());
  b.onEvent(s.inserted());  // ignored by B: no stereo cloud
  EXPECT_EQ(a.keyframeClouds(), 1u);
  EXPECT_EQ(b.keyframeClouds(), 0u);
  Eigen::Isometry3d T_vehicle_lidar = Eigen::Isometry3d::Identity();
  T_vehicle_lidar.translation() = Eigen::Vector3d(0.5, 0, 1.9);
  std::vector<Eigen::Vector3f> wall;
  for (float y = -2; y <= 2; y += 0.05f)
    for (float z = -1.0f; z <= 0.5f; z += 0.05f) wall.emplace_back(5.0f, y, z);
  a.addScan(1.0, T_vehicle_lidar, wall);
  b.addScan(1.0, T_vehicle_lidar, wall);
  const Eigen::Isometry3d T_world_vehicle0 = vehicleCamera().inverse();
  a.setVehiclePoses([&](double) -> std::optional<Eigen::Isometry3d> { return T_world_vehicle0; });
  // B's uncorrected pose, 10 m off along the vehicle's y and turned 90 degrees; the correction
  // moves it 2 m back along x and turns it back by 90 degrees about the vehicle's z.
  Eigen::Isometry3d T_b = T_world_vehicle0;
  T_b.translate(Eigen::Vector3d(0, 10, 0));
  T_b.rotate(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  Eigen::Isometry3d correction = Eigen::Isometry3d::Identity();
  correction.translation() = T_world_vehicle0.linear() * Eigen::Vector3d(-2, 0, 0);
  const Eigen::Isometry3d T_b_corrected = correction * T_b * Eigen::Isometry3d(Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ()));
  b.setVehiclePoses([&](double) -> std::optional<Eigen::Isometry3d> { return T_b_corrected; });
  const auto frame = mapping::mapFrame(*s.atlas.read(s.m), vehicleCamera(), std::nullopt);
  const fs::path dir = fs::temp_directory_path() / "orbis_merged_maps_test";
  fs::remove_all(dir);
  const auto m = s.atlas.read(s.m);
  const auto j = mapping::MapBuilder::writeMerged({{&a, &*m, "A"}, {&b, &*m, "B"}}, frame, dir.string());
  EXPECT_EQ(j["lidar_scans"]["placed"].get<size_t>(), 2u);
  EXPECT_EQ(j["keyframes"].get<size_t>(), 1u);
  ASSERT_EQ(j["parts"].size(), 2u);
  EXPECT_EQ(j["parts"][1]["name"], "B");
  EXPECT_EQ(j["parts"][1]["lidar_scans"].get<size_t>(), 1u);
  EXPECT_EQ(j["parts"][1]["keyframe_clouds"].get<size_t>(), 0u);
  // Read the merged cloud back: A's wall at x = 5.5 around y = 0, B's at x = 3.5 around y = 10
  // (in the map frame, the first vehicle's), each as many points as its scan gave.
  const mapping::PointCloud c = mapping::readPly((dir / "cloud.ply").string());
  EXPECT_EQ(c.size(), j["points"]["map_after_voxel"].get<size_t>());
  size_t wall_a = 0, wall_b = 0, elsewhere = 0;
  for (const auto& p : c.xyz) {
    if (std::abs(p.x() - 5.5f) < 0.03f && std::abs(p.y()) <= 2.03f) ++wall_a;
    else if (std::abs(p.x() - 3.5f) < 0.03f && std::abs(p.y() - 10) <= 2.03f) ++wall_b;
    else ++elsewhere;
  }
  EXPECT_GT(wall_a, 100u);
  EXPECT_GT(wall_b, 100u);
  // The rest are A's stereo wall (5 m ahead of its camera, x = 5 in the map frame).
  EXPECT_GT(elsewhere, 100u);
  EXPECT_TRUE(fs::exists(dir / "octomap.bt"));
  EXPECT_TRUE(fs::exists(dir / "grid.pgm"));
  fs::remove_all(dir);
}

TEST(MapBuilder, ReadPlyRefusesWhatItDidNotWrite) {
  const fs::path p = fs::temp_directory_path() / "orbis_read_ply_test.ply";
  mapping::PointCloud c;
  c.xyz = {{1, 2, 3}, {4, 5, 6}};
  mapping::writePly(p.string(), c);
  const auto back = mapping::readPly(p.string());
  ASSERT_EQ(back.size(), 2u);
  EXPECT_FALSE(back.coloured());
  EXPECT_EQ(back.xyz[1], Eigen::Vector3f(4, 5, 6));
  fs::resize_file(p, fs::file_size(p) - 5);  // truncated
  EXPECT_THROW(mapping::readPly(p.string()), core::InputError);
  {
    std::ofstream f(p);
    f << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
  }
  EXPECT_THROW(mapping::readPly(p.string()), core::InputError);
  fs::remove(p);
}

TEST(MapBuilder, KeyFramesCloserThanTheCloudSpacingGetNoCloud) {
  // Keyframes 0.3 m apart along x, then one turned 20 degrees in place: with 1 m / 15 degrees
  // the clouds are at 0, 1.2, 2.4 m (the first at or beyond 1 m from the last one with a cloud)
  // and at the turn.
  Scene s;
  s.mp.cloud_min_distance_m = 1.0;
  s.mp.cloud_min_rotation_deg = 15;
  mapping::MapBuilder b(s.mp, s.cp, s.gp, s.op, camera());
  std::vector<std::pair<long, Eigen::Isometry3d>> kfs{{s.kf, Eigen::Isometry3d::Identity()}};
  for (long i = 1; i < 10; ++i) {
    Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
    T_wc.translation().x() = 0.3 * static_cast<double>(i);
    kfs.push_back({s.atlas.write(s.m)->addKeyFrame(keyframe(i, T_wc)), T_wc});
  }
  Eigen::Isometry3d turned = kfs.back().second;
  turned.linear() = Eigen::AngleAxisd(20 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  kfs.push_back({s.atlas.write(s.m)->addKeyFrame(keyframe(10, turned)), turned});
  for (const auto& [k, T_wc] : kfs) {
    map::Event e = s.inserted();
    e.keyframes.front() = {k, 0, 0.0, T_wc.inverse()};
    b.onEvent(e);
  }
  EXPECT_EQ(b.keyframeClouds(), 4u);  // 0, 1.2, 2.4 m and the turn
  const fs::path dir = fs::path(::testing::TempDir()) / "orbis_cloud_spacing";
  fs::create_directories(dir);
  const auto m = s.atlas.read(s.m);
  const auto j = b.write(*m, mapping::mapFrame(*m, vehicleCamera(), std::nullopt), dir.string());
  EXPECT_EQ(j["keyframes_without_cloud_by_spacing"].get<size_t>(), kfs.size() - 4);
}

TEST(MapBuilder, TheMapsDisparityOffsetMovesTheDenseCloud) {
  // The wall 5 m ahead is at 16 px; 0.4 px more of disparity puts it at 400 * 0.2 / 16.4 m.
  Scene s;
  s.cp.outlier_k = 0;
  mapping::MapBuilder plain(s.mp, s.cp, s.gp, s.op, camera()), shifted(s.mp, s.cp, s.gp, s.op, camera());
  plain.onEvent(s.inserted());
  map::Event e = s.inserted();
  e.disparity_offset_px = 0.4;
  shifted.onEvent(e);
  auto medianZ = [&](const mapping::MapBuilder& b) {
    const auto a = b.assemble(*s.atlas.read(s.m), mapping::MapFrame{});
    std::vector<float> z;
    for (const auto& p : a.cloud.xyz) z.push_back(p.z());
    EXPECT_GT(z.size(), 500u);
    std::nth_element(z.begin(), z.begin() + static_cast<long>(z.size() / 2), z.end());
    return static_cast<double>(z[z.size() / 2]);
  };
  EXPECT_NEAR(medianZ(plain), 5.0, 0.05);
  EXPECT_NEAR(medianZ(shifted), 80.0 / 16.4, 0.05);
}
