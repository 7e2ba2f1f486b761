// orbis: one program, one verb per task (`orbis <verb> --help`).
#include <CLI/CLI.hpp>

#include <sys/resource.h>
#include <unistd.h>

#include <cstdlib>
#include <iostream>
#include <map>

#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Strings.h"

namespace {
/** Caps the address space (default: half the physical memory; ORBIS_MEMORY_LIMIT_MB overrides,
 * 0 disables). MRPT's deserialiser trusts element counts read from the file, so a corrupt rawlog
 * can ask for tens of GiB: with the cap the allocation fails (std::bad_alloc, reported as a
 * corrupt object) instead of the machine running out of memory. */
void limitAddressSpace() {
  long long mb = 0;
  if (const char* env = std::getenv("ORBIS_MEMORY_LIMIT_MB")) {
    mb = std::atoll(env);
  } else {
    const long long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0) mb = pages * page / 2 / (1024 * 1024);
  }
  if (mb <= 0) return;
  rlimit lim{};
  if (::getrlimit(RLIMIT_AS, &lim) != 0) return;
  const rlim_t wanted = static_cast<rlim_t>(mb) * 1024 * 1024;
  if (lim.rlim_cur != RLIM_INFINITY && lim.rlim_cur <= wanted) return;
  lim.rlim_cur = lim.rlim_max == RLIM_INFINITY ? wanted : std::min(wanted, lim.rlim_max);
  ::setrlimit(RLIMIT_AS, &lim);
}
/** A parse error, said the way a user needs it: an unknown verb with the nearest one, an unknown
 * option before a missing required one (CLI11 reports the latter first). Returns the exit code,
 * or -1 to let CLI11 report the error itself. */
int explainParseError(CLI::App& app, int argc, char** argv) {
  std::vector<std::string> verbs;
  for (const auto* sub : app.get_subcommands([](const CLI::App*) { return true; })) verbs.push_back(sub->get_name());
  if (argc < 2 || argv[1][0] == '-') return -1;
  const std::string verb = argv[1];
  CLI::App* cmd = nullptr;
  try {
    cmd = app.get_subcommand(verb);
  } catch (const CLI::OptionNotFound&) {
  }
  if (!cmd) {
    std::string list;
    for (const auto& v : verbs) list += (list.empty() ? "" : ", ") + v;
    std::cerr << "orbis: unknown verb '" << verb << "'" << orbis::core::didYouMean(verb, verbs) << " (verbs: " << list
              << "; orbis <verb> --help)\n";
    return 2;
  }
  // The deepest subcommand named on the line (orbis vocab train).
  std::string path = verb;
  for (int i = 2; i < argc; ++i) {
    if (argv[i][0] == '-') break;
    try {
      cmd = cmd->get_subcommand(argv[i]);
      path += " " + std::string(argv[i]);
    } catch (const CLI::OptionNotFound&) {
      break;
    }
  }
  std::vector<std::string> names;
  for (const auto* o : cmd->get_options()) {
    for (const auto& l : o->get_lnames()) names.push_back("--" + l);
    for (const auto& sn : o->get_snames()) names.push_back("-" + sn);
  }
  for (int i = 2; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--") break;
    if (a.size() < 2 || a[0] != '-' || (a[1] >= '0' && a[1] <= '9') || a[1] == '.') continue;  // values, negative numbers
    a = a.substr(0, a.find('='));
    if (a.size() > 2 && a[1] != '-') a = a.substr(0, 2);  // -vv, -ofile
    if (cmd->get_option_no_throw(a)) continue;
    std::cerr << "orbis " << path << ": unknown option '" << a << "'" << orbis::core::didYouMean(a, names) << " (orbis " << path
              << " --help)\n";
    return 2;
  }
  return -1;
}
}  // namespace

int main(int argc, char** argv) {
  limitAddressSpace();
  using namespace orbis;
  CLI::App app{"Orbis: visual SLAM on MRPT rawlogs (stereo/mono, IMU, GPS)", "orbis"};
  app.require_subcommand(1);
  app.set_version_flag("--version", app::kVersion);
  app::CommonOptions common;
  std::map<std::string, app::Runner> runners;
  runners["config"] = app::addConfigVerb(app, common);
  runners["import"] = app::addImportVerb(app, common);
  runners["inspect"] = app::addInspectVerb(app, common);
  runners["eval"] = app::addEvalVerb(app, common);
  runners["simulate"] = app::addSimulateVerb(app, common);
  runners["bench"] = app::addBenchVerb(app, common);
  runners["run"] = app::addRunVerb(app, common);
  runners["localize"] = app::addLocalizeVerb(app, common);
  runners["vocab"] = app::addVocabVerb(app, common);
  runners["appearance"] = app::addAppearanceVerb(app, common);
  runners["compare"] = app::addCompareVerb(app, common);
  runners["sweep"] = app::addSweepVerb(app, common);
  runners["report"] = app::addReportVerb(app, common);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() != 0) {  // not --help or --version
      const int rc = explainParseError(app, argc, argv);
      if (rc >= 0) return rc;
    }
    return app.exit(e);
  }
  core::setLogLevel(common.quiet             ? core::LogLevel::Error
                    : common.verbosity >= 2   ? core::LogLevel::Debug
                    : common.verbosity == 1 ? core::LogLevel::Info
                                            : core::LogLevel::Warn);
  std::string verb;
  for (auto* sub : app.get_subcommands()) verb = sub->get_name();
  try {
    return runners.at(verb)();
  } catch (const core::Interrupted& e) {
    std::cerr << "orbis " << verb << ": " << e.what() << "\n";
    return app::stopExitCode() > 0 ? app::stopExitCode() : 130;
  } catch (const core::ConfigError& e) {
    std::cerr << "orbis " << verb << ": config error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "orbis " << verb << ": error: " << e.what() << "\n";
    return 1;
  }
}
