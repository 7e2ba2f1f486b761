// The Atlas's events from a whole run on a short simulated stereo + GPS + IMU log, sequential and
// real-time: what a back-end or a mapper subscribing through run()'s attach hook receives.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <set>

#include "orbis/core/Ini.h"
#include "orbis/pipeline/FrameSource.h"
#include "orbis/pipeline/Run.h"
#include "orbis/pipeline/SlamSystem.h"
#include "orbis/sim/Simulator.h"

namespace fs = std::filesystem;
using namespace orbis;

namespace {
struct Log {
  fs::path dir = fs::temp_directory_path() / ("orbis_events_test_" + std::to_string(::getpid()));
  std::string rawlog = (dir / "car.rawlog").string();
  Log() {
    fs::create_directories(dir);
    sim::SimConfig c;
    auto doc = core::IniDocument::loadFile(std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini");
    doc.merge(core::IniDocument::parse("[sim]\nduration_s = 6\n", "test"));
    c.load(doc);
    sim::simulate(c, rawlog);
  }
  ~Log() { fs::remove_all(dir); }
};
const Log& log() {
  static const Log l;
  return l;
}
pipeline::RunConfig config() {
  auto doc = core::IniDocument::loadFile(std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini");
  return pipeline::RunConfig::load(doc, std::string(ORBIS_SOURCE_DIR) + "/share/orbis/vocab/orbis_k10l4.voc");
}

struct Seen {
  std::vector<map::Event> events;
  std::set<long> inserted, culled;
  bool out_of_order = false, image_missing = false, unknown_keyframe = false, map_readable = true;
};
}  // namespace

class Events : public ::testing::TestWithParam<int> {};

TEST_P(Events, EveryKeyFrameIsAnnouncedOnceAfterLocalMappingWithItsImagesAndSensors) {
  const int threads = GetParam();
  Seen seen;
  map::Atlas* atlas = nullptr;
  const auto s = pipeline::run(config(), log().rawlog, (log().dir / ("run" + std::to_string(threads))).string(), nullptr, {}, threads,
                               [&](pipeline::SlamSystem& system) {
                                 atlas = &system.atlas();
                                 atlas->subscribe([&](const map::Event& e) {
                                   if (!seen.events.empty() && e.sequence <= seen.events.back().sequence) seen.out_of_order = true;
                                   seen.events.push_back(e);
                                   // Delivered outside the lock: the map can be read from here.
                                   try {
                                     (void)atlas->read(e.map)->keyframes().size();
                                   } catch (...) {
                                     seen.map_readable = false;
                                   }
                                   for (const auto& k : e.keyframes) {
                                     if (e.kind == map::EventKind::KeyFrameInserted) {
                                       if (!seen.inserted.insert(k.id).second) seen.unknown_keyframe = true;  // twice
                                       if (e.left.empty() || e.right.empty()) seen.image_missing = true;
                                     } else if (!seen.inserted.count(k.id)) {
                                       seen.unknown_keyframe = true;  // refined / culled / corrected before announced
                                     }
                                     if (e.kind == map::EventKind::KeyFrameCulled) seen.culled.insert(k.id);
                                   }
                                 });
                               });
  ASSERT_GT(s.tracked, 40u);
  ASSERT_FALSE(seen.events.empty());
  EXPECT_EQ(seen.events.front().kind, map::EventKind::MapStarted);
  EXPECT_FALSE(seen.out_of_order);
  EXPECT_FALSE(seen.image_missing);
  EXPECT_FALSE(seen.unknown_keyframe);
  EXPECT_TRUE(seen.map_readable);
  // Every keyframe still in the map was announced; the culled ones were announced, then culled.
  std::map<map::EventKind, int> kinds;
  for (const auto& e : seen.events) kinds[e.kind]++;
  EXPECT_GT(kinds[map::EventKind::KeyFrameInserted], 5);
  EXPECT_GT(kinds[map::EventKind::KeyFramesRefined], 0);
  const auto& inserted = seen.events;
  size_t with_gps = 0, with_imu = 0;
  for (const auto& e : inserted)
    if (e.kind == map::EventKind::KeyFrameInserted) {
      with_gps += e.sensors.gps ? 1 : 0;
      with_imu += e.sensors.imu.empty() ? 0 : 1;
    }
  EXPECT_GT(with_gps, 0u);
  EXPECT_GT(with_imu, 0u);
  // Culled keyframes stay in the map (marked bad): sequentially every keyframe of the map was
  // announced; in real time one culled while waiting for the mapper never is.
  const size_t in_map = s.json["keyframes_in_map"].get<size_t>();
  if (threads == 0)
    EXPECT_EQ(in_map, seen.inserted.size());
  else
    EXPECT_GE(in_map, seen.inserted.size());
  EXPECT_LT(seen.culled.size(), seen.inserted.size());
}

INSTANTIATE_TEST_SUITE_P(SequentialAndRealTime, Events, ::testing::Values(0, 2));

TEST(FrameSource, StreamsFramesGpsAndImuInLogOrderWithSkipAndMax) {
  const features::OrbExtractor orb(features::OrbParams{});
  const features::StereoMatcher stereo(features::StereoParams{}, orb);
  pipeline::SourceOptions so;
  so.camera_label = "STEREO";
  so.gps_label = "GPS";
  so.imu_label = "IMU";
  auto count = [&](int skip, int max) {
    so.skip_frames = skip;
    so.max_frames = max;
    pipeline::FrameSource source(log().rawlog, so, orb, stereo);
    std::vector<long> indices;
    size_t gps = 0, imu = 0;
    double last_time = -1;
    bool ordered = true, calibrated = false;
    pipeline::FrameSource::Handlers h;
    h.gps = [&](const io::GpsFix&, const Eigen::Vector3d&) { ++gps; };
    h.imu = [&](const inertial::ImuSample& s) { imu += s.has_gyro && s.has_accel ? 1 : 0; };
    h.frame = [&](pipeline::PreparedFrame&& p) {
      ordered = ordered && p.time_s > last_time;
      last_time = p.time_s;
      if (p.first) calibrated = source.rectification().camera.baseline_m > 0;
      EXPECT_FALSE(p.frame.left.empty());
      EXPECT_FALSE(p.frame.right.empty());
      EXPECT_GT(p.stereo, 0u);
      indices.push_back(p.index);
      return true;
    };
    source.stream(h);
    EXPECT_TRUE(ordered);
    EXPECT_TRUE(calibrated);
    EXPECT_GT(gps, 0u);
    EXPECT_GT(imu, 100u);
    return indices;
  };
  const auto all = count(0, 0);
  EXPECT_EQ(all.size(), 61u);  // 0 to 6 s at 10 Hz
  const auto some = count(10, 5);
  ASSERT_EQ(some.size(), 5u);
  EXPECT_EQ(some.front(), 10);
  EXPECT_EQ(some.back(), 14);
}

TEST(Events, ASubscribersErrorEndsTheRunAtItsFrame) {
  int frames_seen = 0;
  EXPECT_THROW(pipeline::run(config(), log().rawlog, (log().dir / "failing").string(),
                             nullptr, [&](size_t done, size_t) { frames_seen = static_cast<int>(done); }, 0,
                             [](pipeline::SlamSystem& system) {
                               system.atlas().subscribe([](const map::Event& e) {
                                 if (e.kind == map::EventKind::KeyFrameInserted && e.keyframes.at(0).frame_id >= 3)
                                   throw std::runtime_error("back-end failed");
                               });
                             }),
               std::runtime_error);
  EXPECT_LT(frames_seen, 20);  // stopped at the keyframe, not at the end of the log
}
