// orbis sweep -c sweep.ini -o dir [-j N] [--engine local|parallel|slurm] [--list] [--collect] [--job K]
// orbis report dir -o report.html
#include <sched.h>
#include <sys/utsname.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <thread>

#include "AppConfig.h"
#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/core/Paths.h"
#include "orbis/sweep/Report.h"
#include "orbis/sweep/Sweep.h"

namespace fs = std::filesystem;

namespace orbis::app {
namespace {

std::string machineText() {
  utsname u{};
  uname(&u);
  std::string cpu;
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) {
      cpu = line.substr(line.find(':') + 2);
      break;
    }
  long mem_kb = 0;
  std::ifstream mi("/proc/meminfo");
  for (std::string line; std::getline(mi, line);)
    if (line.rfind("MemTotal:", 0) == 0) mem_kb = std::stol(line.substr(9));
  return std::string(u.nodename) + ", " + u.sysname + " " + u.release + " " + u.machine + ", " +
         (cpu.empty() ? "unknown CPU" : cpu) + ", " + std::to_string(std::thread::hardware_concurrency()) + " cores, " +
         std::to_string(mem_kb / 1024 / 1024) + " GiB";
}

/** Every distinct (config, overrides) of the sweep checked as `orbis run` would, before any job:
 * a misspelt key is one error naming the sweep's config, not a failed job per grid point. */
void checkConfigs(const sweep::SweepSpec& spec, const std::vector<sweep::Job>& jobs) {
  std::set<std::string> seen;
  for (const auto& j : jobs) {
    std::vector<std::string> sets;
    std::string key = j.config;
    for (const auto& [k, v] : j.overrides) {
      sets.push_back(k + "=" + v);
      key += "|" + k + "=" + v;
    }
    if (!seen.insert(key).second) continue;
    const auto& c = *std::find_if(spec.configs.begin(), spec.configs.end(), [&](const auto& x) { return x.name == j.config; });
    try {
      AppConfig cfg(c.file, sets);
    } catch (const core::ConfigError& e) {
      std::string with;
      for (const auto& s : sets) with += (with.empty() ? "" : ", ") + s;
      throw core::ConfigError(c.where + ": [config." + c.name + "]" + (with.empty() ? "" : " with " + with) + ": " + e.what());
    }
  }
}

}  // namespace

