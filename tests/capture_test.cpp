// Capture as users do it: MRPT's rawlog-grabber with Orbis's templates (share/orbis/grabber/),
// the logs it writes read by Orbis, and a stereo pair recorded as two cameras.
#include <fcntl.h>
#include <mrpt/config/CConfigFile.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <ctime>
#include <map>
#include <set>
#include <thread>

#include "Harness.h"
#include "orbis/io/Trajectory.h"

using namespace orbis;
namespace fs = std::filesystem;

namespace {

const fs::path kGrabber = fs::path(ORBIS_SOURCE_DIR) / "share/orbis/grabber";

/** A template with some of its `key = value` lines replaced (paths of this test). */
void writeTemplate(const std::string& name, const std::string& out, const std::map<std::string, std::string>& values) {
  std::ifstream in(kGrabber / name);
  std::ofstream o(out);
  std::string line;
  std::set<std::string> used;
  while (std::getline(in, line)) {
    const auto eq = line.find(" = ");
    if (eq != std::string::npos && line[0] != '#' && values.count(line.substr(0, eq))) {
      used.insert(line.substr(0, eq));
      line = line.substr(0, eq) + " = " + values.at(line.substr(0, eq));
    }
    o << line << "\n";
  }
  ASSERT_EQ(used.size(), values.size()) << name << ": a key to replace is missing";
}

/** rawlog-grabber on `ini`: its stdin stays open (it ends on a key press, or when a sensor's
 * thread ends) for at most `seconds`; returns the .rawlog it wrote under `dir`. */
std::string grab(const std::string& ini, const fs::path& dir, int seconds) {
  const auto r = test::run("cd " + test::quote(dir.string()) + " && bash -c 'timeout " + std::to_string(seconds + 10) +
                           " rawlog-grabber " + ini + " < <(sleep " + std::to_string(seconds) + ")'");
  std::string log;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".rawlog") log = e.path().string();
  EXPECT_FALSE(log.empty()) << r.output;
  return log;
}

nlohmann::json inspectJson(const std::string& rawlog, const std::string& extra = "") {
  const auto i = test::run(test::orbis() + " inspect --json " + test::quote(rawlog) + " " + extra);
  EXPECT_EQ(i.rc, 0) << i.output;
  return nlohmann::json::parse(i.output.substr(i.output.find('{')));
}

std::string nmea(const std::string& body) {
  unsigned char sum = 0;
  for (char ch : body) sum ^= static_cast<unsigned char>(ch);
  char tail[8];
  std::snprintf(tail, sizeof(tail), "*%02X\r\n", sum);
  return "$" + body + tail;
}

}  // namespace

