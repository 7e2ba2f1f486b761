// orbis compare -c a.ini -c b.ini -i log.rawlog [--gt gt.tum] [--sim-config sim.ini] [-o dir]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/eval/MapPoints.h"
#include "orbis/eval/Metrics.h"
#include "orbis/eval/PaperMetrics.h"
#include "orbis/sim/Simulator.h"
#include "orbis/io/Trajectory.h"
#include "orbis/pipeline/Run.h"

namespace fs = std::filesystem;

namespace orbis::app {

Runner addCompareVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("compare", "Run two configs on the same log and print the GPS-SLAM paper's table side by side");
  struct Options {
    std::vector<std::string> configs;
    std::string input, output = "compare", gt, sim_config;
    double error_m = 1.0;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-c,--config", o->configs, "the two INI files (A = baseline, B = candidate)")->required()->expected(2);
  cmd->add_option("-i,--input", o->input, "rawlog")->required();
  cmd->add_option("-o,--output", o->output, "folder for A/ and B/ results and compare.md");
  cmd->add_option("--gt", o->gt, "ground truth (TUM, KITTI or EuRoC CSV) for erroneous frames");
  cmd->add_option("--error-m", o->error_m, "position error above which a frame is erroneous (each map aligned on its own: SE3, Sim3 when monocular)");
  cmd->add_option("--sim-config", o->sim_config,
                  "the simulator config that made the log, for false map points (default: <log stem>.config_effective.ini beside a simulated log)");
  cmd->add_option("--set", common.overrides, "override a value in both configs: section.key=value");
  return [o, &common]() {
    struct Column {
      nlohmann::json metrics;
      long erroneous = -1;
      double false_percent = NAN;
    };
    // A simulated log has its world: false map points can be counted.
    std::optional<sim::World> world;
    std::string sim_ini = o->sim_config;
    if (sim_ini.empty()) {
      const fs::path beside = fs::path(o->input).parent_path() / (fs::path(o->input).stem().string() + ".config_effective.ini");
      if (fs::exists(beside)) {
        const auto doc = core::IniDocument::loadFile(beside.string());
        if (doc.section("sim")) sim_ini = beside.string();
      }
    }
    if (!sim_ini.empty() && !o->gt.empty()) {
      sim::SimConfig sc;
      sc.load(core::IniDocument::loadFile(sim_ini));
      world = sim::buildWorld(sc);
      std::fprintf(stderr, "compare: false map points against the world of %s\n", sim_ini.c_str());
    }
    std::vector<Column> cols;
    for (size_t k = 0; k < 2; ++k) {
      const std::string name = k == 0 ? "A" : "B";
      AppConfig cfg(o->configs[k], common.overrides);
      const auto rc = pipeline::RunConfig::load(cfg.document(), shippedVocabulary());
      const fs::path dir = fs::path(o->output) / name;
      fs::create_directories(dir);
      cfg.writeEffective((dir / "config_effective.ini").string());
      std::fprintf(stderr, "compare: %s = %s ...\n", name.c_str(), o->configs[k].c_str());
      Column c;
      try {
        c.metrics = pipeline::run(rc, o->input, dir.string()).json["gps_slam_metrics"];
      } catch (const core::InputError& e) {
        std::fprintf(stderr, "compare: %s: %s\n", name.c_str(), e.what());
        c.metrics = nlohmann::json::parse(std::ifstream(dir / "summary.json"))["gps_slam_metrics"];
      }
      if (!o->gt.empty()) {
        const auto gt = io::readTrajectory(o->gt);
        const auto est = io::readTum((dir / "trajectory_tum.txt").string());
        const auto summary = nlohmann::json::parse(std::ifstream(dir / "summary.json"));
        const bool mono = summary.value("mode", "stereo") == "monocular";
        c.erroneous = eval::erroneousFrames(gt, est, eval::readFrameMaps((dir / "frames.csv").string()), mono ? "sim3" : "se3", o->error_m);
        if (world && fs::exists(dir / "map_points.csv")) {
          const auto fp = eval::falseMapPoints(eval::readMapPoints((dir / "map_points.csv").string()),
                                               io::readTum((dir / "keyframes_tum.txt").string()), gt, *world);
          c.false_percent = fp.percent();
          c.metrics["false_map_points"] = {{"percent", fp.percent()}, {"points", fp.points}, {"false", fp.false_points},
                                           {"median_distance_m", fp.median_distance_m}, {"scale", fp.scale}};
          std::ofstream(dir / "false_map_points.json") << c.metrics["false_map_points"].dump(2) << "\n";
        }
      }
      cols.push_back(c);
    }
    struct Row {
      std::string name;
      double a, b;
      bool lower_better;
    };
    auto num = [](const nlohmann::json& j, const char* key) { return j.contains(key) ? j[key].get<double>() : NAN; };
    const auto& A = cols[0].metrics;
    const auto& B = cols[1].metrics;
    std::vector<Row> rows = {
        {"last tracked frame", num(A, "last_tracked_frame"), num(B, "last_tracked_frame"), false},
        {"times lost", num(A, "times_lost"), num(B, "times_lost"), true},
        {"lost frames", num(A, "lost_frames"), num(B, "lost_frames"), true},
        {"frames before initialisation", num(A, "frames_before_initialisation"), num(B, "frames_before_initialisation"), true},
        {"lost frames per loss", num(A, "lost_frames_per_loss"), num(B, "lost_frames_per_loss"), true},
        {"calls to TrackReferenceKeyFrame", num(A, "track_reference_keyframe_calls"), num(B, "track_reference_keyframe_calls"), true},
        {"map points", num(A, "map_points"), num(B, "map_points"), false},
        {"mean tracking time [ms]", A["tracking_ms"]["mean"].get<double>(), B["tracking_ms"]["mean"].get<double>(), true},
        {"std tracking time [ms]", A["tracking_ms"]["std"].get<double>(), B["tracking_ms"]["std"].get<double>(), true},
        {"median tracking time [ms]", A["tracking_ms"]["median"].get<double>(), B["tracking_ms"]["median"].get<double>(), true},
        {"mean relocalisation time [ms]", num(A, "relocalisation_ms_mean"), num(B, "relocalisation_ms_mean"), true}};
    auto insertAfter = [&rows](const std::string& name, Row row) {
      auto it = std::find_if(rows.begin(), rows.end(), [&](const Row& r) { return r.name == name; });
      rows.insert(it == rows.end() ? it : it + 1, std::move(row));
    };
    if (!o->gt.empty())
      insertAfter("calls to TrackReferenceKeyFrame",
                  Row{"erroneous frames (> " + std::to_string(o->error_m).substr(0, 4) + " m)", static_cast<double>(cols[0].erroneous),
                      static_cast<double>(cols[1].erroneous), true});
    if (world) insertAfter("map points", Row{"false map points [%]", cols[0].false_percent, cols[1].false_percent, true});
    std::string md = "| metric | A | B | improvement |\n|---|---|---|---|\n";
    for (const auto& r : rows) {
      char line[256];
      std::string imp = "";
      if (std::isfinite(r.a) && std::isfinite(r.b) && r.a != 0) {
        const double pct = 100.0 * (r.lower_better ? (r.a - r.b) / r.a : (r.b - r.a) / r.a);
        char buf[32];
        std::snprintf(buf, sizeof(buf), "%+.1f %%", pct);
        imp = buf;
      }
      std::snprintf(line, sizeof(line), "| %s | %.6g | %.6g | %s |\n", r.name.c_str(), r.a, r.b, imp.c_str());
      md += line;
    }
    md += "\nA = " + o->configs[0] + ", B = " + o->configs[1] + "; improvement: positive when B is better (fewer losses, less time; more tracked frames).\n";
    std::printf("%s", md.c_str());
    std::ofstream(fs::path(o->output) / "compare.md") << md;
    return 0;
  };
}

}  // namespace orbis::app
