// The orbis program end to end on the bundled sample log and on files made here.
#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <nlohmann/json.hpp>

#include <sys/resource.h>

#include <set>

#include <algorithm>
#include <cmath>
#include <functional>

#include "Harness.h"
#include "orbis/io/AllocationBudget.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Trajectory.h"

using namespace orbis;
namespace fs = std::filesystem;

namespace {
const std::string kSample = std::string(ORBIS_SOURCE_DIR) + "/rawlogs/sample_gps_imu.rawlog";

/** `orbis simulate` of the car sample (rawlogs/car_stereo_gps.ini) into d/car.rawlog, `sets`
 * ("--set section.key=value ...") on top. */
std::string simulateCarCommand(const test::TempDir& d, const std::string& sets) {
  return test::orbis() + " simulate -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini -o " + d / "car.rawlog " + sets;
}
test::RunResult simulateCar(const test::TempDir& d, const std::string& sets) { return test::run(simulateCarCommand(d, sets)); }

/** A copy of d/car.rawlog as d/b/car.rawlog, each observation passed through `edit` first; the
 * images are shared through a link to the folder. */
void copyCarLog(const test::TempDir& d, const std::function<void(mrpt::obs::CObservation&)>& edit) {
  fs::create_directories(d.path / "b");
  fs::create_directory_symlink(d.path / "car_Images", d.path / "b" / "car_Images");
  io::RawlogReader in(d / "car.rawlog");
  io::RawlogWriter out(d / "b/car.rawlog");
  io::RawlogItem item;
  while (in.next(item)) {
    if (!item.observation) continue;
    edit(*item.observation);
    out.write(*item.observation);
  }
}
}

TEST(Cli, EveryVerbHasHelp) {
  for (const char* verb : {"config", "import", "inspect", "eval", "simulate", "run", "compare", "bench", "vocab train"}) {
    const auto r = test::run(test::orbis() + " " + verb + " --help");
    EXPECT_EQ(r.rc, 0) << verb << ": " << r.output;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << r.output;
  }
  EXPECT_NE(test::run(test::orbis()).rc, 0);
  EXPECT_NE(test::run(test::orbis() + " frobnicate").rc, 0);
}

TEST(Cli, ConfigDefaultsRoundTripThroughCheck) {
  test::TempDir d("config");
  const auto r = test::run(test::orbis() + " config --defaults > " + d / "defaults.ini");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto check = test::run(test::orbis() + " config --check " + d / "defaults.ini");
  EXPECT_EQ(check.rc, 0) << check.output;
  for (const char* s : {"[sensors]", "[import]", "[inspect]", "[eval]"})
    EXPECT_NE(check.output.find(s), std::string::npos) << s;
  const auto one = test::run(test::orbis() + " config --defaults --section eval");
  EXPECT_EQ(one.rc, 0);
  EXPECT_NE(one.output.find("[eval]"), std::string::npos);
  EXPECT_EQ(one.output.find("[sensors]"), std::string::npos);
}

TEST(Cli, MisspeltKeysAndSectionsAreErrorsWithSuggestions) {
  test::TempDir d("config_bad");
  std::ofstream(d / "key.ini") << "[inspect]\n; comment\ngap_factr = 4\n";
  auto r = test::run(test::orbis() + " config --check " + d / "key.ini");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.output.find("key.ini:3"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("did you mean 'gap_factor'"), std::string::npos) << r.output;
  std::ofstream(d / "section.ini") << "[sensor]\nstereo = CAM\n";
  r = test::run(test::orbis() + " inspect " + kSample + " -c " + d / "section.ini");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.output.find("did you mean 'sensors'"), std::string::npos) << r.output;
  std::ofstream(d / "range.ini") << "[inspect]\ngap_factor = 0.5\n";
  r = test::run(test::orbis() + " config --check " + d / "range.ini");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.output.find("[inspect] gap_factor = 0.5: must be > 1"), std::string::npos) << r.output;
  r = test::run(test::orbis() + " inspect " + kSample + " --set eval.align=sim4");
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.output.find("did you mean 'sim3'"), std::string::npos) << r.output;
}

TEST(Cli, IncludeAndEnvInConfigFiles) {
  test::TempDir d("config_inc");
  std::ofstream(d / "base.ini") << "[eval]\nalign = sim3\n";
  std::ofstream(d / "main.ini") << "@include base.ini\n[inspect]\ngap_factor = $env{ORBIS_TEST_GAP}\n";
  const auto r = test::run("ORBIS_TEST_GAP=5 " + test::orbis() + " config --check " + d / "main.ini");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("gap_factor = 5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("align = sim3"), std::string::npos) << r.output;
}

TEST(Cli, InspectSampleWritesEverything) {
  test::TempDir d("sample");
  const auto r = test::run(test::orbis() + " inspect " + kSample + " -o " + d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("results in"), std::string::npos);
  const auto j = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  ASSERT_EQ(j["labels"].size(), 2u);
  for (const auto& l : j["labels"]) {
    if (l["label"] == "GPS") {
      EXPECT_EQ(l["count"], 344);
      EXPECT_EQ(l["fix_quality"]["invalid"], 25);  // the 5 s outage at 5 Hz
      EXPECT_NEAR(l["rate_hz"].get<double>(), 5.0, 1e-4);  // stamps are kept to 100 ns
    } else {
      EXPECT_EQ(l["label"], "IMU");
      EXPECT_NEAR(l["mean_gravity_m_s2"].get<double>(), 9.87, 0.05);
    }
  }
  for (const char* f : {"summary.txt", "config_effective.ini", "gps_GPS.kml", "gps_GPS.geojson",
                        "gps_GPS.csv", "timeline.png", "gps_track.png"})
    EXPECT_TRUE(fs::exists(d.path / "out" / f)) << f;
  // The CSV has one row per fix with a position.
  std::ifstream csv(d / "out/gps_GPS.csv");
  size_t rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 1u + 319u);
}

TEST(Cli, TruncatedLogReportsOffsetAndKeepsSummary) {
  test::TempDir d("trunc");
  // Decompress the sample and cut it, so the cut lands inside an object.
  ASSERT_EQ(test::run("gzip -dc < " + kSample + " > " + d / "plain.rawlog").rc, 0);
  fs::resize_file(d / "plain.rawlog", fs::file_size(d / "plain.rawlog") / 2 + 7);
  const auto r = test::run(test::orbis() + " inspect " + d / "plain.rawlog" + " -o " + d / "out");
  EXPECT_EQ(r.rc, 3) << r.output;
  EXPECT_NE(r.output.find("byte offset"), std::string::npos) << r.output;
  const auto j = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_GT(j["objects"].get<int>(), 3000);
  EXPECT_FALSE(j["error"].is_null());
}

TEST(Cli, MissingInputsGetOneClearLine) {
  auto r = test::run(test::orbis() + " inspect /nonexistent/x.rawlog");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.output.find("/nonexistent/x.rawlog: rawlog not found"), std::string::npos) << r.output;
  r = test::run(test::orbis() + " import kitti /nonexistent -o /tmp/orbis_never.rawlog");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.output.find("/nonexistent: KITTI sequence folder not found"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists("/tmp/orbis_never.rawlog"));
}