TEST(Capture, GrabberTemplatesAreCompleteMrptConfigFiles) {
  size_t templates = 0;
  const std::set<std::string> drivers{"CCameraSensor", "CGPSInterface", "CIMUXSens_MT4"};
  for (const auto& e : fs::directory_iterator(kGrabber)) {
    if (e.path().extension() != ".ini" || e.path().stem().string().find("calibration") != std::string::npos) continue;
    ++templates;
    mrpt::config::CConfigFile cfg(e.path().string());
    std::vector<std::string> sections;
    cfg.getAllSections(sections);
    ASSERT_FALSE(cfg.read_string("global", "rawlog_prefix", "").empty()) << e.path();
    EXPECT_EQ(cfg.read_int("global", "use_sensoryframes", 1), 0) << e.path() << ": Orbis reads observations";
    size_t sensors = 0;
    for (const auto& s : sections) {
      if (s == "global") continue;
      ++sensors;
      EXPECT_TRUE(drivers.count(cfg.read_string(s, "driver", ""))) << e.path() << " [" << s << "]";
      EXPECT_FALSE(cfg.read_string(s, "sensorLabel", "").empty()) << e.path() << " [" << s << "]";
      EXPECT_GT(cfg.read_double(s, "process_rate", 0), 0) << e.path() << " [" << s << "]";
    }
    EXPECT_GE(sensors, 1u) << e.path();
  }
  EXPECT_GE(templates, 5u);
  // The example calibration is one Orbis reads.
  const auto c = test::run(test::orbis() + " config --check " + std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/grabber_stereo.ini");
  EXPECT_EQ(c.rc, 0) << c.output;
}

TEST(Capture, RawlogGrabberRecordsAnNmeaReceiverThroughTheTemplate) {
  if (!test::haveTool("rawlog-grabber")) {
    std::fprintf(stderr, "\n*** SKIPPING: rawlog-grabber (mrpt-apps) not installed ***\n\n");
    GTEST_SKIP() << "rawlog-grabber not installed";
  }
  test::TempDir d("grab_gps");
  // A pseudo-terminal plays the receiver's serial port: GGA sentences at 5 Hz, 1.11 m north each.
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  const std::string port = ::ptsname(master);
  const int slave = ::open(port.c_str(), O_RDWR | O_NOCTTY);  // held open: no hang-up between readers
  ASSERT_GE(slave, 0);
  std::atomic<bool> stop{false};
  std::atomic<int> sent{0};
  std::thread receiver([&] {
    for (int k = 0; !stop && k < 200; ++k) {
      timespec now{};
      ::clock_gettime(CLOCK_REALTIME, &now);
      std::tm utc{};
      ::gmtime_r(&now.tv_sec, &utc);
      const double lat = 36.7213 + k * 1e-5, lon = 4.4214;
      char body[160];
      std::snprintf(body, sizeof(body), "GPGGA,%02d%02d%02d.%02ld,%02d%07.4f,N,%03d%07.4f,W,1,08,0.9,545.4,M,46.9,M,,", utc.tm_hour,
                    utc.tm_min, utc.tm_sec, now.tv_nsec / 10000000, static_cast<int>(lat), (lat - static_cast<int>(lat)) * 60,
                    static_cast<int>(lon), (lon - static_cast<int>(lon)) * 60);
      const std::string s = nmea(body);
      if (::write(master, s.data(), s.size()) == static_cast<ssize_t>(s.size())) ++sent;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  });
  writeTemplate("gps_nmea.ini", d / "gps.ini", {{"COM_port_LIN", port}, {"rawlog_prefix", d / "gps"}});
  const std::string log = grab(d / "gps.ini", d.path, 4);
  stop = true;
  receiver.join();
  ::close(slave);
  ::close(master);
  ASSERT_FALSE(log.empty());
  const auto j = inspectJson(log);
  ASSERT_EQ(j["labels"].size(), 1u) << j.dump(1);
  const auto& gps = j["labels"][0];
  EXPECT_EQ(gps["label"], "GPS");
  EXPECT_EQ(gps["class"], "mrpt::obs::CObservationGPS");
  const int fixes = gps["fixes_with_position"].get<int>();
  EXPECT_GE(fixes, 10) << "of " << sent << " sentences sent";
  EXPECT_NEAR(gps["rate_hz"].get<double>(), 5, 0.5);
  // 1e-5 deg of latitude (1.109 m) every 0.2 s: 5.55 m/s, whichever sentences were read (those
  // sent before rawlog-grabber opened the port may be flushed).
  const double span_s = gps["last_time_s"].get<double>() - gps["first_time_s"].get<double>();
  ASSERT_GT(span_s, 1.0);
  EXPECT_NEAR(gps["track_length_m"].get<double>() / span_s, 5.545, 0.3);
  EXPECT_EQ(j["roles"]["gps"], "GPS");
}

TEST(Capture, RawlogGrabberReplaysAnImageFolderThatOrbisTracksWithTheCalibrationFile) {
  if (!test::haveTool("rawlog-grabber")) {
    std::fprintf(stderr, "\n*** SKIPPING: rawlog-grabber (mrpt-apps) not installed ***\n\n");
    GTEST_SKIP() << "rawlog-grabber not installed";
  }
  test::TempDir d("grab_images");
  // 60 s of the UAV sample's nadir photos; the calibration beside the log as a calibration tool
  // would write it (rawlog-grabber records none).
  ASSERT_EQ(test::run(test::orbis() + " simulate -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/uav_mono_gps.ini -o " + d / "uav.rawlog" +
                      " --set sim_camera.calibration_in_log=false")
                .rc,
            0);
  ASSERT_TRUE(fs::exists(d.path / "uav_calibration.ini"));
  fs::create_directory(d.path / "grab");
  writeTemplate("replay_image_folder.ini", d / "replay.ini",
                {{"rawlog_prefix", d / "grab/images"}, {"image_dir_url", d / "uav_Images"}, {"end_index", "120"}, {"process_rate", "20"}});
  const std::string log = grab(d / "replay.ini", d.path / "grab", 20);
  ASSERT_FALSE(log.empty());
  const auto j = inspectJson(log);
  ASSERT_EQ(j["labels"].size(), 1u) << j.dump(1);
  const int images = j["labels"][0]["count"].get<int>();
  EXPECT_GE(images, 110);  // of 121 (rawlog-grabber may lose the last as it stops)
  // Without the calibration, run refuses and says where to give it.
  const auto no = test::runTracker("sim_uav_mono_nogps.ini", log, d / "no");
  EXPECT_EQ(no.rc, 1) << no.output;
  EXPECT_NE(no.output.find("calibration_file"), std::string::npos) << no.output;
  const auto r = test::runTracker("sim_uav_mono_nogps.ini", log, d / "out", "--set sensors.calibration_file=" + d / "uav_calibration.ini");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["frames"].get<int>(), images);
  EXPECT_GE(s["tracked_frames"].get<int>(), images - 6);  // measured: all but the two of the initialisation
  // Image k of the folder is frame k: the truth re-timed with rawlog-grabber's clock, Sim3
  // (monocular, no GPS). Measured: ATE 0.22 m over a 450 m survey line and turn.
  const auto gt = io::readTum(d / "uav_gt_camera.tum");
  std::ifstream frames(d / "out/frames.csv");
  std::string line;
  std::getline(frames, line);
  io::Trajectory retimed;
  while (std::getline(frames, line)) {
    const auto c1 = line.find(','), c2 = line.find(',', c1 + 1);
    const size_t k = std::stoul(line.substr(0, c1));
    ASSERT_LT(k, gt.size());
    retimed.push_back({std::stod(line.substr(c1 + 1, c2 - c1 - 1)), gt[k].pose});
  }
  io::writeTum(d / "gt_retimed.tum", retimed);
  const auto e = test::evalJson(d / "gt_retimed.tum", d / "out/trajectory_tum.txt", "sim3");
  ASSERT_FALSE(e.is_null());
  EXPECT_LT(e["ape"]["translation_m"]["rmse"].get<double>(), 1.0);
}

TEST(Capture, AStereoPairRecordedAsTwoCamerasRunsAsTheStereoCamera) {
  test::TempDir d("two_cameras");
  const std::string car = std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini";
  const std::string sim = test::orbis() + " simulate -c " + car + " --set sim.duration_s=6 ";
  ASSERT_EQ(test::run(sim + "-o " + d / "stereo.rawlog").rc, 0);
  // The same images as two CObservationImage streams, the right one 3 ms later, without
  // calibration (as rawlog-grabber records cameras) and the calibration file beside.
  ASSERT_EQ(test::run(sim + "-o " + d / "two.rawlog --set sim_camera.stereo_as_two_images=true --set sim_camera.right_delay_ms=3"
                            " --set sim_camera.calibration_in_log=false")
                .rc,
            0);
  const auto i = inspectJson(d / "two.rawlog");
  std::map<std::string, nlohmann::json> by;
  for (const auto& l : i["labels"]) by[l["label"]] = l;
  ASSERT_EQ(by["STEREO_LEFT"]["class"], "mrpt::obs::CObservationImage");
  ASSERT_EQ(by["STEREO_RIGHT"]["count"], 61);
  // inspect says what the log needs: the pair's labels and a calibration.
  EXPECT_NE(i["role_notes"].dump().find("set [sensors] stereo_left and stereo_right"), std::string::npos) << i["role_notes"];
  EXPECT_NE(i["problems"].dump().find("no calibration in the log"), std::string::npos) << i["problems"];
  const auto ok = inspectJson(d / "two.rawlog", "--set sensors.stereo_left=STEREO_LEFT --set sensors.stereo_right=STEREO_RIGHT"
                                               " --set sensors.calibration_file=" + d / "two_calibration.ini");
  EXPECT_EQ(ok["problems"].size(), 0u) << ok["problems"];
  const std::string pair = "--set sensors.stereo= --set sensors.stereo_left=STEREO_LEFT --set sensors.stereo_right=STEREO_RIGHT";
  const std::string calib = " --set sensors.calibration_file=" + d / "two_calibration.ini";
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "stereo.rawlog", d / "a").rc, 0);
  const auto b = test::runTracker("sim_car_stereo.ini", d / "two.rawlog", d / "b", pair + calib);
  ASSERT_EQ(b.rc, 0) << b.output;
  // The same frames at the left images' times, the same calibration: the same trajectory.
  const std::string sa = test::fileText(d / "a/trajectory_tum.txt"), sb = test::fileText(d / "b/trajectory_tum.txt");
  EXPECT_EQ(test::lineCount(d / "b/trajectory_tum.txt"), 1u + 61u);  // the header, every frame
  EXPECT_EQ(sa, sb);
  const auto s = nlohmann::json::parse(std::ifstream(d / "b/summary.json"));
  EXPECT_EQ(s["stereo_images_unpaired"]["count"], 0);
  // Without the calibration file the images have none: a clear error.
  const auto no = test::runTracker("sim_car_stereo.ini", d / "two.rawlog", d / "c", pair);
  EXPECT_EQ(no.rc, 1) << no.output;
  EXPECT_NE(no.output.find("no calibration in the log"), std::string::npos) << no.output;
  // A tolerance below the 3 ms between the two: nothing pairs, each image is counted.
  const auto tight = test::runTracker("sim_car_stereo.ini", d / "two.rawlog", d / "e", pair + calib + " --set sensors.stereo_pair_tolerance_ms=1");
  const auto st = nlohmann::json::parse(std::ifstream(d / "e/summary.json"));
  EXPECT_EQ(st["frames"], 0) << tight.output;
  EXPECT_EQ(st["stereo_images_unpaired"]["count"], 122) << tight.output;
  EXPECT_NE(tight.output.find("beyond [sensors] stereo_pair_tolerance_ms"), std::string::npos) << tight.output;
  // Only one of the two labels is a configuration error.
  const auto half = test::run(test::orbis() + " config --check " + std::string(ORBIS_SOURCE_DIR) +
                              "/share/orbis/config/sim_car_stereo.ini --set sensors.stereo= --set sensors.stereo_left=STEREO_LEFT");
  EXPECT_EQ(half.rc, 2) << half.output;
  EXPECT_NE(half.output.find("set both"), std::string::npos) << half.output;
}

