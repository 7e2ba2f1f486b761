#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "orbis/core/Error.h"
#include "orbis/sweep/Sweep.h"

namespace fs = std::filesystem;
using namespace orbis;

namespace {

struct TempSweep {
  fs::path dir;
  TempSweep() {
    dir = fs::temp_directory_path() / ("orbis_sweep_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter()++));
    fs::create_directories(dir);
    std::ofstream(dir / "a.rawlog") << "x";
    std::ofstream(dir / "b.rawlog") << "x";
    std::ofstream(dir / "base.ini") << "[tracking]\n";
  }
  ~TempSweep() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  static int& counter() {
    static int c = 0;
    return c;
  }
  std::string write(const std::string& text) const {
    const fs::path p = dir / "sweep.ini";
    std::ofstream(p) << text;
    return p.string();
  }
};

const char* kSweep = R"([sweep]
name = t
repeats = 2
metrics = eval.ape.translation_m.rmse, summary.losses

[log.a]
rawlog = a.rawlog

[log.b]
rawlog = b.rawlog
ground_truth = a.rawlog

[config.base]
file = base.ini
tracking.orb_features = 1200
grid.tracking.orb_levels = 6, 8

[config.other]
file = base.ini

[grid]
stereo.max_disparity_px = 64, 96, 128
)";

}  // namespace

TEST(Sweep, ExpansionIsLogsConfigsGridPointsRepeatsInFileOrder) {
  TempSweep t;
  const auto spec = sweep::loadSweep(t.write(kSweep));
  const auto jobs = sweep::expand(spec);
  // 2 logs x (base: 2 x 3 grid points + other: 3 grid points) x 2 repeats.
  ASSERT_EQ(jobs.size(), 2u * (6 + 3) * 2);
  for (size_t i = 0; i < jobs.size(); ++i) EXPECT_EQ(jobs[i].index, i);
  EXPECT_EQ(jobs[0].log, "a");
  EXPECT_EQ(jobs[0].config, "base");
  EXPECT_EQ(jobs[0].repeat, 0);
  EXPECT_EQ(jobs[1].repeat, 1);
  // The fixed override first, then the grid point; the last grid key varies fastest.
  ASSERT_EQ(jobs[0].overrides.size(), 3u);
  EXPECT_EQ(jobs[0].overrides[0], (std::pair<std::string, std::string>("tracking.orb_features", "1200")));
  EXPECT_EQ(jobs[0].overrides[1], (std::pair<std::string, std::string>("tracking.orb_levels", "6")));
  EXPECT_EQ(jobs[0].overrides[2], (std::pair<std::string, std::string>("stereo.max_disparity_px", "64")));
  EXPECT_EQ(jobs[2].overrides[2].second, "96");
  EXPECT_EQ(jobs[6].overrides[1].second, "8");
  EXPECT_EQ(jobs[6].overrides[2].second, "64");
  EXPECT_EQ(jobs[12].config, "other");
  EXPECT_EQ(jobs[18].log, "b");
  // Ids: unique, readable, the same grid point on the same log and config differs only in its repeat.
  std::set<std::string> ids;
  for (const auto& j : jobs) ids.insert(j.id);
  EXPECT_EQ(ids.size(), jobs.size());
  EXPECT_EQ(jobs[0].id.substr(0, 7), "a-base-");
  EXPECT_EQ(jobs[0].id.substr(0, jobs[0].id.size() - 1), jobs[1].id.substr(0, jobs[1].id.size() - 1));
  EXPECT_EQ(jobs[1].id.substr(jobs[1].id.size() - 3), "-r1");
  EXPECT_NE(jobs[0].fingerprint, jobs[2].fingerprint);
  EXPECT_EQ(sweep::findJob(jobs, "5").id, jobs[5].id);
  EXPECT_EQ(sweep::findJob(jobs, jobs[7].id).index, 7u);
  EXPECT_THROW(sweep::findJob(jobs, "999"), core::ConfigError);
}