TEST(Cli, VerboseSaysWhatHappensAndQuietOnlyTheResult) {
  test::TempDir d("verbosity");
  ASSERT_EQ(simulateCar(d, "-q --set sim.duration_s=3").rc, 0);
  const std::string run = test::orbis() + " run -c " + std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini -i " + d / "car.rawlog";
  const auto v = test::run(run + " -o " + d / "v -v");
  ASSERT_EQ(v.rc, 0) << v.output;
  for (const char* line : {"info: ", "31 stereo frames of STEREO, GPS GPS, IMU IMU", "info: camera 640x480 px, fx 500.00",
                           "baseline 0.540000 m", "frame 0 (t 1700000000.000 s): map 0 initialised with"})
    EXPECT_NE(v.output.find(line), std::string::npos) << line << "\n" << v.output;
  EXPECT_EQ(v.output.find("debug: "), std::string::npos) << v.output;
  const auto vv = test::run(run + " -o " + d / "vv -vv");
  EXPECT_NE(vv.output.find("debug: sensors: stereo = STEREO"), std::string::npos) << vv.output;
  // -q: errors only on stderr; the result lines stay on stdout.
  // (braces: the harness's own 2>&1 applies to the group, which sends stdout away)
  const auto q = test::run("{ " + run + " -o " + d / "q -q 2>&1 >/dev/null; }");
  EXPECT_EQ(q.rc, 0);
  EXPECT_EQ(q.output, "");
  const auto warn = test::run("{ " + run + " -o " + d / "w --set sync.lookahead_s=0.1 2>&1 >/dev/null; }");
  EXPECT_NE(warn.output.find("lookahead_s"), std::string::npos) << "a warning shows without -q: " << warn.output;
  const auto qwarn = test::run("{ " + run + " -o " + d / "qw -q --set sync.lookahead_s=0.1 2>&1 >/dev/null; }");
  EXPECT_EQ(qwarn.output, "");
  const auto qout = test::run("{ " + run + " -o " + d / "q2 -q 2>/dev/null; }");
  EXPECT_NE(qout.output.find("tracked 31 of 31 frames"), std::string::npos) << qout.output;
}

TEST(Cli, RawlogsWrittenByOrbisAreReadByRawlogEdit) {
  if (!test::haveRawlogEdit()) FAIL() << "rawlog-edit (mrpt-apps) missing: run scripts/setup.sh";
  test::TempDir d("csvlog");
  std::ofstream(d / "gps.csv") << "time_s,latitude_deg,longitude_deg,altitude_m\n1,36.7,-4.4,10\n2,36.70001,-4.4,10\n";
  ASSERT_EQ(test::run(test::orbis() + " import csv " + d / "gps.csv" + " -o " + d / "g.rawlog").rc, 0);
  EXPECT_EQ(test::rawlogEditObjects(d / "g.rawlog"), 2);
  EXPECT_EQ(test::rawlogEditObjects(kSample), 344 + 6891);
}

TEST(Cli, EvalMatchesIndependentValues) {
  test::TempDir d("eval");
  // est = gt + 0.3 m along x on even poses, -0.3 on odd: APE (no alignment) is 0.3 everywhere.
  io::Trajectory gt, est;
  for (int i = 0; i < 100; ++i) {
    io::StampedPose p;
    p.time_s = 1000.0 + 0.1 * i;
    p.pose.translation() = Eigen::Vector3d(i, 3 * std::sin(0.2 * i), 0.1 * i);
    gt.push_back(p);
    p.time_s += 0.003;
    p.pose.translation().x() += (i % 2 ? -0.3 : 0.3);
    est.push_back(p);
  }
  io::writeTum(d / "gt.tum", gt);
  io::writeKitti(d / "est_kitti.txt", est);  // KITTI has no times: evaluated by index below
  io::writeTum(d / "est.tum", est);
  auto r = test::run(test::orbis() + " eval --gt " + d / "gt.tum" + " --est " + d / "est.tum" +
                     " --align none --json --plot " + d / "plot.png");
  ASSERT_EQ(r.rc, 0) << r.output;
  auto j = nlohmann::json::parse(r.output.substr(r.output.find('{'), r.output.rfind('}') - r.output.find('{') + 1));
  EXPECT_EQ(j["matched_poses"], 100);
  EXPECT_NEAR(j["ape"]["translation_m"]["rmse"].get<double>(), 0.3, 1e-9);
  EXPECT_NEAR(j["ape"]["translation_m"]["std"].get<double>(), 0.0, 1e-9);
  // Consecutive errors flip sign: every 1-frame RPE is 0.6 m.
  EXPECT_NEAR(j["rpe_frames"]["translation_m"]["mean"].get<double>(), 0.6, 1e-9);
  EXPECT_TRUE(fs::exists(d / "plot.png"));
  // Tolerance too tight: a clear error naming both time spans.
  r = test::run(test::orbis() + " eval --gt " + d / "gt.tum" + " --est " + d / "est.tum" + " --max-dt 0.001");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.output.find("no pose pairs within"), std::string::npos) << r.output;
}

TEST(Cli, ShippedConfigsAreValidAndDefaultsAreCurrent) {
  const fs::path dir = fs::path(ORBIS_SOURCE_DIR) / "share/orbis/config";
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".ini") continue;
    ++n;
    // A sweep file is not a run config: `orbis sweep --list` checks it and every config it names.
    const bool sweep = e.path().filename().string().rfind("sweep_", 0) == 0;
    const auto r = test::run(test::orbis() + (sweep ? " sweep --list -o /tmp/unused -c " : " config --check ") + test::quote(e.path().string()));
    EXPECT_EQ(r.rc, 0) << e.path() << ": " << r.output;
  }
  EXPECT_GE(n, 3u);
  // defaults.ini is `orbis config --defaults` verbatim: regenerate it when a parameter changes.
  const auto r = test::run(test::orbis() + " config --defaults");
  std::ifstream in(dir / "defaults.ini");
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(r.output, ss.str()) << "share/orbis/config/defaults.ini is stale: run "
                                   "'orbis config --defaults > share/orbis/config/defaults.ini'";
}

