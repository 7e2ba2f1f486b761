// A long run: 3,000 frames (five minutes of driving, four laps of a block ring) localised on the
// map of the first lap. The map cannot grow there, so neither may the memory: frames.csv's
// rss_mb over the last thousand frames against the thousand after the start. Time per frame is
// the bench's (orbis bench --case soak, 10,000 frames), not a test's.
#include <cmath>

#include "Harness.h"

using namespace orbis;
namespace fs = std::filesystem;

namespace {

struct Column {
  std::vector<double> values;
  std::vector<std::string> states;
};

/** frames.csv's `name` column (and the state column). */
Column readColumn(const std::string& csv, const std::string& name) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header;
  {
    std::stringstream ss(line);
    std::string h;
    while (std::getline(ss, h, ',')) header.push_back(h);
  }
  const auto at = std::find(header.begin(), header.end(), name) - header.begin();
  const auto st = std::find(header.begin(), header.end(), "state") - header.begin();
  Column c;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string f;
    for (long i = 0; std::getline(ss, f, ','); ++i) {
      if (i == at) c.values.push_back(std::stod(f));
      if (i == st) c.states.push_back(f);
    }
  }
  return c;
}

double maxOf(const std::vector<double>& v, size_t from, size_t to) {
  double m = 0;
  for (size_t i = from; i < std::min(to, v.size()); ++i) m = std::max(m, v[i]);
  return m;
}

}  // namespace

TEST(Soak, ThreeThousandFramesOnASavedMapKeepTheMemoryFlat) {
  test::TempDir d("soak");
  // A 2x2-block ring driven for 300 s at 10 Hz, small images to keep the test short.
  const std::string sets = " --set sim.duration_s=300 --set sim_route.laps=50 --set sim_world.city_blocks_x=2 --set sim_world.city_blocks_y=2"
                           " --set sim_camera.width_px=320 --set sim_camera.height_px=240 --set sim_camera.fx_px=250 --set sim_camera.fy_px=250"
                           " --set sim.png_compression=1";
  const auto s = test::run(test::orbis() + " simulate -q -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini -o " + d / "car.rawlog" + sets);
  ASSERT_EQ(s.rc, 0) << s.output;
  // The first lap (76 s, 760 frames) and a little more: the loop closes, the map is saved.
  const auto r = test::runTracker("sim_car_stereo.ini", d / "car.rawlog", d / "lap", "--set run.max_frames=850 --set mapping.enabled=false --save-map " +
                                                                                       d / "lap.orbismap");
  ASSERT_EQ(r.rc, 0) << r.output;
  const std::string cfg = std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini";
  const auto loc = test::run(test::orbis() + " localize -q -c " + cfg + " -m " + d / "lap.orbismap" + " -i " + d / "car.rawlog" + " -o " + d / "loc");
  ASSERT_EQ(loc.rc, 0) << loc.output;
  const auto l = nlohmann::json::parse(std::ifstream(d / "loc/summary.json"));
  EXPECT_EQ(l["frames"].get<int>(), 3001);
  EXPECT_EQ(l["keyframes_inserted"].get<int>(), 0);
  EXPECT_GE(l["localization"]["rate"].get<double>(), 0.9) << l["localization"].dump(1);
  const auto rss = readColumn(d / "loc/frames.csv", "rss_mb");
  ASSERT_EQ(rss.values.size(), 3001u);
  const double early = maxOf(rss.values, 500, 1500), late = maxOf(rss.values, 2000, 3001);
  std::fprintf(stderr, "soak: resident memory %.1f MB (frames 500-1500), %.1f MB (2000-3000)\n", early, late);
  EXPECT_GT(early, 10.0);  // the column is real
  // Flat: the last thousand frames hold at most 5 % (or 8 MB) more than the thousand after the
  // start (allocator noise; a leak of a kilobyte per frame would already show 1 MB).
  EXPECT_LE(late, early + std::max(8.0, 0.05 * early)) << "memory grows while the map cannot";
}
