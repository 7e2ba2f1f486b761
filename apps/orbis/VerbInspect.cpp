// orbis inspect log.rawlog [--json] [-o outdir]
#include <filesystem>
#include <fstream>
#include <iostream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/inspect/Inspector.h"

namespace orbis::app {

Runner addInspectVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand(
      "inspect", "Summarise a rawlog (as RawLogViewer does) and export GPS tracks and plots");
  struct Options {
    std::string rawlog;
    std::string out_dir;
    bool json = false;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("rawlog", o->rawlog, "the rawlog to inspect")->required();
  cmd->add_option("-o,--output", o->out_dir,
                  "folder for summary.json/.txt, GPS tracks (KML, GeoJSON, CSV), timeline, GPS "
                  "plot and contact sheet");
  cmd->add_flag("--json", o->json, "print the summary as JSON instead of text");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    const auto params = cfg.get<inspect::InspectParams>();
    const auto sensors = cfg.get<io::SensorParams>();
    const auto summary = inspect::inspectRawlog(o->rawlog, params, sensors);
    const auto json = inspect::toJson(summary);
    if (o->json)
      std::cout << json.dump(2) << "\n";
    else
      std::cout << inspect::toText(summary);
    if (!o->out_dir.empty()) {
      namespace fs = std::filesystem;
      fs::create_directories(o->out_dir);
      std::ofstream(fs::path(o->out_dir) / "summary.json") << json.dump(2) << "\n";
      std::ofstream(fs::path(o->out_dir) / "summary.txt") << inspect::toText(summary);
      cfg.writeEffective((fs::path(o->out_dir) / "config_effective.ini").string());
      const auto files = inspect::exportAll(summary, params, o->out_dir);
      std::ostream& info = o->json ? std::cerr : std::cout;
      info << "results in " << o->out_dir << "/: summary.json summary.txt config_effective.ini";
      for (const auto& f : files.paths) info << " " << fs::path(f).filename().string();
      info << "\n";
    }
    if (!summary.error.empty()) {
      std::cerr << "orbis inspect: error: " << summary.error << "\n";
      return 3;
    }
    return 0;
  };
}

}  // namespace orbis::app