TEST(Cli, OldGpsObjectsReadNoFreedMemoryUnderValgrind) {
  // MRPT 2.5 reads the Topcon PZS message of a version 5-9 CObservationGPS into memory it has
  // just freed (io/src/GpsCompat.h); a memory checker is the only way to see the fault from
  // outside. The fuzzer's input, read by the release build under valgrind: no invalid access, and
  // the same clean corrupt-object error at the same object as without valgrind.
  if (!test::haveTool("valgrind")) {
    std::fprintf(stderr, "\n*** SKIPPING: valgrind not installed (scripts/setup.sh installs it)\n");
    GTEST_SKIP() << "valgrind not installed";
  }
  // Valgrind cannot run a sanitizer build (its shadow memory); ASan checks the same input there
  // (Cli.FuzzerFindingsAreCleanErrors).
  if (!io::AllocationBudget::enforced()) GTEST_SKIP() << "sanitizer build: valgrind does not run it";
  const fs::path finding = fs::path(ORBIS_SOURCE_DIR) / "tests/data/fuzz_regressions/gps_pzs_use_after_free.rawlog";
  const auto r = test::run("ORBIS_MEMORY_LIMIT_MB=0 valgrind -q --error-exitcode=99 " + test::orbis() + " inspect " +
                           test::quote(finding.string()));
  EXPECT_EQ(r.rc, 3) << r.output;  // 99: valgrind found an invalid access
  EXPECT_EQ(r.output.find("Invalid write"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("corrupt rawlog at object #15, byte offset 5716"), std::string::npos) << r.output;
}

TEST(Cli, FuzzerFindingsAreCleanErrors) {
  // Inputs found by fuzz/fuzz_rawlog: corrupt length fields that made MRPT allocate GiBs, and a
  // corrupt matrix size in a CObservationGPS that made MRPT's aligned allocator write through null
  // (SIGSEGV) before mrpt::aligned_malloc was bounded too, and a CActionRobotMovement2D on which
  // MRPT's own serializeFrom reads through null (SIGSEGV inside MRPT: contained by the reader),
  // a particle count that makes millions of small allocations (stopped by the total budget), and
  // a version-8 CObservationGPS whose Topcon PZS message MRPT 2.5 reads into freed memory (read
  // by Orbis's own reader of old GPS objects since; the object itself is corrupt further on), and
  // a stereo observation whose embedded JPEG image is not one: libjpeg's default error handler,
  // which MRPT keeps, ended the program with exit(1) (io/src/JpegGuard.cpp makes it an error).
  const fs::path dir = fs::path(ORBIS_SOURCE_DIR) / "tests/data/fuzz_regressions";
  size_t n = 0;
  // A 2 GB address-space cap, as a user's machine might set, except in a sanitizer build (its
  // shadow memory needs terabytes of address space; scripts/sanitize.sh lifts the cap).
  const std::string cap = io::AllocationBudget::enforced() ? "2000" : "0";
  // These three are stopped by the reader's allocation budget, which a sanitizer build does not
  // have (ASan replaces operator new): there they would exhaust the machine's memory.
  const std::set<std::string> budget_only = {"action_count.rawlog", "gps_matrix_size.rawlog", "particles_count.rawlog"};
  for (const auto& e : fs::directory_iterator(dir)) {
    ++n;
    if (!io::AllocationBudget::enforced() && budget_only.count(e.path().filename().string())) continue;
    const auto r = test::run("ORBIS_MEMORY_LIMIT_MB=" + cap + " " + test::orbis() + " inspect " + test::quote(e.path().string()));
    EXPECT_EQ(r.rc, 3) << e.path() << ": " << r.output;
    EXPECT_NE(r.output.find("corrupt rawlog at object #"), std::string::npos) << r.output;
  }
  EXPECT_EQ(n, 8u);
  // Without the program's address-space cap: the reader's allocation budget stops each of them
  // before MRPT allocates (they took 3.2 GB / 28 s, 1.1 GB / 5 s under a 4 GB cap before it).
  if (!io::AllocationBudget::enforced()) GTEST_SKIP() << "allocation budget off in this build (sanitizer)";
  for (const auto& e : fs::directory_iterator(dir)) {
    rusage before{};
    getrusage(RUSAGE_SELF, &before);
    const auto start = std::chrono::steady_clock::now();
    io::RawlogReader reader(e.path().string());
    io::RawlogItem item;
    EXPECT_THROW(
        {
          while (reader.next(item)) {
          }
        },
        io::RawlogError)
        << e.path();
    rusage after{};
    getrusage(RUSAGE_SELF, &after);
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 3.0) << e.path();
    EXPECT_LT(after.ru_maxrss - before.ru_maxrss, 300 * 1024) << e.path() << ": KB more at peak";
  }
}

TEST(Cli, SimulateWritesALogThatInspectAndRawlogEditRead) {
  test::TempDir d("simulate");
  const std::string set = " --set sim.duration_s=3 --set sim_camera.width_px=320 --set sim_camera.height_px=240"
                          " --set sim_camera.fx_px=250 --set sim_camera.fy_px=250 --set sim.texture_size_px=256";
  const auto r = test::run(test::orbis() + " simulate -c " + std::string(ORBIS_SOURCE_DIR) +
                           "/rawlogs/car_stereo_gps.ini -o " + d / "car.rawlog" + set);
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto i = test::run(test::orbis() + " inspect --json " + d / "car.rawlog");
  ASSERT_EQ(i.rc, 0) << i.output;
  const auto j = nlohmann::json::parse(i.output.substr(i.output.find('{')));
  std::map<std::string, nlohmann::json> by;
  for (const auto& l : j["labels"]) by[l["label"]] = l;
  EXPECT_EQ(by["STEREO"]["count"], 31);  // 3 s at 10 Hz, both ends
  EXPECT_EQ(by["STEREO"]["images_missing"], 0);
  EXPECT_EQ(by["STEREO"]["image_width"], 320);
  EXPECT_NEAR(by["IMU"]["rate_hz"].get<double>(), 200, 0.1);
  // The car accelerates at 1.5 m/s^2 from the start: |f| = sqrt(9.81^2 + 1.5^2) = 9.924.
  EXPECT_NEAR(by["IMU"]["mean_gravity_m_s2"].get<double>(), std::hypot(9.81, 1.5), 0.02);
  EXPECT_EQ(by["GPS"]["count"], 16);
  EXPECT_NEAR(by["GPS"]["rate_hz"].get<double>(), 5, 0.01);
  EXPECT_EQ(j["roles"]["stereo"], "STEREO");
  if (test::haveRawlogEdit()) {
    EXPECT_EQ(test::rawlogEditObjects(d / "car.rawlog"), 31 + 601 + 16);
  }
  EXPECT_EQ(io::readTum(d / "car_gt_camera.tum").size(), 31u);
  EXPECT_EQ(io::readTum(d / "car_gt_body.tum").size(), 31u);
  for (const char* f : {"car_gps_truth.csv", "car_origin.txt", "car_grid.pgm", "car_grid.yaml", "car.config_effective.ini"})
    EXPECT_TRUE(fs::exists(d.path / f)) << f;
  const auto bad = test::run(test::orbis() + " simulate -o " + d / "x.rawlog --set sim_gps.outages=10-5");
  EXPECT_EQ(bad.rc, 2) << bad.output;
  EXPECT_NE(bad.output.find("start_s+length_s"), std::string::npos) << bad.output;
}

TEST(Cli, RunTracksASimulatedLogWithinAnAteBound) {
  test::TempDir d("run_sim");
  // 20 s of the car sample (201 stereo frames, ~165 m of street, accelerating from rest).
  const auto s = simulateCar(d, "--set sim.duration_s=20");
  ASSERT_EQ(s.rc, 0) << s.output;
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto j = test::evalJson(d / "car_gt_camera.tum", d / "out/trajectory_tum.txt");
  ASSERT_FALSE(j.is_null());
  EXPECT_EQ(j["matched_poses"], 201);
  // Measured on this log: ATE 0.22 m; the bound leaves a margin of about 2x.
  EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 0.5);
  EXPECT_LT(j["end_point_drift_percent"].get<double>(), 1.0);
  // The geo outputs open in GDAL (QGIS's reader): the KML's line and timed track, the GeoJSON's
  // line with every geo-referenced frame, both over the extent of trajectory_geo.csv.
  if (test::haveTool("ogrinfo")) {
    const size_t geo_rows = test::lineCount(d / "out/trajectory_geo.csv") - 1;
    const auto kml = test::run("ogrinfo -ro -so -al " + d / "out/trajectory.kml");
    EXPECT_EQ(kml.rc, 0) << kml.output;
    EXPECT_NE(kml.output.find("Feature Count: 2"), std::string::npos) << kml.output;
    const auto geojson = test::run("ogrinfo -ro -al " + d / "out/trajectory.geojson");
    EXPECT_EQ(geojson.rc, 0) << geojson.output;
    EXPECT_NE(geojson.output.find("Geometry: 3D Line String"), std::string::npos) << geojson.output;
    const auto line = geojson.output.find("LINESTRING Z (");
    ASSERT_NE(line, std::string::npos) << geojson.output;
    const std::string pts = geojson.output.substr(line, geojson.output.find(')', line) - line);
    EXPECT_EQ(static_cast<size_t>(std::count(pts.begin(), pts.end(), ',')) + 1, geo_rows);
  } else {
    std::fprintf(stderr, "\n*** SKIPPING the ogrinfo checks: gdal-bin not installed ***\n\n");
  }
  // Deterministic: a second run, with the producer thread, gives the identical trajectory and
  // keyframes.
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out2", "--threads 1").rc, 0);
  for (const char* file : {"trajectory_tum.txt", "keyframes_tum.txt", "trajectory_geo.csv"}) {
    const std::string sa = test::fileText((d.path / "out" / file).string()), sb = test::fileText((d.path / "out2" / file).string());
    EXPECT_FALSE(sa.empty()) << file;
    EXPECT_EQ(sa, sb) << file;
  }
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(d / "out2/summary.json"))["threads"], 1);
  // Real-time mode (local mapping on its own thread): not bit-identical. Measured over ten runs
  // on a loaded 2-core machine: ATE 0.09-0.46 m.
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out3", "--threads 2").rc, 0);
  const auto rt = test::evalJson(d / "car_gt_camera.tum", d / "out3/trajectory_tum.txt");
  ASSERT_FALSE(rt.is_null());
  EXPECT_EQ(rt["matched_poses"], 201);
  EXPECT_LT(rt["ape"]["translation_m"]["rmse"].get<double>(), 1.0);
  EXPECT_TRUE(nlohmann::json::parse(std::ifstream(d / "out3/summary.json"))["concurrent_mapping"].get<bool>());
}

