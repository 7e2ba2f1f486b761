// orbis: one program, one verb per task (`orbis <verb> --help`).
#include <CLI/CLI.hpp>

#include <iostream>
#include <map>

#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/core/Log.h"

int main(int argc, char** argv) {
  using namespace orbis;
  CLI::App app{"Orbis: visual SLAM on MRPT rawlogs (stereo/mono, IMU, GPS)", "orbis"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "orbis 0.1.0");
  app::CommonOptions common;
  std::map<std::string, app::Runner> runners;
  runners["config"] = app::addConfigVerb(app, common);
  runners["import"] = app::addImportVerb(app, common);
  runners["inspect"] = app::addInspectVerb(app, common);
  runners["eval"] = app::addEvalVerb(app, common);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  core::setLogLevel(common.verbosity >= 2   ? core::LogLevel::Debug
                    : common.verbosity == 1 ? core::LogLevel::Info
                                            : core::LogLevel::Warn);
  std::string verb;
  for (auto* sub : app.get_subcommands()) verb = sub->get_name();
  try {
    return runners.at(verb)();
  } catch (const core::ConfigError& e) {
    std::cerr << "orbis " << verb << ": config error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "orbis " << verb << ": error: " << e.what() << "\n";
    return 1;
  }
}
