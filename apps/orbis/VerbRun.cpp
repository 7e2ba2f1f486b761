// orbis run -c cfg.ini -i log.rawlog -o outdir [--save-map map.orbismap]
// orbis run -c cfg.ini -i a.rawlog -i b.rawlog [...] -o outdir   (multi-agent: one agent per log)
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
#include "orbis/multiagent/Server.h"

namespace orbis::app {
namespace {
/** The progress line: on a terminal every 10 frames, with the rate and the time left; else (a log
 * file, a batch job) one line every 30 s. -q: none. */
class ProgressLine {
 public:
  explicit ProgressLine(const char* doing)
      : doing_(doing), tty_(::isatty(STDERR_FILENO)), show_(core::logLevel() >= core::LogLevel::Warn),
        start_(std::chrono::steady_clock::now()), last_(start_) {}
  void operator()(size_t done, size_t total) {
    if (!show_) return;
    const auto now = std::chrono::steady_clock::now();
    const bool due = tty_ ? done % 10 == 0 || done == total : now - last_ >= std::chrono::seconds(30);
    if (!due) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double fps = elapsed > 0 ? done / elapsed : 0;
    char eta[64] = "";
    if (fps > 0 && total > done) std::snprintf(eta, sizeof(eta), ", %.0f s left", (total - done) / fps);
    std::fprintf(stderr, tty_ ? "\r%s: %zu / %zu frames, %.1f frames/s%s   " : "%s: %zu / %zu frames, %.1f frames/s%s\n", doing_, done,
                 total, fps, eta);
  }
  void end() const {
    if (tty_ && show_) std::fprintf(stderr, "\n");
  }

 private:
  const char* doing_;
  bool tty_, show_;
  std::chrono::steady_clock::time_point start_, last_;
};

/** The part `run` and `localize` share: the effective config next to the outputs, Ctrl-C, SIGTERM
 * and SIGHUP as a clean stop, a progress line on a terminal ("<doing>: done / total frames"). */
pipeline::RunSummary runWithProgress(const AppConfig& cfg, const pipeline::RunConfig& rc, const std::string& input,
                                     const std::string& output, int threads, const pipeline::RunOptions& options, const char* doing) {
  std::filesystem::create_directories(output);
  cfg.writeEffective((std::filesystem::path(output) / "config_effective.ini").string());
  installStopHandlers();
  // The progress line: on a terminal every 10 frames, with the rate and the time left; else
  // (a log file, a batch job) one line every 30 s. -q: none.
  ProgressLine line(doing);
  const auto s = pipeline::run(rc, input, output, &stopFlag(), std::ref(line), threads, {}, options);
  line.end();
  return s;
}
/** `orbis run -i a -i b ...`: one agent per log. */
template <class Options>
int runAgents(const AppConfig& cfg, const pipeline::RunConfig& rc, const Options& o) {
  if (!o.save_map.empty()) throw core::ConfigError("--save-map: not with several logs (a multi-agent run keeps each agent's maps in its own Atlas)");
  multiagent::MultiAgentParams mp;
  mp.loadAndValidate(cfg.document());
  if (o.threads > 1) core::logWarn("--threads " + std::to_string(o.threads) + ": a multi-agent run reads each log ahead but keeps SLAM sequential (deterministic): --threads 1");
  std::filesystem::create_directories(o.output);
  cfg.writeEffective((std::filesystem::path(o.output) / "config_effective.ini").string());
  installStopHandlers();
  ProgressLine line("agents");
  const auto s = multiagent::runAgents(rc, mp, o.inputs, o.output, &stopFlag(), std::ref(line), std::min(o.threads, 1));
  line.end();
  for (const auto& a : s.agents)
    std::printf("agent %s: tracked %zu of %zu frames (%zu losses), %zu keyframes -> %s/\n", a.name.c_str(), a.summary.tracked, a.summary.frames,
                a.summary.losses, a.summary.keyframes, a.out_dir.c_str());
  const bool maps = std::filesystem::exists(std::filesystem::path(o.output) / "map" / "cloud.ply") ||
                    std::filesystem::exists(std::filesystem::path(o.output) / "map" / "octomap.bt");
  std::printf("%zu inter-map loops accepted, %zu maps merged; results in %s/: summary.json keyframes_merged.csv intermap_loops.csv agents/ %sconfig_effective.ini\n",
              s.loops, s.merges, o.output.c_str(), maps ? "map/ (the merged maps) " : "");
  return stopExitCode();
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
    std::vector<std::string> inputs;
    std::string output, save_map;
    int threads = 1;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-i,--input", o->inputs, "rawlog; repeat it for a multi-agent run (one agent per log, [multiagent]: interleaved in time, inter-map loops, map merging)")->required();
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
    if (o->inputs.size() > 1) return runAgents(cfg, rc, *o);
    pipeline::RunOptions options;
    options.save_map = o->save_map;
    const auto s = runWithProgress(cfg, rc, o->inputs.front(), o->output, o->threads, options, "tracking");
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