TEST(Cli, AMissingImageCostsItsFrameAndAMissingFolderIsNamed) {
  test::TempDir d("run_missing");
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=2 --set sim_gps.enabled=false")
                .rc,
            0);
  fs::remove(d.path / "car_Images" / "000012_left.png");
  // The default: the frame is skipped with a warning that starts with the file, the run goes on.
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out");
  EXPECT_EQ(r.rc, 0) << r.output;
  const auto line = r.output.substr(r.output.find("orbis: warning: "));
  EXPECT_EQ(line.find((d.path / "car_Images" / "000012_left.png").string() + ": image file missing"), 16u) << r.output;
  const auto traj = io::readTum(d / "out/trajectory_tum.txt");
  EXPECT_EQ(traj.size(), 20u);  // 21 frames, one skipped
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["frames_skipped_missing_image"]["count"], 1);
  EXPECT_EQ(s["frames"], 20);
  // [run] missing_images = stop: the run ends there, with the results of the frames before it.
  const auto stop = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "stop", "--set run.missing_images=stop");
  EXPECT_EQ(stop.rc, 1) << stop.output;
  EXPECT_NE(stop.output.find("000012_left.png: image file missing"), std::string::npos) << stop.output;
  EXPECT_NE(stop.output.find("results for the 12 frames before it were written"), std::string::npos) << stop.output;
  EXPECT_EQ(io::readTum(d / "stop/trajectory_tum.txt").size(), 12u);
  // No image folder at all: one error naming the folder, not the first image.
  fs::rename(d.path / "car_Images", d.path / "elsewhere");
  const auto none = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "none");
  EXPECT_EQ(none.rc, 1) << none.output;
  EXPECT_NE(none.output.find("the folder of the log's external images does not exist"), std::string::npos) << none.output;
}

TEST(Cli, RunRejectsLogsWithoutStereo) {
  const auto r = test::run(test::orbis() + " run -i " + kSample + " -o /tmp/orbis_run_nostereo");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.output.find("no stereo camera"), std::string::npos) << r.output;
}

TEST(Cli, RunMonocularGpsOnASimulatedUavSurvey) {
  test::TempDir d("run_uav");
  // 60 s of the UAV sample: a nadir monocular camera at 2 Hz and GPS with 2 m noise, one survey
  // line and the first turn.
  ASSERT_EQ(test::run(test::orbis() + " simulate -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/uav_mono_gps.ini -o " +
                      d / "uav.rawlog")
                .rc,
            0);
  const auto r = test::runTracker("sim_uav_mono.ini", d / "uav.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["mode"], "monocular");
  ASSERT_EQ(s["initialisations"].size(), 1u);
  EXPECT_EQ(s["initialisations"][0]["scale_from"], "gps");  // GPS-SLAM's CreateInitialMapMonocular
  EXPECT_GE(s["tracked_frames"].get<int>(), 110);            // of 121 (the first wait for a GPS baseline)
  EXPECT_EQ(s["gps_slam_metrics"]["lost_frames"], 0);
  ASSERT_TRUE(s["gnss"]["alignment"]["valid"].get<bool>());
  EXPECT_GE(s["gnss"]["map_transforms"].get<int>(), 1);  // the map moved into ENU
  EXPECT_NEAR(s["gnss"]["alignment"]["scale"].get<double>(), 1.0, 0.02);
  // Metric and geo-referenced: the trajectory matches the truth with a rigid alignment.
  // Measured: ATE 0.21 m.
  const auto j = test::evalJson(d / "uav_gt_camera.tum", d / "out/trajectory_tum.txt");
  ASSERT_FALSE(j.is_null());
  EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 1.0);
  EXPECT_TRUE(fs::exists(d.path / "out/trajectory.kml"));
  // The paper's table with false map points, found from the simulator's config beside the log.
  const auto c = test::run(test::orbis() + " compare -c " + std::string(ORBIS_SOURCE_DIR) +
                           "/share/orbis/config/sim_uav_mono_nogps.ini -c " + std::string(ORBIS_SOURCE_DIR) +
                           "/share/orbis/config/sim_uav_mono.ini -i " + d / "uav.rawlog" + " --gt " + d / "uav_gt_camera.tum" +
                           " -o " + d / "cmp");
  ASSERT_EQ(c.rc, 0) << c.output;
  EXPECT_NE(c.output.find("| false map points [%] |"), std::string::npos) << c.output;
  const auto fp = nlohmann::json::parse(std::ifstream(d / "cmp/B/false_map_points.json"));
  EXPECT_GT(fp["points"].get<int>(), 1000);
  EXPECT_LT(fp["percent"].get<double>(), 5.0);  // measured 0.7 %
}

TEST(Cli, LoopClosingOnARevisitedBlock) {
  // Two laps around one 40 m block (743 stereo frames): the second lap closes the loop.
  test::TempDir d("loop");
  const auto s = simulateCar(d, "--set sim.duration_s=0 --set sim_world.city_blocks_x=1 --set sim_world.city_blocks_y=1"
                               " --set sim_world.city_block_m=40");
  ASSERT_EQ(s.rc, 0) << s.output;
  ASSERT_EQ(test::runTracker("sim_car_stereo_nogps.ini", d / "car.rawlog", d / "on").rc, 0);
  ASSERT_EQ(test::runTracker("sim_car_stereo_nogps.ini", d / "car.rawlog", d / "off", "--set backend.enabled=false").rc, 0);
  const auto on = test::evalJson(d / "car_gt_camera.tum", d / "on/trajectory_tum.txt");
  const auto off = test::evalJson(d / "car_gt_camera.tum", d / "off/trajectory_tum.txt");
  ASSERT_FALSE(on.is_null());
  ASSERT_FALSE(off.is_null());
  const double ate_on = on["ape"]["translation_m"]["rmse"].get<double>(), ate_off = off["ape"]["translation_m"]["rmse"].get<double>();
  std::cerr << "loop test: ATE " << ate_on << " m with the back-end, " << ate_off << " m without\n";
  const auto j = nlohmann::json::parse(std::ifstream(d / "on/summary.json"));
  const auto& b = j["backend"];
  EXPECT_TRUE(b["enabled"].get<bool>());
  EXPECT_GE(b["loops_accepted"].get<int>(), 1) << b.dump(1);
  // Each verified candidate carries its verdict.
  for (const auto& l : b["loops"]) EXPECT_FALSE(l["verdict"].get<std::string>().empty());
  // Measured: ATE 0.055 m with the loop closed, 0.131 m without (42%); the bound allows 70%.
  EXPECT_LT(ate_on, 0.7 * ate_off) << "on " << ate_on << " off " << ate_off;
  EXPECT_FALSE(nlohmann::json::parse(std::ifstream(d / "off/summary.json"))["backend"]["enabled"].get<bool>());
  // pose_graph.g2o: one vertex per keyframe; MRPT's graph-slam reads it.
  std::ifstream g2o(d.path / "on" / "pose_graph.g2o");
  ASSERT_TRUE(g2o) << "no pose_graph.g2o";
  std::string line;
  size_t vertices = 0, edges = 0;
  while (std::getline(g2o, line)) {
    vertices += line.rfind("VERTEX_SE3:QUAT ", 0) == 0;
    edges += line.rfind("EDGE_SE3:QUAT ", 0) == 0;
  }
  EXPECT_EQ(vertices, b["pose_graph"]["vertices"].get<size_t>());
  EXPECT_EQ(edges, b["pose_graph"]["edges"].get<size_t>());
  EXPECT_EQ(vertices, io::readTum(d / "on/keyframes_tum.txt").size());
  if (!test::haveGraphSlam()) {
    std::cerr << "SKIPPED (loudly): MRPT's graph-slam is not installed (Debian package mrpt-apps); pose_graph.g2o not read back\n";
    return;
  }
  const auto info = test::run("graph-slam --3d --info -i " + d / "on/pose_graph.g2o");
  ASSERT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find("Nodes count (in VERTEX2/3 entries) : " + std::to_string(vertices)), std::string::npos) << info.output;
}

