/** \file Sweep.h
 * Experiment sweeps: a sweep INI names logs, configs (files plus fixed overrides and grids of
 * `section.key = v1, v2, ...`) and repeats; it expands to jobs with stable ids, in a fixed order
 * (logs, then configs, then grid points, then repeats, each in file order), so job K is the same
 * job on every machine and engine.
 *
 * One job is `orbis run` on one log with one config and its overrides (a child process, so a
 * crash or a timeout is recorded and the sweep goes on; its peak memory is measured with wait4),
 * then the evaluation against the log's ground truth in this process. Its result is written
 * atomically to `<dir>/jobs/<id>/result.json` under a lock on the job: a sweep killed at any
 * point resumes without running a finished job again, whatever ran it (local pool, GNU parallel,
 * Slurm). `collect` gathers the results in job order into results.csv / results.json.
 * doc/sweeps.md describes the INI.
 */
#pragma once

#include <atomic>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace orbis::sweep {

using KeyValues = std::vector<std::pair<std::string, std::string>>;

/** One log of the sweep: a rawlog, or one made once per sweep by `orbis simulate` or
 * `orbis import` under `<dir>/logs/<name>/`. */
struct LogSpec {
  std::string name;
  std::string rawlog;        ///< a rawlog file (resolved)
  std::string simulate;      ///< or a simulator INI (resolved)
  std::string simulate_set;  ///< its overrides, "section.key=value" separated by spaces
  std::string dataset;       ///< or a dataset folder (resolved)
  std::string importer;      ///< its `orbis import` format (kitti, euroc, ...)
  std::string ground_truth;  ///< TUM/KITTI/EuRoC file, resolved; empty: the simulator's or importer's, or none
  std::string where;         ///< file:line of its section
};

/** One configuration: a config file, fixed overrides and grids. */
struct ConfigSpec {
  std::string name;
  std::string file;  ///< resolved; may be empty (defaults)
  KeyValues overrides;
  std::vector<std::pair<std::string, std::vector<std::string>>> grid;
  int threads = -1;  ///< `orbis run --threads`; -1: the sweep's
  std::vector<std::string> logs;  ///< the logs it runs on; empty: every log
  std::string where;
};

struct SweepSpec {
  std::string path;  ///< the sweep INI
  std::string name = "sweep";  ///< [sweep] name, else the file's stem
  int repeats = 1;
  int threads = 1;         ///< `orbis run --threads` unless a config says otherwise
  double timeout_s = 0;    ///< per job, 0: none
  std::vector<std::string> metrics;  ///< headline metrics of the report (results hold every metric)
  std::vector<std::pair<std::string, std::string>> ab_pairs;  ///< config names (A, B) for the paper's table
  std::vector<LogSpec> logs;
  std::vector<ConfigSpec> configs;
  std::string text;  ///< the INI as read, for the report's provenance
};

struct Job {
  size_t index = 0;
  std::string id;      ///< <log>-<config>[-g<8 hex of the grid point>]-r<repeat>
  std::string log, config;
  KeyValues grid_point;  ///< this job's grid values
  KeyValues overrides;   ///< fixed overrides then grid values, as passed to `orbis run --set`
  int repeat = 0;
  int threads = 1;
  /** Hash of what the job's result depends on: the config file's text, the overrides, the
   * threads, the log's source. A finished job whose fingerprint differs is run again. */
  std::string fingerprint;
};

/** Reads and checks a sweep INI; ConfigError with file:line on an unknown section or key, a
 * missing file, a bad name or value. Relative paths resolve against the sweep file's folder,
 * then against Orbis's data folder (core::dataDir(): config/, rawlogs/). */
SweepSpec loadSweep(const std::string& path);
std::vector<Job> expand(const SweepSpec& spec);
/** Job by index ("7") or id; ConfigError when there is none. */
const Job& findJob(const std::vector<Job>& jobs, const std::string& index_or_id);

/** What a job needs to run: where the `orbis` program is, the sweep folder. */
struct RunContext {
  std::string orbis;      ///< the program (this one)
  std::string sweep_ini;  ///< absolute
  std::string out_dir;    ///< absolute
  const std::atomic<bool>* stop = nullptr;
};

/** `<dir>/logs/<name>/...`: the rawlog a job reads and its ground truth ("" when none). Makes
 * simulated and imported logs once (under a lock, so concurrent jobs wait for the first). */
std::pair<std::string, std::string> prepareLog(const SweepSpec& spec, const LogSpec& log, const RunContext& ctx);

/** Whether the job has a complete result of the same fingerprint. */
bool finished(const RunContext& ctx, const Job& job);
/** Runs one job (unless finished) and writes its result; returns the result. Never throws for a
 * failing run: the failure is the result. */
nlohmann::json runJob(const SweepSpec& spec, const Job& job, const RunContext& ctx);

/** Local pool: `workers` job processes (`orbis sweep --job K`) at a time over the unfinished
 * jobs. Returns the number of jobs run. Stops starting jobs when *ctx.stop turns true and ends
 * the running ones (their results are not written, so a resume runs them). */
size_t runLocal(const std::vector<Job>& jobs, const RunContext& ctx, int workers);
/** GNU parallel: one `parallel` over the unfinished job indices (`extra_args` passed to it, e.g.
 * `--sshlogin`). Returns parallel's exit status. */
int runParallel(const std::vector<Job>& jobs, const RunContext& ctx, int workers, const std::string& extra_args);
/** Slurm: writes `<dir>/slurm/sweep.sbatch` (an array over the unfinished jobs, at most
 * `workers` at a time when > 0) and, when `submit`, runs `sbatch --wait` on it. Returns sbatch's
 * exit status (0 when not submitted). */
int runSlurm(const SweepSpec& spec, const std::vector<Job>& jobs, const RunContext& ctx, int workers, bool submit,
             const std::string& extra_args);

/** Reads every job's result in job order and writes results.csv and results.json; returns the
 * rows (a job without a result has status "pending"). */
nlohmann::json collect(const SweepSpec& spec, const std::vector<Job>& jobs, const RunContext& ctx);

/** Columns of results.csv that are measured times or memory, which differ between two runs of
 * the same job (wall_s, peak_rss_mb, ms_*, *_ms*, frames_per_second, ...); every other column of
 * a deterministic job is identical across runs. */
bool isMeasurement(const std::string& column);

/** The numeric leaves of a JSON document as "a.b.c" -> value (booleans as 0/1; arrays and
 * strings left out). */
void flattenNumbers(const nlohmann::json& j, const std::string& prefix, nlohmann::json& out);

}  // namespace orbis::sweep
