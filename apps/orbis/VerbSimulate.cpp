// orbis simulate -c sim.ini -o out.rawlog
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "AppConfig.h"
#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/core/Strings.h"
#include "orbis/sim/Simulator.h"

namespace fs = std::filesystem;

namespace orbis::app {

Runner addSimulateVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("simulate", "Write a synthetic log (car, UAV or orchard) with exact ground truth");
  struct Options {
    std::string output;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-o,--output", o->output, "rawlog to write (images in <name>_Images/)")->required();
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    sim::SimConfig config;
    config.load(cfg.document());
    if (common.config_path.empty())
      std::fprintf(stderr,
                   "orbis simulate: no -c: the default scenario (%s, the whole %s route%s); rawlogs/*.ini hold the "
                   "samples, --set sim.duration_s=N shortens it\n",
                   config.sim.scenario.c_str(), config.route.type.c_str(),
                   config.sim.duration_s > 0 ? (", first " + core::formatDouble(config.sim.duration_s) + " s").c_str() : "");
    const fs::path out(o->output);
    if (out.has_parent_path()) fs::create_directories(out.parent_path());
    const bool tty = ::isatty(STDERR_FILENO);
    const auto start = std::chrono::steady_clock::now();
    installStopHandlers();
    const auto result = sim::simulate(
        config, o->output,
        [&](double f) {
          if (tty) std::fprintf(stderr, "\rsimulating %s: %3.0f%%", config.sim.scenario.c_str(), 100 * f);
        },
        &stopFlag());
    if (tty) std::fprintf(stderr, "\n");
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::string effective = (out.parent_path() / (out.stem().string() + ".config_effective.ini")).string();
    cfg.writeEffective(effective);
    std::printf("simulated %s: %.1f s, %.1f m route -> %s (%.1f s wall)\n", config.sim.scenario.c_str(),
                result.duration_s, result.route_length_m, o->output.c_str(), seconds);
    std::printf("  %zu camera frames, %zu IMU samples, %zu GNSS fixes, %zu LiDAR scans%s\n", result.frames,
                result.imu_samples, result.gps_fixes, result.lidar_scans,
                result.odometry_samples ? (", " + std::to_string(result.odometry_samples) + " odometry samples").c_str() : "");
    for (const auto& f : result.files) std::printf("  %s\n", f.c_str());
    std::printf("  effective config -> %s\n", effective.c_str());
    if (result.interrupted) {
      std::fprintf(stderr, "orbis simulate: interrupted: the log ends at %.1f s (every file above is complete up to there)\n",
                   result.duration_s);
      return stopExitCode();
    }
    return 0;
  };
}

}  // namespace orbis::app
