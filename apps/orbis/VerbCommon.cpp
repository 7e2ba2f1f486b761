#include "Verbs.h"

namespace orbis::app {

void addCommonOptions(CLI::App* cmd, CommonOptions& common) {
  cmd->add_option("-c,--config", common.config_path, "INI configuration file")
      ->check(CLI::ExistingFile);
  cmd->add_option("--set", common.overrides,
                  "override a config value: section.key=value (repeatable)");
  cmd->add_flag("-v,--verbose", common.verbosity, "more messages (-v: progress and decisions, -vv: debug)");
  cmd->add_flag("-q,--quiet", common.quiet, "errors only (no warnings, no progress line)");
}

}  // namespace orbis::app
