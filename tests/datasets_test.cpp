// Every dataset folder in ../shared/datasets imports into a rawlog that `orbis inspect` and
// MRPT's `rawlog-edit --info` both read correctly; the MRPT sample rawlogs inspect correctly.
#include <nlohmann/json.hpp>

#include <cmath>

#include "Harness.h"
#include "orbis/inspect/Inspector.h"
#include "orbis/io/Trajectory.h"

using namespace orbis;
namespace fs = std::filesystem;

namespace {
nlohmann::json inspectJson(const std::string& rawlog) {
  const auto r = test::run(test::orbis() + " inspect --json " + test::quote(rawlog));
  EXPECT_EQ(r.rc, 0) << r.output;
  const auto brace = r.output.find('{');
  return nlohmann::json::parse(r.output.substr(brace));
}
const nlohmann::json& label(const nlohmann::json& j, const std::string& name) {
  for (const auto& l : j["labels"])
    if (l["label"] == name) return l;
  static const nlohmann::json none;
  ADD_FAILURE() << "no label " << name << " in " << j.dump();
  return none;
}
void expectRawlogEditAgrees(const std::string& rawlog, size_t objects) {
  if (!test::haveRawlogEdit()) {
    ADD_FAILURE() << "rawlog-edit (package mrpt-apps) is not installed: run scripts/setup.sh";
    return;
  }
  std::string out;
  EXPECT_EQ(test::rawlogEditObjects(rawlog, &out), static_cast<long>(objects)) << out;
}
/** Reads row `index` (0-based, skipping '#') of a CSV/space file as numbers. */
std::vector<double> row(const fs::path& path, size_t index, char sep) {
  std::ifstream in(path);
  std::string line;
  size_t k = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (k++ != index) continue;
    std::vector<double> v;
    std::stringstream ss(line);
    std::string f;
    while (std::getline(ss, f, sep))
      if (!f.empty()) v.push_back(std::stod(f));
    return v;
  }
  return {};
}
}  // namespace