TEST(Cli, DenseMapsOpenInTheirOwnTools) {
  // 10 s of the simulated city street with GPS: the maps land in ENU under run/map/.
  test::TempDir d("maps");
  const auto s = simulateCar(d, "--set sim.duration_s=10");
  ASSERT_EQ(s.rc, 0) << s.output;
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "run").rc, 0);
  const auto j = nlohmann::json::parse(std::ifstream(d / "run/summary.json"))["maps"];
  ASSERT_TRUE(j["enabled"].get<bool>()) << j.dump(1);
  EXPECT_EQ(j["frame"].get<std::string>(), "enu");
  EXPECT_EQ(j["count"].get<int>(), 1);
  EXPECT_GT(j["keyframes"].get<int>(), 10);
  EXPECT_GT(j["grid"]["occupied_cells"].get<int>(), 100);
  EXPECT_GT(j["grid"]["free_cells"].get<int>(), j["grid"]["occupied_cells"].get<int>());  // the street before the facades
  EXPECT_GT(j["points"]["ground"].get<int>(), 1000);      // the street
  EXPECT_GT(j["points"]["not_ground"].get<int>(), 1000);  // the facades
  EXPECT_LT(j["points"]["after_outlier_removal"].get<int>(), j["points"]["after_voxel"].get<int>());
  // T_trajectory_map is a rigid transform.
  Eigen::Matrix4d T;
  for (int k = 0; k < 16; ++k) T(k / 4, k % 4) = j["T_trajectory_map"][static_cast<size_t>(k)].get<double>();
  EXPECT_LT((T.topLeftCorner<3, 3>().transpose() * T.topLeftCorner<3, 3>() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  EXPECT_EQ(T.row(3), Eigen::RowVector4d(0, 0, 0, 1));
  for (const std::string f : {"cloud.ply", "grid.pgm", "grid.yaml", "grid.gridmap", "octomap.bt"})
    EXPECT_TRUE(fs::exists(d.path / "run/map" / f)) << f;
  // Each file through its own ecosystem's tool (Debian packages mrpt-apps, octomap-tools, pcl-tools).
  if (test::haveTool("ros-map-yaml2mrpt")) {
    const auto r = test::run("cd " + d / "run/map" + " && ros-map-yaml2mrpt -w -i grid.yaml");
    EXPECT_EQ(r.rc, 0) << r.output;
    EXPECT_NE(r.output.find("All done"), std::string::npos) << r.output;
  } else {
    std::cerr << "SKIPPED (loudly): ros-map-yaml2mrpt is not installed (Debian package mrpt-apps); grid.yaml not read back\n";
  }
  if (test::haveTool("convert_octree")) {
    const auto r = test::run("convert_octree " + d / "run/map/octomap.bt" + " " + d / "run/map/octomap.ot");
    EXPECT_EQ(r.rc, 0) << r.output;
    EXPECT_NE(r.output.find("Reading binary octree type OcTree"), std::string::npos) << r.output;
  } else {
    std::cerr << "SKIPPED (loudly): convert_octree is not installed (Debian package octomap-tools); octomap.bt not read back\n";
  }
  if (test::haveTool("pcl_ply2pcd")) {
    const auto r = test::run("pcl_ply2pcd " + d / "run/map/cloud.ply" + " " + d / "run/map/cloud.pcd");
    EXPECT_EQ(r.rc, 0) << r.output;
    EXPECT_NE(r.output.find(std::to_string(j["points"]["map_after_voxel"].get<size_t>()) + " points"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("x y z rgb"), std::string::npos) << r.output;
  } else {
    std::cerr << "SKIPPED (loudly): pcl_ply2pcd is not installed (Debian package pcl-tools); cloud.ply not read back\n";
  }
}

TEST(Cli, SavedMapLocalisesItsOwnLogAndRefusesBadMaps) {
  // 10 s of the simulated street with GPS (geo-aligned from 10 s on): mapped and saved,
  // described, then localised on.
  test::TempDir d("localize");
  const auto s = simulateCar(d, "--set sim.duration_s=10");
  ASSERT_EQ(s.rc, 0) << s.output;
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "run", "--save-map " + d / "car.orbismap");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto summary = nlohmann::json::parse(std::ifstream(d / "run/summary.json"));
  const auto info = test::run(test::orbis() + " inspect --json " + d / "car.orbismap");
  ASSERT_EQ(info.rc, 0) << info.output;
  const auto desc = nlohmann::json::parse(info.output.substr(info.output.find('{')));
  EXPECT_EQ(desc["format_version"].get<int>(), 1);
  EXPECT_EQ(desc["maps"][0]["keyframes"].get<size_t>(), summary["keyframes_in_map"].get<size_t>());
  EXPECT_EQ(desc["maps"][0]["map_points"].get<size_t>(), summary["map_points"].get<size_t>());
  EXPECT_TRUE(desc["geo_referenced"].get<bool>());
  const std::string cfg = std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini";
  const auto loc = test::run(test::orbis() + " localize -c " + cfg + " -m " + d / "car.orbismap" + " -i " + d / "car.rawlog" + " -o " + d / "loc");
  ASSERT_EQ(loc.rc, 0) << loc.output;
  const auto l = nlohmann::json::parse(std::ifstream(d / "loc/summary.json"));
  EXPECT_GE(l["localization"]["rate"].get<double>(), 0.95) << l["localization"].dump(1);
  EXPECT_EQ(l["keyframes_inserted"].get<int>(), 0);
  EXPECT_EQ(l["maps"]["count"].get<int>(), 1);
  EXPECT_TRUE(fs::exists(d.path / "loc/localization.csv"));
  EXPECT_TRUE(fs::exists(d.path / "loc/trajectory_geo.csv"));  // through the map's saved geo-alignment
  // Its own keyframes again, within 2 cm.
  const auto kfs = io::readTum((d.path / "run/keyframes_tum.txt").string());
  const auto est = io::readTum((d.path / "loc/trajectory_tum.txt").string());
  size_t found = 0;
  double worst = 0;
  for (const auto& k : kfs)
    for (const auto& e : est)
      if (std::abs(e.time_s - k.time_s) < 1e-4) {
        ++found;
        worst = std::max(worst, (e.pose.translation() - k.pose.translation()).norm());
      }
  EXPECT_EQ(found, kfs.size());
  EXPECT_LT(worst, 0.02);
  // A map built without GPS localises the same log (whose GPS it cannot use) too.
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "nogeo", "--set gnss.enabled=false --set mapping.enabled=false --save-map " +
                                 d / "nogeo.orbismap").rc, 0);
  const auto loc2 = test::run(test::orbis() + " localize -c " + cfg + " -m " + d / "nogeo.orbismap" + " -i " + d / "car.rawlog" + " -o " + d / "loc2");
  ASSERT_EQ(loc2.rc, 0) << loc2.output;
  EXPECT_GE(nlohmann::json::parse(std::ifstream(d / "loc2/summary.json"))["localization"]["rate"].get<double>(), 0.95);
  // A map of the log's second half only: the first frames are not in it. The tracker stays on the
  // one map (no new map after [tracking] lost_new_map_s), adds nothing, and localises once the
  // car is where the map is.
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "half",
                             "--set run.skip_frames=60 --set mapping.enabled=false --save-map " + d / "half.orbismap").rc, 0);
  const auto loc3 = test::run(test::orbis() + " localize -c " + cfg + " --set tracking.lost_new_map_s=1 -m " + d / "half.orbismap" +
                              " -i " + d / "car.rawlog" + " -o " + d / "loc3");
  ASSERT_EQ(loc3.rc, 0) << loc3.output;
  const auto l3 = nlohmann::json::parse(std::ifstream(d / "loc3/summary.json"));
  EXPECT_EQ(l3["maps"]["count"].get<int>(), 1);
  EXPECT_EQ(l3["keyframes_inserted"].get<int>(), 0);
  EXPECT_GE(l3["localization"]["localised_frames"].get<int>(), 35) << l3["localization"].dump(1);  // of the 40 mapped frames at least
  // Refusals, each naming the file: a corrupt copy, another vocabulary.
  std::string bytes;
  {
    std::ifstream in(d.path / "car.orbismap", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  bytes[bytes.size() / 3] ^= 0x01;
  std::ofstream(d.path / "corrupt.orbismap", std::ios::binary) << bytes;
  const auto bad = test::run(test::orbis() + " localize -c " + cfg + " -m " + d / "corrupt.orbismap" + " -i " + d / "car.rawlog" + " -o " + d / "bad");
  EXPECT_NE(bad.rc, 0);
  EXPECT_NE(bad.output.find("corrupt.orbismap: corrupt map file: checksum"), std::string::npos) << bad.output;
  const auto novoc = test::run(test::orbis() + " localize -c " + cfg + " --set run.vocabulary_file=none -m " + d / "car.orbismap" +
                               " -i " + d / "car.rawlog" + " -o " + d / "novoc");
  EXPECT_NE(novoc.rc, 0);
  EXPECT_NE(novoc.output.find("car.orbismap: the map was built with vocabulary orbis_k10l4.voc"), std::string::npos) << novoc.output;
}

namespace {
nlohmann::json readSummary(const std::string& path) {
  std::ifstream in(path);
  if (!in) return {};
  return nlohmann::json::parse(in, nullptr, false);
}

/** The simulated photo survey (rawlogs/uav_photo_survey.ini, `sim_set`: extra --set options)
 * tracked with sim_uav_photo_survey.ini into d/out; false when either step failed. */
bool trackSurvey(const test::TempDir& d, const std::string& sim_set) {
  const auto s = test::run(test::orbis() + " simulate -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/uav_photo_survey.ini -o " +
                           d / "s.rawlog" + sim_set);
  if (s.rc != 0) {
    ADD_FAILURE() << s.output;
    return false;
  }
  return test::runTracker("sim_uav_photo_survey.ini", d / "s.rawlog", d / "out").rc == 0;
}

/** The whole simulated survey (`sim_set` as trackSurvey's), checked: at least 95 % of the photos
 * tracked, in one map, Sim3 RMSE under 15 m. Returns the run's summary (null on failure). */
nlohmann::json expectWholeSurveyInOneMap(const test::TempDir& d, const std::string& sim_set, const char* label) {
  if (!trackSurvey(d, sim_set)) return nullptr;
  auto summary = readSummary(d / "out/summary.json");
  if (summary.is_null()) {
    ADD_FAILURE() << "no summary.json";
    return summary;
  }
  const int frames = summary["frames"].get<int>(), tracked = summary["tracked_frames"].get<int>();
  std::printf("%s: %d of %d photos tracked, %d maps\n", label, tracked, frames, summary["maps"]["count"].get<int>());
  EXPECT_GE(tracked, 0.95 * frames);
  EXPECT_EQ(summary["maps"]["count"].get<int>(), 1);
  const auto j = test::evalJson(d / "s_gt_camera.tum", d / "out/trajectory_tum.txt", "sim3");
  EXPECT_FALSE(j.is_null());
  if (!j.is_null()) EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 15.0);
  return summary;
}
}  // namespace

