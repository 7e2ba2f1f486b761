// orbis config: print the defaults or check a config file.
#include <iostream>

#include "AppConfig.h"
#include "Verbs.h"

namespace orbis::app {

Runner addConfigVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("config", "Print the commented default INI, or check a config file");
  struct Options {
    bool defaults = false;
    std::string section;
    std::string check;
  };
  auto o = std::make_shared<Options>();
  cmd->add_flag("--defaults", o->defaults, "print every section with its defaults and comments");
  cmd->add_option("--section", o->section, "only this section");
  cmd->add_option("--check", o->check, "validate this INI file and print its effective values")
      ->check(CLI::ExistingFile);
  addCommonOptions(cmd, common);
  return [o, &common]() {
    if (!o->check.empty()) {
      AppConfig cfg(o->check, common.overrides);
      std::cout << cfg.effectiveIni();
      std::cerr << o->check << ": OK\n";
      return 0;
    }
    if (!common.config_path.empty()) {
      AppConfig cfg(common.config_path, common.overrides);
      std::cout << cfg.effectiveIni();
      return 0;
    }
    std::cout << "; Orbis configuration defaults (orbis config --defaults)\n\n"
              << makeSchema().defaultsIni(o->section);
    return 0;
  };
}

}  // namespace orbis::app
