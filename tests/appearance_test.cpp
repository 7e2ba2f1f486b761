// Appearance maps end to end, through the orbis program: a simulated city drive without GPS, a
// map built from the simulator's street images of the same streets (another sun, a metre to the
// side), `orbis inspect` on the map, `orbis run` initialising the map-to-SLAM alignment and
// geo-tagging the trajectory through it, and a foreign file refused as an appearance map.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "Harness.h"
#include "orbis/eval/PaperMetrics.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;
using namespace orbis;

TEST(Appearance, ACityDriveWithoutGpsIsGeoTaggedThroughAMapOfStreetImages) {
  test::TempDir tmp("appearance");
  const fs::path log = tmp.path / "city.rawlog", map = tmp.path / "city.appmap", out = tmp.path / "run";
  const std::string src = ORBIS_SOURCE_DIR;
  auto r = test::run(test::orbis() + " simulate -q -c " + src + "/rawlogs/city_appearance.ini --set sim.duration_s=60 -o " + test::quote(log.string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  const fs::path csv = tmp.path / "city_street_images" / "street_images.csv";
  ASSERT_TRUE(fs::exists(csv));
  r = test::run(test::orbis() + " appearance build -i " + test::quote(csv.string()) + " -o " + test::quote(map.string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  r = test::run(test::orbis() + " inspect --json " + test::quote(map.string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto inspected = nlohmann::json::parse(r.output);
  EXPECT_EQ(inspected["kind"], "appearance map");
  EXPECT_EQ(inspected["entries"].get<size_t>(), test::lineCount(csv.string()) - 1);  // one per street image
  EXPECT_GT(inspected["extent_m"]["east"].get<double>() + inspected["extent_m"]["north"].get<double>(), 100.0);

  r = test::run(test::orbis() + " run -c " + src + "/share/orbis/config/sim_city_appearance.ini -i " + test::quote(log.string()) +
                " -o " + test::quote(out.string()) + " --set appearance.map_file=" + test::quote(map.string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto s = nlohmann::json::parse(test::fileText((out / "summary.json").string()));
  const auto& a = s["appearance"];
  ASSERT_TRUE(a["maps"]["0"]["initialised"].get<bool>()) << a.dump(2);
  EXPECT_GT(a["priors"].get<int>(), 50);
  EXPECT_EQ(a["geo_frame"], "appearance map");
  EXPECT_EQ(a["queries"].get<size_t>(), test::lineCount((out / "appearance_places.csv").string()) - 1);
  bool solved_with_places = false;
  for (const auto& o : s["backend"]["solves"]) solved_with_places |= o["appearance_priors"].get<int>() > 0;
  EXPECT_TRUE(solved_with_places);
  // Geo-tagged without GPS: the keyframes against the truth (measured 0.4-0.7 m here; the
  // place positions themselves are within ~3 m, street images being 10 m apart).
  ASSERT_TRUE(fs::exists(out / "keyframes_geo.csv"));
  ASSERT_TRUE(fs::exists(out / "trajectory.kml"));
  const double rmse = eval::geoKeyframeRmse((out / "keyframes_geo.csv").string(), (tmp.path / "city_origin.txt").string(),
                                            io::readTrajectory((tmp.path / "city_gt_camera.tum").string()));
  EXPECT_GT(rmse, 0.0);
  EXPECT_LT(rmse, 2.0);

  // Not an appearance map: the run refuses it naming the file, before any frame.
  r = test::run(test::orbis() + " run -c " + src + "/share/orbis/config/sim_city_appearance.ini -i " + test::quote(log.string()) +
                " -o " + test::quote((tmp.path / "bad").string()) + " --set appearance.map_file=" + test::quote(csv.string()));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find(csv.string() + ": not an Orbis appearance map"), std::string::npos) << r.output;
}

TEST(Appearance, AnOnnxNetworkDescribesTheMapAndItsQueriesThroughTheProgram) {
  // A user's network (here tests' block-mean network, made by the appearance module's
  // make_onnx.py with Debian's python3-onnx), given in the INI: the map is built with it, inspect
  // names it, queries recognise each image, and another model is refused.
  std::string py;
  for (const char* p : {"/usr/bin/python3", "python3"})
    if (test::run(std::string(p) + " -c 'import onnx'").rc == 0) {
      py = p;
      break;
    }
  if (py.empty()) {
    std::fprintf(stderr, "\n*** SKIPPING: python3-onnx not installed (scripts/setup.sh installs it) ***\n\n");
    GTEST_SKIP() << "python3-onnx not installed";
  }
  test::TempDir tmp("appearance_onnx");
  const std::string src = ORBIS_SOURCE_DIR;
  const std::string make = py + " " + src + "/modules/appearance/tests/make_onnx.py ";
  ASSERT_EQ(test::run(make + test::quote((tmp.path / "net.onnx").string()) + " 3 48 64 4").rc, 0);
  ASSERT_EQ(test::run(make + test::quote((tmp.path / "other.onnx").string()) + " 3 48 64 8").rc, 0);
  {
    std::ofstream csv(tmp.path / "images.csv");
    csv << "file,latitude_deg,longitude_deg\n";
    for (int k = 0; k < 8; ++k) {
      cv::Mat img(240, 320, CV_8UC3, cv::Scalar(40 + 20 * k, 200 - 15 * k, 90));
      cv::circle(img, cv::Point(40 * k, 120), 30, cv::Scalar(255 - 30 * k, 30 * k, 128), cv::FILLED);
      cv::rectangle(img, cv::Point(300 - 35 * k, 20), cv::Point(319, 60 + 20 * k), cv::Scalar(10, 250, 25 * k), cv::FILLED);
      cv::imwrite((tmp.path / ("p" + std::to_string(k) + ".png")).string(), img);
      csv << "p" << k << ".png," << 55.70 + 1e-4 * k << "," << 13.19 << "\n";
    }
  }
  const std::string set = " --set appearance.descriptor=onnx --set appearance.onnx_input=bgr --set appearance.image_width_px=64"
                          " --set appearance.image_height_px=48 --set appearance.pca_dims=0";
  const fs::path map = tmp.path / "net.appmap";
  auto r = test::run(test::orbis() + " appearance build -i " + test::quote((tmp.path / "images.csv").string()) + " -o " +
                     test::quote(map.string()) + set + " --set appearance.onnx_file=" + test::quote((tmp.path / "net.onnx").string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  r = test::run(test::orbis() + " inspect --json " + test::quote(map.string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["version"], 2);
  EXPECT_EQ(j["descriptor_dims"], 3 * 12 * 16);
  EXPECT_NE(j["descriptor"].get<std::string>().find("onnx"), std::string::npos) << j.dump();
  // Queried with the model moved elsewhere: the INI names it, its fingerprint is the map's.
  fs::rename(tmp.path / "net.onnx", tmp.path / "moved.onnx");
  std::string images;
  for (int k = 0; k < 8; ++k) images += " " + test::quote((tmp.path / ("p" + std::to_string(k) + ".png")).string());
  r = test::run(test::orbis() + " appearance query -m " + test::quote(map.string()) + images +
                " --set appearance.method=cosine --set appearance.onnx_file=" + test::quote((tmp.path / "moved.onnx").string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  int k = 0;
  std::istringstream out(r.output);
  for (std::string line; std::getline(out, line);) {
    if (line.empty() || line[0] != '{') continue;
    EXPECT_EQ(nlohmann::json::parse(line)["match"], k) << line;
    ++k;
  }
  EXPECT_EQ(k, 8);
  r = test::run(test::orbis() + " appearance query -m " + test::quote(map.string()) + images +
                " --set appearance.onnx_file=" + test::quote((tmp.path / "other.onnx").string()));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("not the one the appearance map was built with"), std::string::npos) << r.output;
}