TEST(Cli, PhotoSurveyIsTrackedPhotoToPhoto) {
  // The first line of the simulated photo survey (rawlogs/uav_photo_survey.ini: nadir photos 40 m
  // apart at 100 m, attitude noise, no IMU): two photos share 55-65 % of their ground, three only
  // 10-30 %. With the two-view fallback (sim_uav_photo_survey.ini) every photo after the first
  // pair is tracked, and right once the map is Sim3-aligned. Measured: 25 of 26 photos, RMSE
  // 3.0 m (without the fallback: 16 photos, 156 m).
  test::TempDir d("photo_survey");
  ASSERT_TRUE(trackSurvey(d, " --set sim.duration_s=150"));
  const auto j = test::evalJson(d / "s_gt_camera.tum", d / "out/trajectory_tum.txt", "sim3");
  ASSERT_FALSE(j.is_null());
  std::printf("photo survey, two-view fallback: %d of %d photos, Sim3 RMSE %.2f m\n", j["matched_poses"].get<int>(),
              j["gt_poses"].get<int>(), j["ape"]["translation_m"]["rmse"].get<double>());
  EXPECT_GE(j["matched_poses"].get<int>(), 24);
  EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 8.0);
}

TEST(Cli, WholePhotoSurveyIsTrackedInOneMap) {
  // The whole simulated survey (88 photos, five lines and their turns; tilts of 10-14 degrees
  // between some photos leave them a third of their ground in common). Before the two-view
  // fallback tried the other model and the ground's plane, 82 photos in 2 maps (lost at two tilted
  // photos whose eight-point RANSAC found nothing); measured after: 87 in one map, Sim3 RMSE 8 m.
  test::TempDir d("photo_survey_all");
  const auto summary = expectWholeSurveyInOneMap(d, "", "whole photo survey");
  ASSERT_FALSE(summary.is_null());
  // The photo configs' pose graph is the spanning tree and the loops only (no covisibility edges:
  // the GPS priors reshape the weakly tracked map; bench survey-sim: geo RMSE 7.6 -> 3.9 m).
  const auto& b = summary["backend"];
  EXPECT_EQ(b["pose_graph"]["edges"].get<int>(), b["pose_graph"]["vertices"].get<int>() - 1 + b["loops_accepted"].get<int>());
}

TEST(Cli, GrassSurveyIsTrackedPhotoToPhotoInOneMap) {
  // The same flight over the grass texture (sparse speckles on flat grey from 100 m): 40-100
  // matches between consecutive photos. With the initialiser's thresholds (100 matches, 50
  // points) the photo-to-photo fallback refused them: 67 of 88 photos in 4 maps. Its own
  // (two_view_fallback_min_matches 50, _min_points 30): 87 in one map.
  test::TempDir d("photo_survey_grass");
  EXPECT_FALSE(expectWholeSurveyInOneMap(d, " --set sim_world.field_texture=grass", "grass photo survey").is_null());
}