TEST(Datasets, EurocImportsStereoImuAndCameraGroundTruth) {
  ORBIS_REQUIRE_DATASET("euroc_V1_01_micro/mav0");
  test::TempDir d("euroc");
  const auto r = test::run(test::orbis() + " import euroc " + test::quote((test::datasets() / "euroc_V1_01_micro").string()) +
                           " -o " + d / "e.rawlog" + " --gt " + d / "gt.tum");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = inspectJson(d / "e.rawlog");
  // cam0 has 95 frames, all with a cam1 partner; IMU within 1 s of the images at 200 Hz.
  EXPECT_EQ(label(j, "STEREO")["count"], 95);
  EXPECT_NEAR(label(j, "STEREO")["rate_hz"].get<double>(), 20.0, 0.01);
  EXPECT_EQ(label(j, "STEREO")["image_width"], 752);
  EXPECT_EQ(label(j, "STEREO")["images_missing"], 0);
  EXPECT_NE(label(j, "STEREO")["calibration"].get<std::string>().find("fx 458.654"), std::string::npos);
  EXPECT_NEAR(label(j, "IMU")["rate_hz"].get<double>(), 200.0, 0.1);
  EXPECT_NEAR(label(j, "IMU")["mean_gravity_m_s2"].get<double>(), 9.81, 0.1);
  EXPECT_NEAR(j["duration_s"].get<double>(), 4.7 + 1.0, 0.01);  // 94 x 50 ms of images + IMU margin
  EXPECT_EQ(j["roles"]["stereo"], "STEREO");
  expectRawlogEditAgrees(d / "e.rawlog", j["objects"].get<size_t>());

  // Ground truth as the left camera: body pose (from the CSV) composed with cam0's T_BS.
  const auto gt = io::readTum(d / "gt.tum");
  ASSERT_FALSE(gt.empty());
  const auto first = row(test::datasets() / "euroc_V1_01_micro/mav0/state_groundtruth_estimate0/data.csv", 0, ',');
  Eigen::Isometry3d body = Eigen::Isometry3d::Identity();
  body.translation() = Eigen::Vector3d(first[1], first[2], first[3]);
  body.linear() = Eigen::Quaterniond(first[4], first[5], first[6], first[7]).normalized().toRotationMatrix();
  Eigen::Matrix4d T;
  T << 0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975, 0.999557249008,
      0.0149672133247, 0.025715529948, -0.064676986768, -0.0257744366974, 0.00375618835797,
      0.999660727178, 0.00981073058949, 0, 0, 0, 1;
  // The first GT row is at the first image; earlier rows (within the margin) do not exist.
  size_t k = 0;
  while (k < gt.size() && std::abs(gt[k].time_s - first[0] * 1e-9) > 1e-6) ++k;
  ASSERT_LT(k, gt.size());
  const Eigen::Matrix4d expected = body.matrix() * T;
  EXPECT_LT((gt[k].pose.matrix() - expected).norm(), 1e-5);
  // --gt-frame body keeps the body pose.
  const auto rb = test::run(test::orbis() + " import euroc " + test::quote((test::datasets() / "euroc_V1_01_micro").string()) +
                            " -o " + d / "b.rawlog" + " --gt " + d / "gtb.tum --gt-frame body");
  ASSERT_EQ(rb.rc, 0) << rb.output;
  EXPECT_LT((io::readTum(d / "gtb.tum")[k].pose.matrix() - body.matrix()).norm(), 1e-6);
  // sensor.yaml is YAML (read by OpenCV's parser, not by searching text): the same calibration
  // written in block style and without the %YAML line imports the same; a broken one is named.
  const fs::path src = test::datasets() / "euroc_V1_01_micro/mav0";
  const fs::path copy = d.path / "copy/mav0";
  fs::create_directories(copy / "cam0");
  for (const char* sub : {"cam1", "imu0", "state_groundtruth_estimate0"}) fs::create_directory_symlink(src / sub, copy / sub);
  fs::create_directory_symlink(src / "cam0/data", copy / "cam0/data");
  fs::copy_file(src / "cam0/data.csv", copy / "cam0/data.csv");
  std::ofstream(copy / "cam0/sensor.yaml") << "# block style\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data:\n"
                                            << "    - 0.0148655429818\n    - -0.999880929698\n    - 0.00414029679422\n    - -0.0216401454975\n"
                                            << "    - 0.999557249008\n    - 0.0149672133247\n    - 0.025715529948\n    - -0.064676986768\n"
                                            << "    - -0.0257744366974\n    - 0.00375618835797\n    - 0.999660727178\n    - 0.00981073058949\n"
                                            << "    - 0.0\n    - 0.0\n    - 0.0\n    - 1.0\n"
                                            << "resolution:\n  - 752\n  - 480\nintrinsics:\n  - 458.654\n  - 457.296\n  - 367.215\n  - 248.375\n"
                                            << "distortion_model: radial-tangential\n"
                                            << "distortion_coefficients: {a: 1}\n";
  auto rc = test::run(test::orbis() + " import euroc " + test::quote((d.path / "copy").string()) + " -o " + d / "c.rawlog");
  EXPECT_EQ(rc.rc, 1) << rc.output;
  EXPECT_NE(rc.output.find("cam0/sensor.yaml: 'distortion_coefficients' is not a [..] list"), std::string::npos) << rc.output;
  {
    std::ifstream in(copy / "cam0/sensor.yaml");
    std::stringstream text;
    text << in.rdbuf();
    std::string y = text.str();
    y.replace(y.find("{a: 1}"), 6, "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]");
    std::ofstream(copy / "cam0/sensor.yaml") << y;
  }
  rc = test::run(test::orbis() + " import euroc " + test::quote((d.path / "copy").string()) + " -o " + d / "c.rawlog");
  ASSERT_EQ(rc.rc, 0) << rc.output;
  EXPECT_EQ(label(inspectJson(d / "c.rawlog"), "STEREO")["calibration"], label(j, "STEREO")["calibration"]);
  std::ofstream(copy / "cam0/sensor.yaml") << "T_BS: [1, 2\nintrinsics: {\n";
  rc = test::run(test::orbis() + " import euroc " + test::quote((d.path / "copy").string()) + " -o " + d / "c2.rawlog");
  EXPECT_EQ(rc.rc, 1) << rc.output;
  EXPECT_NE(rc.output.find("cam0/sensor.yaml: not a YAML file OpenCV can read: line 2: "), std::string::npos) << rc.output;
}