TEST(Sweep, IdsAreStableAcrossReadsAndUnchangedWhenOtherEntriesAreAdded) {
  TempSweep t;
  const auto a = sweep::expand(sweep::loadSweep(t.write(kSweep)));
  const auto b = sweep::expand(sweep::loadSweep(t.write(kSweep)));
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].id, b[i].id);
    EXPECT_EQ(a[i].fingerprint, b[i].fingerprint);
  }
  // A third log appended: the earlier jobs keep their ids (and so their finished results).
  const auto c = sweep::expand(sweep::loadSweep(t.write(std::string(kSweep) + "\n[log.c]\nrawlog = a.rawlog\n")));
  std::set<std::string> ids;
  for (const auto& j : c) ids.insert(j.id);
  for (const auto& j : a) EXPECT_TRUE(ids.count(j.id)) << j.id;
  // The config file changed: same ids, other fingerprints (a resume runs those jobs again).
  std::ofstream(t.dir / "base.ini") << "[tracking]\norb_features = 900\n";
  const auto d = sweep::expand(sweep::loadSweep(t.write(kSweep)));
  EXPECT_EQ(d[0].id, a[0].id);
  EXPECT_NE(d[0].fingerprint, a[0].fingerprint);
}

TEST(Sweep, MistakesInTheSweepFileNameFileLineAndKey) {
  TempSweep t;
  auto message = [&](const std::string& text) {
    try {
      sweep::loadSweep(t.write(text));
    } catch (const core::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  const std::string logs = "[log.a]\nrawlog = a.rawlog\n[config.c]\nfile = base.ini\n";
  EXPECT_NE(message("[sweep]\nrepeat = 2\n" + logs).find("sweep.ini:2: unknown key 'repeat' in [sweep] (did you mean 'repeats'?)"),
            std::string::npos)
      << message("[sweep]\nrepeat = 2\n" + logs);
  EXPECT_NE(message("[sweep]\nrepeats = 0\n" + logs).find("sweep.ini:2: repeats = '0'"), std::string::npos);
  EXPECT_NE(message("[log.a]\nrawlog = missing.rawlog\n[config.c]\n").find("sweep.ini:2: rawlog: no such file 'missing.rawlog'"),
            std::string::npos);
  EXPECT_NE(message("[log.a]\n[config.c]\n").find("needs exactly one of rawlog, simulate, dataset"), std::string::npos);
  EXPECT_NE(message(logs + "[confg.x]\n").find("unknown section [confg.x]"), std::string::npos);
  EXPECT_NE(message(logs + "[grid]\norb_features = 1, 2\n").find("expected <section>.<key>"), std::string::npos);
  EXPECT_NE(message(logs + "[grid]\ntracking.orb_features =\n").find("no values"), std::string::npos);
  EXPECT_NE(message("[sweep]\nab_pairs = c:d\n" + logs).find("ab_pairs: no [config.d]"), std::string::npos);
  EXPECT_NE(message("[config.c]\n").find("no [log.<name>] section"), std::string::npos);
  EXPECT_NE(message(logs + "[log.a]\nrawlog = b.rawlog\n").find("rawlog is set twice"), std::string::npos);
  EXPECT_NE(message("[log.a b]\nrawlog = a.rawlog\n[config.c]\n").find("letters, digits and _ only"), std::string::npos);
  EXPECT_NE(message(logs + "tracking.x = 1\ngrid.tracking.x = 1, 2\n").find("both a fixed value and a grid"), std::string::npos);
}

TEST(Sweep, MeasurementColumnsAreTimesAndMemoryOnly) {
  for (const char* c : {"wall_s", "peak_rss_mb", "summary.ms_per_frame.median", "summary.backend.ms_solve.max",
                        "summary.gps_slam_metrics.tracking_ms.mean", "summary.gps_slam_metrics.relocalisation_ms_mean",
                        "summary.frames_per_second"})
    EXPECT_TRUE(sweep::isMeasurement(c)) << c;
  for (const char* c : {"eval.ape.translation_m.rmse", "summary.losses", "summary.map_points", "summary.maps.files.cloud.ply",
                        "eval.start_pose_drift_percent", "summary.gnss.alignment.spread_m"})
    EXPECT_FALSE(sweep::isMeasurement(c)) << c;
}

TEST(Sweep, FlattenKeepsNumbersAndBooleans) {
  nlohmann::json out = nlohmann::json::object();
  sweep::flattenNumbers(nlohmann::json::parse(R"({"a":{"b":1.5,"c":true,"d":"x","e":[1,2]},"f":3})"), "s", out);
  EXPECT_EQ(out.size(), 3u);
  EXPECT_EQ(out["s.a.b"].get<double>(), 1.5);
  EXPECT_EQ(out["s.a.c"].get<int>(), 1);
  EXPECT_EQ(out["s.f"].get<int>(), 3);
}
