// orbis eval --gt GT --est EST [--align se3|sim3|none] [--json] [--plot out.png]
#include <cstdio>
#include <iostream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/eval/Report.h"

namespace orbis::app {

Runner addEvalVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("eval", "Compare an estimated trajectory with ground truth (APE, RPE, KITTI)");
  struct Options {
    std::string gt, est, align, plot, kitti_times;
    double max_dt = -1;
    bool json = false;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("--gt", o->gt, "ground truth: TUM, KITTI or EuRoC CSV (detected)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--est", o->est, "estimate: TUM, KITTI or EuRoC CSV (detected)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--align", o->align, "se3 | sim3 | none (default from [eval] align)")
      ->check(CLI::IsMember({"se3", "sim3", "none"}));
  cmd->add_option("--max-dt", o->max_dt, "association tolerance in seconds (default [eval])");
  cmd->add_flag("--json", o->json, "print JSON");
  cmd->add_option("--plot", o->plot, "write a PNG of the aligned trajectories");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    auto params = cfg.get<eval::EvalParams>();
    if (!o->align.empty()) params.align = o->align;
    if (o->max_dt >= 0) params.max_time_difference_s = o->max_dt;
    params.validate();
    const auto gt = io::readTrajectory(o->gt);
    const auto est = io::readTrajectory(o->est);
    const auto report = eval::evaluate(gt, est, params);
    if (o->json)
      std::cout << eval::toJson(report).dump(2) << "\n";
    else
      std::cout << eval::toText(report);
    if (!o->plot.empty()) {
      eval::plotReport(report, o->plot);
      (o->json ? std::cerr : std::cout) << "plot -> " << o->plot << "\n";
    }
    return 0;
  };
}

}  // namespace orbis::app