TEST(Datasets, ImporterFuzzerFindingsAreCleanErrors) {
  // Inputs found by fuzz/fuzz_import (first byte: the format, as the harness reads it; 9 is an
  // EuRoC cam0/sensor.yaml), replayed through `orbis import` in the folder layout the harness
  // uses: each must be one error naming the file, never an exception text without it.
  const fs::path dir = fs::path(ORBIS_SOURCE_DIR) / "tests/data/fuzz_regressions_import";
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    const int format = in.get() % 13;
    std::stringstream rest;
    rest << in.rdbuf();
    ASSERT_EQ(format, 9) << e.path() << ": only EuRoC sensor.yaml findings so far";
    test::TempDir d("fuzz_import_" + std::to_string(n++));
    const fs::path mav = d.path / "e/mav0";
    for (const char* cam : {"cam0", "cam1"}) {
      fs::create_directories(mav / cam / "data");
      std::ofstream(mav / cam / "data.csv") << "#timestamp [ns],filename\n1000,1000.png\n";
    }
    std::ofstream(mav / "cam0/sensor.yaml", std::ios::binary) << rest.str();
    const auto r = test::run(test::orbis() + " import euroc " + d / "e" + " -o " + d / "o.rawlog");
    EXPECT_EQ(r.rc, 1) << e.path() << ": " << r.output;
    EXPECT_NE(r.output.find("cam0/sensor.yaml: "), std::string::npos) << e.path() << ": " << r.output;
  }
  EXPECT_GE(n, 1u);
}

TEST(Datasets, KittiImportsRectifiedStereoAndPoses) {
  ORBIS_REQUIRE_DATASET("kitti_odometry_snippet");
  test::TempDir d("kitti");
  const auto src = test::datasets() / "kitti_odometry_snippet";
  const auto r = test::run(test::orbis() + " import kitti " + test::quote(src.string()) + " -o " + d / "k.rawlog" +
                           " --gt " + d / "gt.tum");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = inspectJson(d / "k.rawlog");
  EXPECT_EQ(label(j, "STEREO")["count"], 51);
  EXPECT_EQ(label(j, "STEREO")["image_width"], 1226);
  EXPECT_EQ(label(j, "STEREO")["image_height"], 370);
  const std::string calib = label(j, "STEREO")["calibration"];
  EXPECT_NE(calib.find("fx 707.091"), std::string::npos) << calib;
  EXPECT_NE(calib.find("baseline 0.5372"), std::string::npos) << calib;  // 379.8145 / 707.0912
  EXPECT_NEAR(j["duration_s"].get<double>(), 5.195994, 1e-6);
  expectRawlogEditAgrees(d / "k.rawlog", 51);
  const auto gt = io::readTum(d / "gt.tum");
  ASSERT_EQ(gt.size(), 51u);
  const auto last = row(src / "poses.txt", 50, ' ');
  EXPECT_NEAR(gt[50].pose.translation().x(), last[3], 1e-6);
  EXPECT_NEAR(gt[50].pose.translation().z(), last[11], 1e-6);
  EXPECT_NEAR(gt[50].time_s, 5.195994, 1e-6);
  // Labelled calib.txt ("P0: ...") as in the real KITTI files, and --rate without times.txt.
  const fs::path copy = d.path / "labelled";
  fs::create_directories(copy);
  fs::create_directory_symlink(fs::absolute(src / "image_l"), copy / "image_0");
  fs::create_directory_symlink(fs::absolute(src / "image_r"), copy / "image_1");
  {
    std::ifstream in(src / "calib.txt");
    std::ofstream out(copy / "calib.txt");
    std::string line;
    int i = 0;
    while (std::getline(in, line)) out << "P" << i++ << ": " << line << "\n";
  }
  const auto r2 = test::run(test::orbis() + " import kitti " + test::quote(copy.string()) + " -o " + d / "k2.rawlog --rate 5");
  ASSERT_EQ(r2.rc, 0) << r2.output;
  const auto j2 = inspectJson(d / "k2.rawlog");
  EXPECT_NEAR(j2["duration_s"].get<double>(), 50 / 5.0, 1e-6);
  EXPECT_NE(label(j2, "STEREO")["calibration"].get<std::string>().find("baseline 0.5372"), std::string::npos);
  // --embed-images: one self-contained file, no image folder, read by rawlog-edit from elsewhere.
  fs::create_directory(d.path / "self");
  const auto r3 = test::run(test::orbis() + " import kitti " + test::quote(src.string()) + " -o " + d / "self/k.rawlog --embed-images");
  ASSERT_EQ(r3.rc, 0) << r3.output;
  EXPECT_NE(r3.output.find("102 images embedded"), std::string::npos) << r3.output;
  EXPECT_FALSE(fs::exists(d.path / "self/k_Images"));
  const auto j3 = inspectJson(d / "self/k.rawlog");
  EXPECT_EQ(label(j3, "STEREO")["count"], 51);
  EXPECT_EQ(label(j3, "STEREO")["images_missing"], 0);
  if (test::haveRawlogEdit()) {
    const auto x = test::run("cd / && rawlog-edit --externalize --image-format png -i " + d / "self/k.rawlog" + " -o " + d / "ext.rawlog");
    EXPECT_NE(x.output.find("Entries converted                 : 102"), std::string::npos) << x.output;
  }
}

