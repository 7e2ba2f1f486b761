/** \file Verbs.h
 * Each verb of the `orbis` program registers its CLI11 subcommand and returns a runner.
 */
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace orbis::app {

/** What `orbis --version` prints, and what sweeps record as their provenance. */
inline constexpr const char* kVersion = "orbis 0.1.0";

/** Options every verb shares. */
struct CommonOptions {
  std::string config_path;
  std::vector<std::string> overrides;
  int verbosity = 0;
  bool quiet = false;  ///< errors only
};

using Runner = std::function<int()>;

void addCommonOptions(CLI::App* cmd, CommonOptions& common);

Runner addConfigVerb(CLI::App& app, CommonOptions& common);
Runner addImportVerb(CLI::App& app, CommonOptions& common);
Runner addInspectVerb(CLI::App& app, CommonOptions& common);
Runner addEvalVerb(CLI::App& app, CommonOptions& common);
Runner addCompareVerb(CLI::App& app, CommonOptions& common);
Runner addSimulateVerb(CLI::App& app, CommonOptions& common);
Runner addBenchVerb(CLI::App& app, CommonOptions& common);
Runner addRunVerb(CLI::App& app, CommonOptions& common);
Runner addLocalizeVerb(CLI::App& app, CommonOptions& common);
Runner addVocabVerb(CLI::App& app, CommonOptions& common);
Runner addAppearanceVerb(CLI::App& app, CommonOptions& common);
Runner addSweepVerb(CLI::App& app, CommonOptions& common);
Runner addReportVerb(CLI::App& app, CommonOptions& common);

}  // namespace orbis::app