TEST(Cli, StopSignalsWriteTheOutputsAndAKillKeepsTheFramesSoFar) {
  test::TempDir d("signals");
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=12")
                .rc,
            0);
  const std::string cmd = test::orbis() + " run -c " + std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini -i " +
                          d / "car.rawlog --threads 0 -o ";
  auto rowsAtLeast = [&](const std::string& out, size_t n) { return [&d, out, n] { return test::lineCount(d / (out + "/frames.csv")) > n; }; };
  // SIGTERM (a scheduler's or systemd's stop) as Ctrl-C: every output, status "interrupted".
  {
    test::Background run(cmd + d / "term", d / "term.log");
    ASSERT_TRUE(run.waitFor(rowsAtLeast("term", 15), 120)) << "no frames were written as the run went";
    run.signal(SIGTERM);
    EXPECT_EQ(run.wait(), 143);
    const auto s = readSummary(d / "term/summary.json");
    ASSERT_FALSE(s.is_null());
    EXPECT_EQ(s["status"], "interrupted");
    EXPECT_TRUE(s["interrupted"].get<bool>());
    const size_t frames = s["frames"].get<size_t>();
    EXPECT_GE(frames, 15u);
    EXPECT_LT(frames, 121u) << "the run did not stop";
    EXPECT_EQ(test::lineCount(d / "term/frames.csv"), frames + 1);
    EXPECT_EQ(io::readTum(d / "term/trajectory_tum.txt").size(), s["tracked_frames"].get<size_t>());
  }
  // SIGKILL (out of memory, a power cut): nothing can be finished, but every frame processed
  // before it is in frames.csv and trajectory_tum.txt (poses as tracked), and summary.json says
  // the run did not finish.
  {
    test::Background run(cmd + d / "kill", d / "kill.log");
    ASSERT_TRUE(run.waitFor(rowsAtLeast("kill", 15), 120));
    run.signal(SIGKILL);
    EXPECT_EQ(run.wait(), 128 + SIGKILL);
    const size_t rows = test::lineCount(d / "kill/frames.csv");
    EXPECT_GE(rows, 16u);
    const auto traj = io::readTum(d / "kill/trajectory_tum.txt");
    EXPECT_GE(traj.size() + 2, rows - 1);  // every row tracked, one frame maybe between the two writes
    const auto s = readSummary(d / "kill/summary.json");
    ASSERT_FALSE(s.is_null());
    EXPECT_EQ(s["status"], "running");
    // Those poses are the real ones: within the ATE bound of the full run.
    const auto j = test::evalJson(d / "car_gt_camera.tum", d / "kill/trajectory_tum.txt");
    ASSERT_FALSE(j.is_null());
    EXPECT_LT(j["ape"]["translation_m"]["rmse"].get<double>(), 0.5);
  }
}

TEST(Cli, SimulateAndVocabTrainStopOnSignals) {
  test::TempDir d("sim_signals");
  {
    test::Background sim(simulateCarCommand(d, "--set sim.duration_s=200"),
                         d / "sim.log");
    auto images = [&] {
      size_t n = 0;
      std::error_code ec;
      for (fs::directory_iterator it(d.path / "car_Images", ec), end; !ec && it != end; it.increment(ec)) ++n;
      return n;
    };
    ASSERT_TRUE(sim.waitFor([&] { return images() >= 20; }, 120));
    sim.signal(SIGHUP);
    EXPECT_EQ(sim.wait(), 129);
    std::ifstream log(d / "sim.log");
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("interrupted"), std::string::npos) << text;
    // A consistent shorter log: every frame in it has its ground truth.
    const auto gt = io::readTum(d / "car_gt_camera.tum");
    EXPECT_GE(gt.size(), 10u);
    EXPECT_LT(gt.size(), 2000u);
    const auto inspect = test::run(test::orbis() + " inspect --json " + d / "car.rawlog");
    ASSERT_EQ(inspect.rc, 0) << inspect.output;
    EXPECT_NE(inspect.output.find("\"count\": " + std::to_string(gt.size())), std::string::npos) << inspect.output.substr(0, 2000);
  }
  {
    // Training on many images (the folder given 100 times): interrupted, no vocabulary file.
    std::string inputs;
    for (int i = 0; i < 100; ++i) inputs += " " + d / "car_Images";
    test::Background voc(test::orbis() + " vocab train --every 1 -o " + d / "voc.bin" + inputs, d / "voc.log");
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    voc.signal(SIGINT);
    EXPECT_EQ(voc.wait(), 130);
    EXPECT_FALSE(fs::exists(d.path / "voc.bin"));
  }
}

TEST(Cli, ASecondRunIntoAFolderLeavesNoneOfTheFirstRunsOutputs) {
  test::TempDir d("rerun");
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=10")
                .rc,
            0);
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out").rc, 0);
  ASSERT_TRUE(fs::exists(d.path / "out/trajectory_geo.csv"));
  // For evo: one KITTI row per frame, and the geo-referenced frames in ENU (TUM), which lie on
  // the simulator's ENU truth up to the origins' offset (the run's origin is its first fix).
  {
    const auto first = readSummary(d / "out/summary.json");
    EXPECT_EQ(test::lineCount(d / "out/trajectory_kitti.txt"), first["frames"].get<size_t>());
    const auto enu = io::readTum(d / "out/trajectory_enu_tum.txt");
    EXPECT_EQ(enu.size(), first["gnss"]["frames_geo_referenced"].get<size_t>());
    const auto gt = io::readTum(d / "car_gt_camera.tum");
    ASSERT_EQ(gt.size(), enu.size());
    const Eigen::Vector3d offset = gt.front().pose.translation() - enu.front().pose.translation();
    double worst = 0, worst_deg = 0;
    for (size_t i = 0; i < gt.size(); ++i) {
      worst = std::max(worst, (gt[i].pose.translation() - enu[i].pose.translation() - offset).head<2>().norm());
      // The heading of the optical axis (a 10 s street leaves the roll about it loosely known).
      const Eigen::Vector3d a = gt[i].pose.linear().col(2), b = enu[i].pose.linear().col(2);
      worst_deg = std::max(worst_deg, std::abs(std::remainder(std::atan2(a.y(), a.x()) - std::atan2(b.y(), b.x()), 2 * M_PI)) * 180 / M_PI);
    }
    EXPECT_LT(worst, 8.0);      // the first fix's noise and the alignment's error
    EXPECT_LT(worst_deg, 3.0);  // the heading comes from the alignment
  }
  std::ofstream(d / "out/notes.txt") << "the user's own file\n";
  // Without GPS assistance and without dense maps: no geo files, no map folder.
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out", "--set gnss.enabled=false --set mapping.enabled=false");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("outputs of an earlier run"), std::string::npos) << r.output;
  for (const char* stale : {"trajectory_geo.csv", "keyframes_geo.csv", "trajectory.kml", "trajectory.geojson", "trajectory_enu_tum.txt",
                            "map/cloud.ply"})
    EXPECT_FALSE(fs::exists(d.path / "out" / stale)) << stale;
  EXPECT_TRUE(fs::exists(d.path / "out/notes.txt"));
  EXPECT_EQ(readSummary(d / "out/summary.json")["status"], "complete");
  // A run that fails before its first frame says so in summary.json.
  const auto bad = test::run(test::orbis() + " run -i " + d / "nothing.rawlog -o " + d / "failed");
  EXPECT_NE(bad.rc, 0);
  const auto s = readSummary(d / "failed/summary.json");
  ASSERT_FALSE(s.is_null()) << bad.output;
  EXPECT_EQ(s["status"], "failed");
  EXPECT_NE(s["error"].get<std::string>().find("nothing.rawlog"), std::string::npos) << s.dump();
}

