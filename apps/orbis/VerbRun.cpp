// orbis run -c cfg.ini -i log.rawlog -o outdir [--save-map map.orbismap]
// orbis localize -c cfg.ini -m map.orbismap -i log.rawlog -o outdir
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "AppConfig.h"
#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/pipeline/MapFile.h"
#include "orbis/pipeline/Outputs.h"
#include "orbis/pipeline/Run.h"

namespace orbis::app {
namespace {
/** The part `run` and `localize` share: the effective config next to the outputs, Ctrl-C, SIGTERM
 * and SIGHUP as a clean stop, a progress line on a terminal ("<doing>: done / total frames"). */
pipeline::RunSummary runWithProgress(const AppConfig& cfg, const pipeline::RunConfig& rc, const std::string& input,
                                     const std::string& output, int threads, const pipeline::RunOptions& options, const char* doing) {
  std::filesystem::create_directories(output);
  cfg.writeEffective((std::filesystem::path(output) / "config_effective.ini").string());
  installStopHandlers();
  // The progress line: on a terminal every 10 frames, with the rate and the time left; else
  // (a log file, a batch job) one line every 30 s. -q: none.
  const bool tty = ::isatty(STDERR_FILENO);
  const bool show = core::logLevel() >= core::LogLevel::Warn;
  const auto start = std::chrono::steady_clock::now();
  auto last_line = start;
  const auto s = pipeline::run(rc, input, output, &stopFlag(), [&](size_t done, size_t total) {
    if (!show) return;
    const auto now = std::chrono::steady_clock::now();
    const bool due = tty ? done % 10 == 0 || done == total : now - last_line >= std::chrono::seconds(30);
    if (!due) return;
    last_line = now;
    const double elapsed = std::chrono::duration<double>(now - start).count();
    const double fps = elapsed > 0 ? done / elapsed : 0;
    char eta[64] = "";
    if (fps > 0 && total > done) std::snprintf(eta, sizeof(eta), ", %.0f s left", (total - done) / fps);
    std::fprintf(stderr, tty ? "\r%s: %zu / %zu frames, %.1f frames/s%s   " : "%s: %zu / %zu frames, %.1f frames/s%s\n", doing, done,
                 total, fps, eta);
  }, threads, {}, options);
  if (tty && show) std::fprintf(stderr, "\n");
  return s;
}
/** "results in dir/: ..." with the files the run wrote. */
void printResults(const std::string& dir) {
  std::string files;
  for (const auto& name : pipeline::runOutputNames())
    if (std::filesystem::exists(std::filesystem::path(dir) / name)) files += " " + name;
  std::printf("results in %s/:%s config_effective.ini\n", dir.c_str(), files.c_str());
}
}  // namespace

Runner addRunVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("run", "Track a stereo or monocular rawlog (GPS-assisted when it has GPS) and write the trajectory, keyframes, map points and per-frame statistics");
  struct Options {
    std::string input, output, save_map;
    int threads = 1;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-i,--input", o->input, "rawlog")->required();
  cmd->add_option("-o,--output", o->output, "output folder")->required();
  cmd->add_option("--threads", o->threads,
                  "0: everything on this thread, in order (sequential). 1 (default): log reading and feature extraction run "
                  "ahead of tracking through a bounded queue of 2 frames (results identical to sequential; left and right "
                  "ORB, dense clouds and the deferred local BA use other cores in both). 2 or more: also local mapping on "
                  "its own thread, fed by a bounded keyframe queue (real-time mode, like ORB-SLAM; not deterministic)");
  cmd->add_option("--save-map", o->save_map,
                  "also save the maps (keyframes, map points, descriptors, keyframe database, covisibility, spanning tree, "
                  "geo-alignment, vocabulary identity, dense maps) to this .orbismap file, for orbis localize and orbis inspect");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    const pipeline::RunConfig rc = pipeline::RunConfig::load(cfg.document(), shippedVocabulary());
    pipeline::RunOptions options;
    options.save_map = o->save_map;
    const auto s = runWithProgress(cfg, rc, o->input, o->output, o->threads, options, "tracking");
    std::printf("tracked %zu of %zu frames (%zu losses), %zu keyframes, %zu map points, %.1f ms/frame median\n", s.tracked,
                s.frames, s.losses, s.keyframes, s.map_points, s.median_ms);
    printResults(o->output);
    if (!o->save_map.empty()) std::printf("map saved to %s\n", o->save_map.c_str());
    return stopExitCode();
  };
}

Runner addLocalizeVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("localize", "Localise a rawlog on a saved map (orbis run --save-map) without adding to it: trajectory, "
                                             "per-frame localised flag and success rate per segment");
  struct Options {
    std::string map, input, output;
    int threads = 1;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-m,--map", o->map, "the .orbismap file")->required();
  cmd->add_option("-i,--input", o->input, "rawlog")->required();
  cmd->add_option("-o,--output", o->output, "output folder")->required();
  cmd->add_option("--threads", o->threads, "0: sequential; 1 (default): log reading and feature extraction ahead of tracking (same results)");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    const pipeline::RunConfig rc = pipeline::RunConfig::load(cfg.document(), shippedVocabulary());
    const pipeline::MapFile map = pipeline::MapFile::read(o->map);
    pipeline::RunOptions options;
    options.localize_on = &map;
    const auto s = runWithProgress(cfg, rc, o->input, o->output, std::min(o->threads, 1), options, "localising");
    const auto& l = s.json["localization"];
    std::printf("localised %zu of %zu frames (%.1f %%) on map %d of %s\n", l.value("localised_frames", size_t{0}), s.frames,
                100.0 * l.value("rate", 0.0), l.value("map", -1), o->map.c_str());
    for (const char* seg : {"start", "turn", "straight"}) {
      const auto& g = l["segments"][seg];
      if (g.value("frames", size_t{0}) > 0)
        std::printf("  %-9s %5zu frames, %5.1f %% localised\n", seg, g.value("frames", size_t{0}), 100.0 * g["rate"].get<double>());
    }
    printResults(o->output);
    return stopExitCode();
  };
}

}  // namespace orbis::app
