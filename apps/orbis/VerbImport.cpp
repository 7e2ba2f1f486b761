// orbis import <format> <input...> -o out.rawlog [--gt out.tum] [--embed-images]
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/io/Importers.h"
#include "orbis/io/Rawlog.h"

namespace fs = std::filesystem;

namespace orbis::app {

Runner addImportVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("import", "Convert a dataset folder into an MRPT rawlog");
  struct Options {
    std::string format;
    std::vector<std::string> inputs;
    std::string output;
    std::string gt;
    std::string gt_frame = "camera";
    double rate_hz = 0;
    bool embed = false;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("format", o->format,
                  "euroc | kitti | kitti-oxts | images | csv, or embed (a rawlog whose external images go into the log)")
      ->required()
      ->check(CLI::IsMember({"euroc", "kitti", "kitti-oxts", "images", "csv", "embed"}));
  cmd->add_option("input", o->inputs, "dataset folder (csv: files or folders; embed: a rawlog)")->required();
  cmd->add_option("-o,--output", o->output, "rawlog to write (images go to <name>_Images/)")
      ->required();
  cmd->add_option("--gt", o->gt, "also write ground truth as TUM (euroc, kitti, kitti-oxts)");
  cmd->add_option("--gt-frame", o->gt_frame, "euroc: camera (cam0 pose) or body")
      ->check(CLI::IsMember({"camera", "body"}));
  cmd->add_option("--rate", o->rate_hz, "kitti: frame rate when there is no times.txt [Hz]")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--embed-images", o->embed,
                "put the images inside the rawlog instead of <name>_Images/: one self-contained file, which rawlog-edit "
                "and RawlogViewer open from any folder (larger, and slower to read)");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    io::ImportParams params = cfg.get<io::ImportParams>();
    if (o->rate_hz > 0) params.kitti_rate_hz = o->rate_hz;
    if (o->format != "csv" && o->inputs.size() != 1)
      throw core::ConfigError("import " + o->format + " takes exactly one input folder");
    if (o->format == "embed") {
      // Any rawlog (rawlog-grabber's, a simulated one, an import) made self-contained.
      const auto e = io::embedImages(o->inputs[0], o->output);
      std::printf("embedded %zu images of %s -> %s (%zu observations)\n", e.images, o->inputs[0].c_str(), o->output.c_str(), e.objects);
      if (e.actions_left_out)
        std::printf("  note: %zu actions (odometry increments of a sensory-frame log) left out: the output is observations-only\n",
                    e.actions_left_out);
      return 0;
    }
    if (!o->gt.empty() && (o->format == "images" || o->format == "csv"))
      throw core::ConfigError("--gt is not available for '" + o->format + "' (no ground truth)");
    io::ImportResult r;
    const bool existed = fs::exists(o->output);
    try {
      if (o->format == "euroc") r = io::importEuroc(o->inputs[0], o->output, o->gt, o->gt_frame, params);
      if (o->format == "kitti") r = io::importKitti(o->inputs[0], o->output, o->gt, params);
      if (o->format == "kitti-oxts") r = io::importKittiOxts(o->inputs[0], o->output, o->gt, params);
      if (o->format == "images") r = io::importImages(o->inputs[0], o->output, params);
      if (o->format == "csv") r = io::importCsv(o->inputs, o->output, params);
    } catch (...) {
      // A failed import leaves no half-written rawlog behind that could pass for a good one.
      if (!existed) {
        std::error_code ec;
        fs::remove(o->output, ec);
        fs::remove_all(io::defaultImagesDir(o->output), ec);
      }
      throw;
    }

    if (o->embed) {
      const std::string tmp = o->output + ".embedding";
      const auto e = io::embedImages(o->output, tmp);
      fs::rename(tmp, o->output);
      std::error_code ec;
      fs::remove_all(io::defaultImagesDir(o->output), ec);
      r.notes.push_back(std::to_string(e.images) + " images embedded in the rawlog (no " + fs::path(io::defaultImagesDir(o->output)).filename().string() +
                        "/ folder)");
    }
    const fs::path out(o->output);
    const std::string effective =
        (out.parent_path() / (out.stem().string() + ".config_effective.ini")).string();
    cfg.writeEffective(effective);
    std::printf("imported %s -> %s\n", o->format.c_str(), o->output.c_str());
    for (const auto& [label, n] : r.count_by_label) std::printf("  %-16s %zu observations\n", label.c_str(), n);
    std::printf("  time span %.6f .. %.6f (%.3f s)\n", r.first_time_s, r.last_time_s,
                r.last_time_s - r.first_time_s);
    if (!r.gt_path.empty()) std::printf("  ground truth: %zu poses -> %s\n", r.gt_poses, r.gt_path.c_str());
    for (const auto& n : r.notes) std::printf("  note: %s\n", n.c_str());
    std::printf("  effective config -> %s\n", effective.c_str());
    return 0;
  };
}

}  // namespace orbis::app