TEST(Datasets, KittiOxtsImportsGpsImuAndEnuGroundTruth) {
  ORBIS_REQUIRE_DATASET("kitti_raw_2011_09_29_drive_0071_oxts/oxts");
  test::TempDir d("oxts");
  const auto src = test::datasets() / "kitti_raw_2011_09_29_drive_0071_oxts";
  const auto r = test::run(test::orbis() + " import kitti-oxts " + test::quote(src.string()) + " -o " + d / "o.rawlog" +
                           " --gt " + d / "gt.tum");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = inspectJson(d / "o.rawlog");
  const auto& gps = label(j, "GPS");
  EXPECT_EQ(gps["count"], 1059);
  EXPECT_NEAR(gps["rate_hz"].get<double>(), 10.0, 0.01);
  EXPECT_NEAR(gps["track_length_m"].get<double>(), 240.0, 5.0);  // README: ~240 m
  const auto& imu = label(j, "IMU");
  EXPECT_NEAR(imu["rate_hz"].get<double>(), 100.0, 0.1);
  EXPECT_EQ(imu["count"], 11055 - 42);  // 42 repeated time stamps in oxts_100hz are dropped
  EXPECT_NEAR(imu["mean_gravity_m_s2"].get<double>(), 9.8, 0.1);
  EXPECT_NEAR(j["duration_s"].get<double>(), 110.5, 0.1);
  expectRawlogEditAgrees(d / "o.rawlog", j["objects"].get<size_t>());
  const auto gt = io::readTum(d / "gt.tum");
  ASSERT_EQ(gt.size(), 1059u);
  EXPECT_LT(gt[0].pose.translation().norm(), 1e-6);
  // yaw of the first record (field 6) is the heading in ENU.
  const auto first = row(src / "oxts/data/0000000000.txt", 0, ' ');
  EXPECT_NEAR(Eigen::Matrix3d(gt[0].pose.linear()).eulerAngles(2, 1, 0)[0], first[5], 1e-6);
}

TEST(Datasets, UavPhotosImportWithExifGpsAndScaledIntrinsics) {
  ORBIS_REQUIRE_DATASET("uav_caliterra/images");
  test::TempDir d("uav");
  const auto r = test::run(test::orbis() + " import images " +
                           test::quote((test::datasets() / "uav_caliterra/images").string()) + " -o " + d / "u.rawlog");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = inspectJson(d / "u.rawlog");
  EXPECT_EQ(label(j, "CAMERA")["count"], 67);
  EXPECT_EQ(label(j, "GPS")["count"], 67);
  EXPECT_EQ(label(j, "CAMERA")["image_width"], 1000);
  EXPECT_NEAR(label(j, "CAMERA")["rate_hz"].get<double>(), 0.5, 1e-6);  // 2 s apart
  // fx: 4.5 mm focal length on the 1/2.3" sensor (6.17 mm wide) of the SX260 HS, at 1000 px.
  const std::string calib = label(j, "CAMERA")["calibration"];
  const double fx = std::stod(calib.substr(calib.find("fx ") + 3));
  EXPECT_NEAR(fx, 4.5 * 1000 / 6.17, 0.015 * 729.3) << calib;
  EXPECT_GT(label(j, "GPS")["track_length_m"].get<double>(), 100.0);
  expectRawlogEditAgrees(d / "u.rawlog", 134);
}

TEST(Datasets, StreetPhotosWithoutTimeImportInNameOrder) {
  ORBIS_REQUIRE_DATASET("street_lund_geotagged");
  test::TempDir d("lund");
  const auto r = test::run(test::orbis() + " import images " +
                           test::quote((test::datasets() / "street_lund_geotagged").string()) + " -o " + d / "l.rawlog");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("without EXIF time"), std::string::npos) << r.output;
  const auto j = inspectJson(d / "l.rawlog");
  EXPECT_EQ(label(j, "CAMERA")["count"], 29);
  EXPECT_EQ(label(j, "GPS")["count"], 29);
  EXPECT_NEAR(label(j, "GPS")["track_length_m"].get<double>(), 200.0, 30.0);  // ~200 m of street
  expectRawlogEditAgrees(d / "l.rawlog", 58);
}

