// orbis eval --gt GT --est EST [--align se3|sim3|none] [--json] [--plot out.png]
// orbis eval --gt GT_A --est EST_A --gt GT_B --est EST_B ...   (joint APE, one alignment)
#include <cstdio>
#include <iostream>
#include <sstream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/eval/Metrics.h"
#include "orbis/eval/Report.h"
#include "orbis/io/Trajectory.h"

#include <nlohmann/json.hpp>

namespace orbis::app {

namespace {
/** Several agents in one frame: each estimate associated with its own ground truth, one
 * alignment for all; the APE of all and of each agent under it. */
template <class Options>
int jointEval(const Options& o, const eval::EvalParams& params) {
  if (!o.plot.empty()) throw core::ConfigError("orbis eval --plot: one --gt/--est pair only");
  std::vector<io::Trajectory> gts, ests;
  for (size_t k = 0; k < o.gt.size(); ++k) {
    gts.push_back(io::readTrajectory(o.gt[k]));
    ests.push_back(io::readTrajectory(o.est[k]));
  }
  const auto a = eval::computeJointApe(gts, ests, params.max_time_difference_s, params.align);
  nlohmann::json j{{"alignment", params.align}, {"matched", a.matched}};
  auto stats = [](const eval::ErrorStats& e) {
    return nlohmann::json{{"rmse", e.rmse}, {"mean", e.mean}, {"median", e.median}, {"std", e.std}, {"min", e.min}, {"max", e.max}};
  };
  j["ape_translation_m"] = stats(a.translation_m);
  j["ape_rotation_deg"] = stats(a.rotation_deg);
  nlohmann::json per = nlohmann::json::array();
  std::ostringstream text;
  char line[512];
  std::snprintf(line, sizeof line, "joint APE of %zu trajectories under one %s alignment: %zu poses matched\n  translation rmse %.6f  mean %.6f  median %.6f  max %.6f m\n  rotation    rmse %.6f deg\n",
                o.gt.size(), params.align.c_str(), a.matched, a.translation_m.rmse, a.translation_m.mean, a.translation_m.median,
                a.translation_m.max, a.rotation_deg.rmse);
  text << line;
  for (size_t k = 0; k < o.gt.size(); ++k) {
    std::vector<double> e;
    for (size_t i = 0; i < a.part.size(); ++i)
      if (a.part[i] == k) e.push_back(a.errors_m[i]);
    const auto s = eval::computeStats(e);
    per.push_back({{"est", o.est[k]}, {"gt", o.gt[k]}, {"matched", s.count}, {"ape_translation_m", stats(s)}});
    std::snprintf(line, sizeof line, "  %s: %zu poses, translation rmse %.6f  max %.6f m\n", o.est[k].c_str(), s.count, s.rmse, s.max);
    text << line;
  }
  j["trajectories"] = per;
  if (!a.warning.empty()) j["warning"] = a.warning;
  if (o.json)
    std::cout << j.dump(2) << "\n";
  else
    std::cout << text.str() << (a.warning.empty() ? "" : "warning: " + a.warning + "\n");
  return 0;
}
}  // namespace

Runner addEvalVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("eval", "Compare an estimated trajectory with ground truth (APE, RPE, KITTI)");
  struct Options {
    std::vector<std::string> gt, est;
    std::string align, plot, kitti_times;
    double max_dt = -1;
    bool json = false;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("--gt", o->gt, "ground truth: TUM, KITTI or EuRoC CSV (detected); repeat --gt/--est pairs for the agents of a multi-agent run: one alignment for all (joint APE)")
      ->required()->check(CLI::ExistingFile);
  cmd->add_option("--est", o->est, "estimate: TUM, KITTI or EuRoC CSV (detected); one per --gt, in the same order")->required()->check(CLI::ExistingFile);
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
    if (o->gt.size() != o->est.size())
      throw core::ConfigError("orbis eval: " + std::to_string(o->gt.size()) + " --gt for " + std::to_string(o->est.size()) + " --est (one estimate per ground truth)");
    if (o->gt.size() > 1) return jointEval(*o, params);
    const auto gt = io::readTrajectory(o->gt.front());
    const auto est = io::readTrajectory(o->est.front());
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