Runner addSweepVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("sweep",
                                 "Run many logs x configs x grid points x repeats (a sweep INI; doc/sweeps.md) and collect "
                                 "results.csv / results.json; resumes where a killed sweep stopped");
  struct Options {
    std::string output, engine = "local", job, parallel_args, sbatch_args;
    int jobs = 1, slot = 0;
    bool list = false, collect_only = false, no_submit = false, report = false;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("-o,--output", o->output, "sweep folder (jobs/, logs/, results.csv, results.json)")->required();
  cmd->add_option("-j,--jobs", o->jobs, "jobs at a time (local pool, GNU parallel slots, Slurm array limit); default 1")
      ->check(CLI::Range(1, 256));
  cmd->add_option("--engine", o->engine, "local (default) | parallel (GNU parallel) | slurm (sbatch job array)")
      ->check(CLI::IsMember({"local", "parallel", "slurm"}));
  cmd->add_option("--parallel-args", o->parallel_args, "extra arguments for GNU parallel (e.g. --sshlogin 2/host1,2/host2)");
  cmd->add_option("--sbatch-args", o->sbatch_args, "extra arguments for sbatch (e.g. --partition=cpu)");
  cmd->add_flag("--no-submit", o->no_submit, "slurm: write the sbatch script only (collect later with --collect)");
  cmd->add_flag("--list", o->list, "check the sweep and every config in it, print the jobs (index, id, overrides) and exit");
  cmd->add_flag("--collect", o->collect_only, "only gather the finished jobs' results into results.csv / results.json");
  cmd->add_flag("--report", o->report, "also write report.html in the sweep folder (as orbis report)");
  cmd->add_option("--job", o->job, "run one job (its index or id) and write its result: what the engines call");
  cmd->add_option("--slot", o->slot, "with --job: worker slot 1..N; the job is pinned to core (slot-1) mod cores");
  addCommonOptions(cmd, common);
  return [o, &common]() {
    if (common.config_path.empty()) throw core::ConfigError("orbis sweep needs -c sweep.ini (doc/sweeps.md)");
    if (!common.overrides.empty())
      throw core::ConfigError("orbis sweep takes no --set: put overrides in the sweep's [config.<name>] sections");
    installStopHandlers();
    const auto spec = sweep::loadSweep(common.config_path);
    const auto jobs = sweep::expand(spec);
    sweep::RunContext ctx;
    ctx.orbis = core::executablePath();
    ctx.sweep_ini = spec.path;
    ctx.out_dir = fs::absolute(o->output).lexically_normal().string();
    ctx.stop = &stopFlag();
    if (o->list) {
      checkConfigs(spec, jobs);
      for (const auto& j : jobs) {
        std::cout << j.index << "\t" << j.id;
        for (const auto& [k, v] : j.overrides) std::cout << "\t" << k << "=" << v;
        std::cout << "\n";
      }
      return 0;
    }
    fs::create_directories(ctx.out_dir);
    if (!o->job.empty()) {
      const auto& job = sweep::findJob(jobs, o->job);
      if (o->slot > 0) {
        const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET((o->slot - 1) % cores, &set);
        sched_setaffinity(0, sizeof set, &set);
      }
      const auto res = sweep::runJob(spec, job, ctx);
      if (!common.quiet)
        std::cout << job.id << ": " << res.value("status", std::string()) << " " << res.value("error", std::string()) << "\n";
      return 0;
    }
    if (!o->collect_only) {
      checkConfigs(spec, jobs);
      nlohmann::json prov;
      prov["sweep"] = spec.name;
      prov["sweep_file"] = spec.path;
      prov["sweep_text"] = spec.text;
      prov["orbis"] = kVersion;
      prov["orbis_program"] = ctx.orbis;
      prov["machine"] = machineText();
      prov["engine"] = o->engine;
      prov["workers"] = o->jobs;
      prov["jobs"] = jobs.size();
      prov["metrics"] = spec.metrics;
      prov["ab_pairs"] = nlohmann::json::array();
      for (const auto& [a, b] : spec.ab_pairs) prov["ab_pairs"].push_back({a, b});
      const std::string prov_text = prov.dump(1);
      core::writeFileAtomically((fs::path(ctx.out_dir) / "sweep.json").string(), {&prov_text}, "sweep.json");
      for (const auto& log : spec.logs) sweep::prepareLog(spec, log, ctx);
      std::cerr << "sweep " << spec.name << ": " << jobs.size() << " jobs (" << spec.logs.size() << " logs, "
                << spec.configs.size() << " configs, " << spec.repeats << " repeats), engine " << o->engine << ", -j "
                << o->jobs << "\n";
      if (o->engine == "local") {
        sweep::runLocal(jobs, ctx, o->jobs);
      } else if (o->engine == "parallel") {
        if (std::system("command -v parallel >/dev/null 2>&1") != 0)
          throw core::InputError("--engine parallel needs GNU parallel (Debian package 'parallel')");
        sweep::runParallel(jobs, ctx, o->jobs, o->parallel_args);
      } else {
        if (!o->no_submit && std::system("command -v sbatch >/dev/null 2>&1") != 0)
          throw core::InputError("--engine slurm needs sbatch (Debian package 'slurm-client') or --no-submit");
        const int rc = sweep::runSlurm(spec, jobs, ctx, o->jobs, !o->no_submit, o->sbatch_args);
        if (rc != 0) std::cerr << "sweep: sbatch exited with " << rc << " (" << ctx.out_dir << "/slurm/sbatch.log)\n";
        if (o->no_submit) return 0;
      }
    }
    const auto rows = sweep::collect(spec, jobs, ctx);
    std::map<std::string, int> by_status;
    for (const auto& r : rows) ++by_status[r.value("status", std::string())];
    std::string counts;
    for (const auto& [s, n] : by_status) counts += (counts.empty() ? "" : ", ") + std::to_string(n) + " " + s;
    std::cout << "sweep " << spec.name << ": " << rows.size() << " jobs: " << counts << "\n"
              << "results in " << ctx.out_dir << "/: results.csv results.json jobs/<id>/{result.json,run/}\n";
    if (o->report) {
      sweep::writeReport(ctx.out_dir, (fs::path(ctx.out_dir) / "report.html").string());
      std::cout << "report -> " << ctx.out_dir << "/report.html\n";
    }
    if (stopRequested()) return stopExitCode();
    return by_status.size() == 1 && by_status.count("ok") ? 0 : 1;
  };
}

Runner addReportVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("report",
                                 "Write one self-contained HTML page (plots inline) for a sweep folder or a single run folder");
  struct Options {
    std::string input, output;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("folder", o->input, "a sweep folder (results.json) or an `orbis run` output folder (summary.json)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("-o,--output", o->output, "the HTML file (default <folder>/report.html)");
  addCommonOptions(cmd, common);
  return [o]() {
    const std::string out = o->output.empty() ? (fs::path(o->input) / "report.html").string() : o->output;
    sweep::writeReport(o->input, out);
    std::cout << "report -> " << out << "\n";
    return 0;
  };
}

}  // namespace orbis::app