TEST(Datasets, MrptRtkLogHasThreeReceivers) {
  ORBIS_REQUIRE_DATASET("mrpt_rawlogs/test_rtk_path.rawlog");
  test::TempDir d("rtk");
  const auto path = (test::datasets() / "mrpt_rawlogs/test_rtk_path.rawlog").string();
  const auto r = test::run(test::orbis() + " inspect " + test::quote(path) + " -o " + d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(label(j, "GPS_RTK_FRONT_L")["count"], 307);
  EXPECT_EQ(label(j, "GPS_RTK_FRONT_R")["count"], 307);
  EXPECT_EQ(label(j, "GPS_RTK_REAR")["count"], 77);
  EXPECT_NEAR(label(j, "GPS_RTK_FRONT_L")["rate_hz"].get<double>(), 5.0, 0.01);
  EXPECT_NEAR(label(j, "GPS_RTK_REAR")["rate_hz"].get<double>(), 1.0, 0.01);
  EXPECT_EQ(label(j, "GPS_RTK_FRONT_L")["fix_quality"]["rtk-fixed"], 307);
  EXPECT_NEAR(j["duration_s"].get<double>(), 76.2, 0.1);
  EXPECT_TRUE(j["roles"].find("gps") == j["roles"].end());  // three receivers: ambiguous
  for (const char* f : {"gps_GPS_RTK_REAR.kml", "gps_GPS_RTK_FRONT_L.geojson", "gps_GPS_RTK_FRONT_R.csv",
                        "timeline.png", "gps_track.png", "config_effective.ini"})
    EXPECT_TRUE(fs::exists(d.path / "out" / f)) << f;
  const auto geo = nlohmann::json::parse(std::ifstream(d.path / "out/gps_GPS_RTK_FRONT_L.geojson"));
  EXPECT_EQ(geo["features"][0]["geometry"]["coordinates"].size(), 307u);
  const double lat = geo["features"][0]["geometry"]["coordinates"][0][1];
  EXPECT_NEAR(lat, 36.7, 0.1);  // Malaga
  // With the role set, it is resolved.
  const auto r2 = test::run(test::orbis() + " inspect " + test::quote(path) + " --set sensors.gps=GPS_RTK_REAR");
  EXPECT_NE(r2.output.find("gps = GPS_RTK_REAR (from config)"), std::string::npos) << r2.output;
}

TEST(Datasets, MrptLaserLogsInBothFormats) {
  ORBIS_REQUIRE_DATASET("mrpt_rawlogs/intel.rawlog");
  const auto intel = inspectJson((test::datasets() / "mrpt_rawlogs/intel.rawlog").string());
  EXPECT_EQ(label(intel, "FLASER")["count"], 13631);
  EXPECT_EQ(label(intel, "ODOMETRY")["count"], 13631);
  EXPECT_EQ(intel["roles"]["lidar"], "FLASER");
  const auto demo = inspectJson((test::datasets() / "mrpt_rawlogs/localization_demo.rawlog").string());
  EXPECT_EQ(demo["format"], "action/sensory-frame");
  EXPECT_EQ(demo["actions"], 37);
  EXPECT_EQ(demo["observations"], 37);
}

TEST(Datasets, KittiSnippetIsTrackedAccurately) {
  ORBIS_REQUIRE_DATASET("kitti_odometry_snippet");
  test::TempDir d("kitti_run");
  const auto src = (test::datasets() / "kitti_odometry_snippet").string();
  ASSERT_EQ(test::run(test::orbis() + " import kitti " + test::quote(src) + " -o " + d / "k.rawlog --gt " + d / "gt.tum").rc, 0);
  const auto r = test::runTracker("kitti_stereo.ini", d / "k.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = test::evalJson(d / "gt.tum", d / "out/trajectory_tum.txt");
  ASSERT_FALSE(j.is_null());
  // Measured 0.033-0.057 m ATE and < 0.2 % end-point drift over 59.9 m; the target is
  // 0.15 m and 1 %, which the assert keeps.
  EXPECT_EQ(j["matched_poses"], 51);
  EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 0.15);
  EXPECT_LT(j["end_point_drift_percent"].get<double>(), 1.0);
  for (const char* f : {"keyframes_tum.txt", "trajectory_kitti.txt", "frames.csv", "summary.json", "config_effective.ini"})
    EXPECT_TRUE(fs::exists(d.path / "out" / f)) << f;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["tracked_frames"], 51);
  EXPECT_EQ(s["losses"], 0);
}