TEST(Cli, FramesOutOfTimeOrderAndNonFiniteImuSamplesAreSkippedAndCounted) {
  test::TempDir d("time_order");
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=3")
                .rc,
            0);
  // A copy of the log in which the 10th frame's camera clock jumps back 0.5 s and one IMU sample
  // reads NaN.
  int frames = 0, imu = 0;
  copyCarLog(d, [&](mrpt::obs::CObservation& o) {
    if (dynamic_cast<mrpt::obs::CObservationStereoImages*>(&o) && ++frames == 10) o.timestamp -= std::chrono::milliseconds(500);
    if (auto* s = dynamic_cast<mrpt::obs::CObservationIMU*>(&o); s && ++imu == 40) s->set(mrpt::obs::IMU_WX, std::nan(""));
  });
  const auto r = test::runTracker("sim_car_stereo.ini", d / "b/car.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("is not after the previous frame's"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("non-finite reading"), std::string::npos) << r.output;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["frames_skipped_time_order"]["count"], 1);
  EXPECT_EQ(s["imu"]["samples_not_finite"], 1);
  EXPECT_EQ(s["frames"], 30);
  // The trajectory is in time order: orbis eval takes it.
  const auto j = test::evalJson(d / "car_gt_camera.tum", d / "out/trajectory_tum.txt");
  ASSERT_FALSE(j.is_null());
  EXPECT_EQ(j["matched_poses"], 30);
}

TEST(Cli, BadGpsFixesAreCountedAndTheRunStaysGeoReferenced) {
  test::TempDir d("bad_gps");
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=20")
                .rc,
            0);
  // One fix in ten spoilt, each way a receiver or a logger spoils them: NaN, 0/0, a 100 m jump,
  // a repeated (stale) time stamp.
  int spoilt = 0, fixes = 0;
  mrpt::Clock::time_point previous{};
  copyCarLog(d, [&](mrpt::obs::CObservation& o) {
    auto* g = dynamic_cast<mrpt::obs::CObservationGPS*>(&o);
    if (!g || !g->hasMsgClass<mrpt::obs::gnss::Message_NMEA_GGA>()) return;
    auto& f = g->getMsgByClass<mrpt::obs::gnss::Message_NMEA_GGA>().fields;
    const int k = fixes++ % 40;
    if (k == 3) f.latitude_degrees = std::nan(""), ++spoilt;
    if (k == 13) f.latitude_degrees = f.longitude_degrees = 0, ++spoilt;
    if (k == 23) f.latitude_degrees += 100.0 / 111320.0, ++spoilt;
    if (k == 33) g->timestamp = previous, ++spoilt;
    if (g->hasMsgClass<mrpt::obs::gnss::Message_NMEA_RMC>()) {
      auto& r = g->getMsgByClass<mrpt::obs::gnss::Message_NMEA_RMC>().fields;
      r.latitude_degrees = f.latitude_degrees;
      r.longitude_degrees = f.longitude_degrees;
    }
    previous = g->timestamp;
  });
  ASSERT_GE(spoilt, 8);
  const auto r = test::runTracker("sim_car_stereo.ini", d / "b/car.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  const auto& g = s["gnss"];
  // Each spoilt fix counted under its own reason (3 + 3 + 2 + 2 of 101), the rest accepted.
  EXPECT_EQ(g["rejected"]["no_position"], 3) << g.dump(2);
  EXPECT_EQ(g["rejected"]["zero_coordinates"], 3) << g.dump(2);
  EXPECT_EQ(g["rejected"]["jump"], 2) << g.dump(2);
  EXPECT_EQ(g["rejected"]["stale_or_duplicated_time"], 2) << g.dump(2);
  EXPECT_EQ(g["accepted"], 91) << g.dump(2);
  // The run stays on the GPS track: a valid alignment and every frame geo-referenced.
  EXPECT_TRUE(g["alignment"]["valid"].get<bool>()) << g.dump(2);
  EXPECT_LT(g["alignment"]["rmse_horizontal_m"].get<double>(), 4.0) << g.dump(2);
  EXPECT_EQ(g["frames_geo_referenced"], s["tracked_frames"]);
  EXPECT_EQ(test::lineCount(d / "out/trajectory_geo.csv"), s["tracked_frames"].get<size_t>() + 1);
  EXPECT_EQ(r.output.find("not geo-referenced"), std::string::npos) << r.output;
}

TEST(Cli, ARunWithoutAValidGpsAlignmentSaysWhy) {
  test::TempDir d("no_alignment");
  // 3 s from rest: too little track for an alignment.
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=3")
                .rc,
            0);
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("31 of 31 tracked frames are not geo-referenced"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("map 0 (31 frames): not enough pairs"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(d.path / "out/trajectory_geo.csv"));
  // The results line lists what was written, and only that.
  EXPECT_NE(r.output.find("pose_graph.g2o"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("trajectory.kml"), std::string::npos) << r.output;
}

TEST(Cli, AnEmptyLogAndAnImplausibleCalibrationAreProblems) {
  test::TempDir d("bad_calibration");
  std::ofstream(d / "empty.rawlog").close();
  const auto empty = test::run(test::orbis() + " inspect " + d / "empty.rawlog");
  EXPECT_NE(empty.output.find("PROBLEM: the log holds no objects"), std::string::npos) << empty.output;
  ASSERT_EQ(simulateCar(d, "--set sim.duration_s=1 --set sim_gps.enabled=false --set sim_imu.enabled=false")
                .rc,
            0);
  // The calibration's image size as 0xFFFFFFFF (a corrupt or hand-edited log).
  copyCarLog(d, [](mrpt::obs::CObservation& o) {
    if (auto* s = dynamic_cast<mrpt::obs::CObservationStereoImages*>(&o)) s->leftCamera.ncols = s->leftCamera.nrows = 0xFFFFFFFFu;
  });
  const auto inspect = test::run(test::orbis() + " inspect --json " + d / "b/car.rawlog");
  ASSERT_EQ(inspect.rc, 0) << inspect.output;
  const auto j = nlohmann::json::parse(inspect.output.substr(inspect.output.find('{')));
  ASSERT_EQ(j["problems"].size(), 1u) << j["problems"];
  EXPECT_NE(j["problems"][0].get<std::string>().find("image size 4294967295x4294967295 is not a camera's"), std::string::npos)
      << j["problems"];
  const auto r = test::runTracker("sim_car_stereo.ini", d / "b/car.rawlog", d / "out");
  EXPECT_EQ(r.rc, 1) << r.output;
  EXPECT_NE(r.output.find("left camera calibration: image size 4294967295x4294967295"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("-1x-1"), std::string::npos) << r.output;
}

TEST(Cli, InspectExportsALogsOdometryForEvalAgainstGroundTruth) {
  test::TempDir d("inspect_odometry");
  const auto s = test::run(test::orbis() + " simulate -q -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini -o " +
                           d / "o.rawlog" + " --set sim.duration_s=6 --set sim_odometry.enabled=true --set sim_camera.width_px=80"
                           " --set sim_camera.height_px=60 --set sim_camera.fx_px=60 --set sim_camera.fy_px=60 --set sim.texture_size_px=64");
  ASSERT_EQ(s.rc, 0) << s.output;
  const auto r = test::run(test::orbis() + " inspect " + d / "o.rawlog" + " -o " + d / "insp");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("odometry: 121 poses"), std::string::npos) << r.output;
  // The planar export is the simulator's odometry file in x, y and heading.
  const auto exported = io::readTum(d / "insp/odometry_ODOMETRY.tum");
  const auto simulated = io::readTum(d / "o_odometry.tum");
  ASSERT_EQ(exported.size(), 121u);
  ASSERT_EQ(simulated.size(), exported.size());
  for (size_t i = 0; i < exported.size(); ++i) {
    EXPECT_NEAR(exported[i].time_s, simulated[i].time_s, 1e-6);
    EXPECT_LT((exported[i].pose.translation().head<2>() - simulated[i].pose.translation().head<2>()).norm(), 1e-6) << i;
  }
  // And it evaluates against the ground truth like any trajectory.
  const auto e = test::evalJson(d / "o_gt_body.tum", d / "insp/odometry_ODOMETRY.tum");
  EXPECT_GT(e["matched_poses"].get<int>(), 50);
}