TEST(Capture, EmbeddedImagesMakeALogThatOpensFromAnyFolder) {
  test::TempDir d("embed");
  ASSERT_EQ(test::run(test::orbis() + " simulate -q -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini --set sim.duration_s=2 -o " +
                      d / "car.rawlog")
                .rc,
            0);
  fs::create_directory(d.path / "elsewhere");
  const auto e = test::run(test::orbis() + " import embed " + d / "car.rawlog" + " -o " + d / "elsewhere/self.rawlog");
  ASSERT_EQ(e.rc, 0) << e.output;
  EXPECT_NE(e.output.find("embedded 42 images"), std::string::npos) << e.output;  // 21 stereo pairs
  EXPECT_FALSE(fs::exists(d.path / "elsewhere/self_Images"));
  // The same frames without any image folder: the same trajectory.
  ASSERT_EQ(test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "a").rc, 0);
  const auto b = test::runTracker("sim_car_stereo.ini", d / "elsewhere/self.rawlog", d / "b");
  ASSERT_EQ(b.rc, 0) << b.output;
  const std::string sa = test::fileText(d / "a/trajectory_tum.txt"), sb = test::fileText(d / "b/trajectory_tum.txt");
  EXPECT_EQ(sa, sb);
  if (test::haveRawlogEdit()) {
    // rawlog-edit finds external images only from the log's own folder; the embedded log needs
    // none: run from elsewhere, --externalize writes every image back out of it.
    const auto x = test::run("cd / && rawlog-edit --externalize --image-format png -i " + d / "elsewhere/self.rawlog" + " -o " +
                             d / "ext.rawlog");
    EXPECT_EQ(x.rc, 0) << x.output;
    EXPECT_NE(x.output.find("Entries converted                 : 42"), std::string::npos) << x.output;
    size_t pngs = 0;
    if (fs::exists(d.path / "ext_Images"))
      for (const auto& f : fs::directory_iterator(d.path / "ext_Images")) pngs += f.path().extension() == ".png";
    EXPECT_EQ(pngs, 42u) << x.output;
  }
  // A missing image is named, and no half-embedded log is left.
  fs::remove(d.path / "car_Images/000005_right.png");
  const auto m = test::run(test::orbis() + " import embed " + d / "car.rawlog" + " -o " + d / "broken.rawlog");
  EXPECT_EQ(m.rc, 1) << m.output;
  EXPECT_NE(m.output.find("000005_right.png: image file missing"), std::string::npos) << m.output;
  EXPECT_FALSE(fs::exists(d.path / "broken.rawlog"));
}
