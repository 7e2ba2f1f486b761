#include "orbis/sweep/Sweep.h"

#include "Text.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/core/Ini.h"
#include "orbis/core/Log.h"
#include "orbis/core/Paths.h"
#include "orbis/core/Strings.h"
#include "orbis/eval/MapPoints.h"
#include "orbis/eval/PaperMetrics.h"
#include "orbis/sim/Simulator.h"
#include "orbis/eval/Report.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;

namespace orbis::sweep {
namespace {

using core::ConfigError;


bool validName(const std::string& n) {
  if (n.empty() || n.size() > 40) return false;
  return std::all_of(n.begin(), n.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; });
}

std::vector<std::string> splitList(const std::string& v) {
  std::vector<std::string> out;
  for (const auto& p : core::split(v, ",")) {
    const std::string t = core::trim(p);
    if (!t.empty()) out.push_back(t);
  }
  return out;
}

/** "section.key" as an `orbis run --set` target: both parts present, no spaces. */
bool validOverrideKey(const std::string& k) {
  const auto dot = k.find('.');
  return dot != std::string::npos && dot > 0 && dot + 1 < k.size() && k.find_first_of(" \t=") == std::string::npos;
}

struct Resolver {
  fs::path base;
  std::string operator()(const std::string& rel, const core::IniEntry& e, bool folder = false) const {
    const fs::path p(rel);
    std::vector<fs::path> tried;
    if (p.is_absolute()) {
      tried.push_back(p);
    } else {
      tried.push_back(base / p);
      try {
        tried.push_back(fs::path(core::dataDir()) / p);
      } catch (const core::Error&) {
      }
    }
    for (const auto& t : tried) {
      std::error_code ec;
      if (folder ? fs::is_directory(t, ec) : fs::is_regular_file(t, ec)) return fs::absolute(t).lexically_normal().string();
    }
    std::string where;
    for (const auto& t : tried) where += (where.empty() ? "" : ", ") + t.string();
    throw ConfigError(core::where(e.file, e.line) + ": " + e.key + ": no such " + (folder ? "folder" : "file") + " '" +
                      rel + "' (looked for " + where + ")");
  }
};

long long intValue(const core::IniEntry& e, long long lo, long long hi) {
  const auto v = core::parseInt(e.value);
  if (!v || *v < lo || *v > hi)
    throw ConfigError(core::where(e.file, e.line) + ": " + e.key + " = '" + e.value + "': expected a whole number in [" +
                      std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return *v;
}

double doubleValue(const core::IniEntry& e, double lo) {
  const auto v = core::parseDouble(e.value);
  if (!v || !std::isfinite(*v) || *v < lo)
    throw ConfigError(core::where(e.file, e.line) + ": " + e.key + " = '" + e.value + "': expected a number >= " +
                      core::formatDouble(lo));
  return *v;
}

[[noreturn]] void unknownKey(const core::IniSection& s, const core::IniEntry& e, const std::vector<std::string>& keys) {
  std::string list;
  for (const auto& k : keys) list += (list.empty() ? "" : ", ") + k;
  throw ConfigError(core::where(e.file, e.line) + ": unknown key '" + e.key + "' in [" + s.name + "]" +
                    core::didYouMean(e.key, keys) + " (keys: " + list + ")");
}

std::string hex8(const std::string& s) { return core::hex64(core::fnv1a64(s.data(), s.size())).substr(0, 8); }

std::string nowIso() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

/** An exclusive lock on a file, held while the object lives (flock: released when the process
 * dies, so a killed job never leaves a stale lock). */
class FileLock {
 public:
  explicit FileLock(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw core::Error("cannot open lock file " + path);
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno != EINTR) throw core::Error("cannot lock " + path);
    }
  }
  ~FileLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

 private:
  int fd_ = -1;
};

struct ChildResult {
  int exit_code = -1;      ///< exit status, or 128 + signal
  bool timed_out = false;  ///< killed by the timeout
  bool stopped = false;    ///< killed because the sweep was asked to stop
  double wall_s = 0;
  double peak_rss_mb = 0;
};

/** Runs `argv` with stdout and stderr appended to `log_path`; `own_group` puts it in a process
 * group of its own (killed as a whole). Kills it (SIGTERM, then SIGKILL after 5 s) past
 * `timeout_s` (> 0) or when *stop turns true. `cpus`: the cores it may use (empty: any). */
ChildResult spawn(const std::vector<std::string>& argv, const std::string& log_path, bool own_group, double timeout_s,
                  const std::atomic<bool>* stop, const std::vector<int>& cpus = {}) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int log_fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) throw core::Error("cannot write " + log_path);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log_fd);
    throw core::Error("cannot start " + argv[0]);
  }
  if (pid == 0) {
    if (own_group) ::setpgid(0, 0);
    if (!cpus.empty()) {
      cpu_set_t set;
      CPU_ZERO(&set);
      for (int c : cpus) CPU_SET(c, &set);
      ::sched_setaffinity(0, sizeof set, &set);
    }
    ::dup2(log_fd, 1);
    ::dup2(log_fd, 2);
    const int devnull = ::open("/dev/null", O_RDONLY);
    if (devnull >= 0) ::dup2(devnull, 0);
    ::execv(args[0], args.data());
    std::fprintf(stderr, "cannot execute %s\n", args[0]);
    ::_exit(127);
  }
  ::close(log_fd);
  if (own_group) ::setpgid(pid, pid);  // both sides, so a kill right after fork reaches it
  ChildResult r;
  int status = 0;
  rusage usage{};
  bool term_sent = false;
  std::chrono::steady_clock::time_point term_at;
  for (;;) {
    const pid_t w = ::wait4(pid, &status, WNOHANG, &usage);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) break;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const bool stop_now = stop && stop->load();
    if (!term_sent && (stop_now || (timeout_s > 0 && elapsed > timeout_s))) {
      r.timed_out = !stop_now;
      r.stopped = stop_now;
      ::kill(own_group ? -pid : pid, SIGTERM);
      term_sent = true;
      term_at = std::chrono::steady_clock::now();
    } else if (term_sent && std::chrono::steady_clock::now() - term_at > std::chrono::seconds(5)) {
      ::kill(own_group ? -pid : pid, SIGKILL);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.peak_rss_mb = static_cast<double>(usage.ru_maxrss) / 1024.0;
  if (WIFEXITED(status))
    r.exit_code = WEXITSTATUS(status);
  else if (WIFSIGNALED(status))
    r.exit_code = 128 + WTERMSIG(status);
  return r;
}

/** The last line of a log that names an error, else its last non-empty line (at most 300 characters). */
std::string lastErrorLine(const std::string& log_path) {
  std::string best, last;
  std::ifstream in(log_path);
  for (std::string line; std::getline(in, line);) {
    const std::string t = core::trim(line);
    if (t.empty()) continue;
    last = t;
    if (t.find("error") != std::string::npos || t.find("Error") != std::string::npos) best = t;
  }
  std::string s = best.empty() ? last : best;
  if (s.size() > 300) s = s.substr(0, 300) + "...";
  return s;
}

std::string shellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

/** "0,2,5-9": Slurm's array syntax for sorted indices. */
std::string ranges(const std::vector<size_t>& idx) {
  std::string out;
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && idx[j + 1] == idx[j] + 1) ++j;
    out += (out.empty() ? "" : ",") + std::to_string(idx[i]) + (j > i ? "-" + std::to_string(idx[j]) : "");
    i = j + 1;
  }
  return out;
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string numberText(double v) {
  if (!std::isfinite(v)) return std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
  std::ostringstream os;
  os << std::setprecision(10) << v;
  return os.str();
}

std::string jobDir(const RunContext& ctx, const Job& job) { return (fs::path(ctx.out_dir) / "jobs" / job.id).string(); }

}  // namespace

void flattenNumbers(const nlohmann::json& j, const std::string& prefix, nlohmann::json& out) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) flattenNumbers(*it, prefix.empty() ? it.key() : prefix + "." + it.key(), out);
  } else if (j.is_boolean()) {
    out[prefix] = j.get<bool>() ? 1 : 0;
  } else if (j.is_number()) {
    out[prefix] = j;
  }
}

bool isMeasurement(const std::string& column) {
  if (column == "wall_s" || column == "peak_rss_mb") return true;
  for (const auto& tok : core::split(core::toLower(column), "._")) {
    if (tok == "ms" || tok == "fps" || tok == "second" || tok == "seconds" || tok == "wall" || tok == "cpu" || tok == "rss")
      return true;
  }
  return false;
}

SweepSpec loadSweep(const std::string& path) {
  if (!fs::is_regular_file(path)) throw ConfigError(path + ": no such sweep file");
  const auto doc = core::IniDocument::loadFile(path);
  SweepSpec s;
  s.path = fs::absolute(path).lexically_normal().string();
  s.text = readText(path);
  // Unnamed: the file's stem, when it makes a valid name.
  if (const std::string stem = fs::path(path).stem().string(); validName(stem)) s.name = stem;
  const Resolver resolve{fs::path(s.path).parent_path()};
  std::vector<std::pair<std::string, std::vector<std::string>>> global_grid;
  std::vector<std::pair<std::string, std::string>> ab_names;
  const core::IniEntry* ab_entry = nullptr;
  for (const auto& sec : doc.sections()) {
    const std::string where = core::where(sec.file, sec.line);
    if (sec.name == "sweep") {
      const std::vector<std::string> keys{"name", "repeats", "threads", "timeout_s", "metrics", "ab_pairs"};
      for (const auto& e : sec.entries) {
        if (e.key == "name") {
          if (!validName(e.value))
            throw ConfigError(core::where(e.file, e.line) + ": name '" + e.value + "': letters, digits and _ only");
          s.name = e.value;
        } else if (e.key == "repeats") {
          s.repeats = static_cast<int>(intValue(e, 1, 1000));
        } else if (e.key == "threads") {
          s.threads = static_cast<int>(intValue(e, 0, 64));
        } else if (e.key == "timeout_s") {
          s.timeout_s = doubleValue(e, 0);
        } else if (e.key == "metrics") {
          s.metrics = splitList(e.value);
        } else if (e.key == "ab_pairs") {
          ab_entry = &e;
          for (const auto& p : splitList(e.value)) {
            const auto parts = core::split(p, ":");
            if (parts.size() != 2)
              throw ConfigError(core::where(e.file, e.line) + ": ab_pairs '" + p + "': expected configA:configB");
            ab_names.emplace_back(core::trim(parts[0]), core::trim(parts[1]));
          }
        } else {
          unknownKey(sec, e, keys);
        }
      }
    } else if (core::startsWith(sec.name, "log.")) {
      LogSpec log;
      log.name = sec.name.substr(4);
      log.where = where;
      if (!validName(log.name)) throw ConfigError(where + ": [" + sec.name + "]: a log's name takes letters, digits and _ only");
      const std::vector<std::string> keys{"rawlog", "simulate", "simulate_set", "dataset", "importer", "ground_truth"};
      for (const auto& e : sec.entries) {
        if (e.key == "rawlog")
          log.rawlog = resolve(e.value, e);
        else if (e.key == "simulate")
          log.simulate = resolve(e.value, e);
        else if (e.key == "simulate_set")
          log.simulate_set = e.value;
        else if (e.key == "dataset")
          log.dataset = resolve(e.value, e, true);
        else if (e.key == "importer")
          log.importer = e.value;
        else if (e.key == "ground_truth")
          log.ground_truth = resolve(e.value, e);
        else
          unknownKey(sec, e, keys);
      }
      const int sources = !log.rawlog.empty() + !log.simulate.empty() + !log.dataset.empty();
      if (sources != 1) throw ConfigError(where + ": [" + sec.name + "] needs exactly one of rawlog, simulate, dataset");
      if (!log.dataset.empty() && log.importer.empty())
        throw ConfigError(where + ": [" + sec.name + "]: dataset needs importer (an `orbis import` format: kitti, euroc, ...)");
      for (const auto& l : s.logs)
        if (l.name == log.name) throw ConfigError(where + ": log '" + log.name + "' is already defined at " + l.where);
      s.logs.push_back(log);
    } else if (core::startsWith(sec.name, "config.")) {
      ConfigSpec c;
      c.name = sec.name.substr(7);
      c.where = where;
      if (!validName(c.name)) throw ConfigError(where + ": [" + sec.name + "]: a config's name takes letters, digits and _ only");
      for (const auto& e : sec.entries) {
        if (e.key == "file") {
          c.file = resolve(e.value, e);
        } else if (e.key == "threads") {
          c.threads = static_cast<int>(intValue(e, 0, 64));
        } else if (e.key == "logs") {
          c.logs = splitList(e.value);
          if (c.logs.empty()) throw ConfigError(core::where(e.file, e.line) + ": logs: no names");
          for (const auto& n : c.logs)
            if (std::none_of(s.logs.begin(), s.logs.end(), [&](const LogSpec& l) { return l.name == n; }))
              throw ConfigError(core::where(e.file, e.line) + ": logs: no [log." + n + "] above this section");
        } else if (core::startsWith(e.key, "grid.") && validOverrideKey(e.key.substr(5))) {
          const auto values = splitList(e.value);
          if (values.empty()) throw ConfigError(core::where(e.file, e.line) + ": " + e.key + ": no values");
          c.grid.emplace_back(e.key.substr(5), values);
        } else if (validOverrideKey(e.key)) {
          c.overrides.emplace_back(e.key, e.value);
        } else {
          throw ConfigError(core::where(e.file, e.line) + ": unknown key '" + e.key + "' in [" + sec.name +
                            "] (keys: file, threads, logs, <section>.<key> = value, grid.<section>.<key> = v1, v2, ...)");
        }
      }
      for (const auto& x : s.configs)
        if (x.name == c.name) throw ConfigError(where + ": config '" + c.name + "' is already defined at " + x.where);
      s.configs.push_back(c);
    } else if (sec.name == "grid") {
      for (const auto& e : sec.entries) {
        if (!validOverrideKey(e.key))
          throw ConfigError(core::where(e.file, e.line) + ": [grid] key '" + e.key + "': expected <section>.<key>");
        const auto values = splitList(e.value);
        if (values.empty()) throw ConfigError(core::where(e.file, e.line) + ": " + e.key + ": no values");
        global_grid.emplace_back(e.key, values);
      }
    } else {
      throw ConfigError(where + ": unknown section [" + sec.name + "]" +
                        core::didYouMean(sec.name, {"sweep", "grid", "log.", "config."}) +
                        " (sections: [sweep], [grid], [log.<name>], [config.<name>])");
    }
  }
  if (s.logs.empty()) throw ConfigError(s.path + ": no [log.<name>] section: a sweep needs at least one log");
  if (s.configs.empty()) throw ConfigError(s.path + ": no [config.<name>] section: a sweep needs at least one config");
  for (auto& c : s.configs) {
    for (const auto& g : global_grid) {
      for (const auto& own : c.grid)
        if (own.first == g.first)
          throw ConfigError(c.where + ": [config." + c.name + "] grid." + g.first + " is also in [grid]");
      c.grid.push_back(g);
    }
    for (const auto& g : c.grid)
      for (const auto& o : c.overrides)
        if (o.first == g.first)
          throw ConfigError(c.where + ": [config." + c.name + "] " + g.first + " is both a fixed value and a grid");
  }
  for (const auto& [a, b] : ab_names) {
    for (const auto& n : {a, b}) {
      if (std::none_of(s.configs.begin(), s.configs.end(), [&](const ConfigSpec& c) { return c.name == n; }))
        throw ConfigError(core::where(ab_entry->file, ab_entry->line) + ": ab_pairs: no [config." + n + "]");
    }
    s.ab_pairs.emplace_back(a, b);
  }
  for (const auto& m : s.metrics)
    if (m.find_first_of(" ,") != std::string::npos) throw ConfigError(s.path + ": metrics: bad name '" + m + "'");
  return s;
}

std::vector<Job> expand(const SweepSpec& spec) {
  std::vector<Job> jobs;
  for (const auto& log : spec.logs) {
    for (const auto& c : spec.configs) {
      if (!c.logs.empty() && std::find(c.logs.begin(), c.logs.end(), log.name) == c.logs.end()) continue;
      // Grid points in file order, the last key varying fastest.
      std::vector<size_t> at(c.grid.size(), 0);
      auto advance = [&] {
        for (size_t g = c.grid.size(); g-- > 0;) {
          if (++at[g] < c.grid[g].second.size()) return true;
          at[g] = 0;
        }
        return false;
      };
      do {
        Job base;
        base.log = log.name;
        base.config = c.name;
        base.overrides = c.overrides;
        for (size_t g = 0; g < c.grid.size(); ++g) base.grid_point.emplace_back(c.grid[g].first, c.grid[g].second[at[g]]);
        base.overrides.insert(base.overrides.end(), base.grid_point.begin(), base.grid_point.end());
        base.threads = c.threads >= 0 ? c.threads : spec.threads;
        std::string tag;
        for (const auto& [k, v] : base.grid_point) tag += k + "=" + v + ";";
        std::string recipe = "config " + (c.file.empty() ? std::string() : readText(c.file)) + "\nthreads " +
                             std::to_string(base.threads) + "\nlog " + log.rawlog + "|" + log.simulate + "|" +
                             (log.simulate.empty() ? "" : readText(log.simulate)) + "|" + log.simulate_set + "|" +
                             log.dataset + "|" + log.importer + "|" + log.ground_truth + "\n";
        for (const auto& [k, v] : base.overrides) recipe += k + "=" + v + "\n";
        base.fingerprint = core::hex64(core::fnv1a64(recipe.data(), recipe.size()));
        const std::string stem = log.name + "-" + c.name + (tag.empty() ? "" : "-g" + hex8(tag));
        for (int r = 0; r < spec.repeats; ++r) {
          Job j = base;
          j.repeat = r;
          j.index = jobs.size();
          j.id = stem + "-r" + std::to_string(r);
          jobs.push_back(j);
        }
      } while (advance());
    }
  }
  std::set<std::string> ids;
  for (const auto& j : jobs)
    if (!ids.insert(j.id).second) throw ConfigError(spec.path + ": two jobs share the id " + j.id + " (grid values hash alike)");
  return jobs;
}

const Job& findJob(const std::vector<Job>& jobs, const std::string& index_or_id) {
  const auto n = core::parseInt(index_or_id);
  if (n && *n >= 0 && static_cast<size_t>(*n) < jobs.size()) return jobs[static_cast<size_t>(*n)];
  for (const auto& j : jobs)
    if (j.id == index_or_id) return j;
  throw ConfigError("no job '" + index_or_id + "' in this sweep (" + std::to_string(jobs.size()) + " jobs: 0.." +
                    std::to_string(jobs.size() - 1) + " or an id from `orbis sweep --list`)");
}

std::pair<std::string, std::string> prepareLog(const SweepSpec& spec, const LogSpec& log, const RunContext& ctx) {
  (void)spec;
  if (!log.rawlog.empty()) return {log.rawlog, log.ground_truth};
  const fs::path dir = fs::path(ctx.out_dir) / "logs" / log.name;
  fs::create_directories(dir);
  const std::string rawlog = (dir / (log.name + ".rawlog")).string();
  std::string recipe, gt;
  std::vector<std::string> argv{ctx.orbis};
  if (!log.simulate.empty()) {
    recipe = "simulate " + log.simulate + " " + log.simulate_set;
    argv.insert(argv.end(), {"simulate", "-c", log.simulate, "-o", rawlog, "-q"});
    for (const auto& kv : core::split(log.simulate_set, " \t"))
      if (!core::trim(kv).empty()) argv.insert(argv.end(), {"--set", core::trim(kv)});
    gt = (dir / (log.name + "_gt_camera.tum")).string();
  } else {
    recipe = "import " + log.importer + " " + log.dataset;
    gt = (dir / (log.name + "_gt.tum")).string();
    argv.insert(argv.end(), {"import", log.importer, log.dataset, "-o", rawlog, "-q"});
    if (log.ground_truth.empty() && (log.importer == "euroc" || log.importer == "kitti" || log.importer == "kitti-oxts"))
      argv.insert(argv.end(), {"--gt", gt});
  }
  if (!log.ground_truth.empty()) gt = log.ground_truth;
  FileLock lock((dir / ".lock").string());
  const fs::path ready = dir / ".ready";
  if (fs::exists(ready)) {
    if (readText(ready.string()) != recipe)
      throw core::InputError(log.where + ": log '" + log.name + "' in " + dir.string() +
                             " was made by another recipe; remove that folder to make it again");
  } else {
    std::cerr << "sweep: making log " << log.name << " (" << recipe << ")\n";
    const auto r = spawn(argv, (dir / "make.log").string(), false, 0, ctx.stop);
    if (r.stopped) throw core::Interrupted("stopped while making log " + log.name);
    if (r.exit_code != 0)
      throw core::InputError(log.where + ": making log '" + log.name + "' failed (exit " + std::to_string(r.exit_code) +
                             "): " + lastErrorLine((dir / "make.log").string()) + " (" + (dir / "make.log").string() + ")");
    const std::string text = recipe;
    core::writeFileAtomically(ready.string(), {&text}, "the log's recipe");
  }
  if (!fs::exists(gt)) gt.clear();
  return {rawlog, gt};
}

bool finished(const RunContext& ctx, const Job& job) {
  const fs::path p = fs::path(jobDir(ctx, job)) / "result.json";
  if (!fs::is_regular_file(p)) return false;
  try {
    const auto j = nlohmann::json::parse(readText(p.string()));
    return j.value("job", std::string()) == job.id && j.value("fingerprint", std::string()) == job.fingerprint;
  } catch (const std::exception&) {
    return false;
  }
}

nlohmann::json runJob(const SweepSpec& spec, const Job& job, const RunContext& ctx) {
  const fs::path dir = jobDir(ctx, job);
  fs::create_directories(dir);
  FileLock lock((dir / ".lock").string());  // one process per job, whatever engine started it
  const fs::path result_path = dir / "result.json";
  if (finished(ctx, job)) return nlohmann::json::parse(readText(result_path.string()));

  const auto& log = *std::find_if(spec.logs.begin(), spec.logs.end(), [&](const LogSpec& l) { return l.name == job.log; });
  const auto& cfg = *std::find_if(spec.configs.begin(), spec.configs.end(), [&](const ConfigSpec& c) { return c.name == job.config; });
  nlohmann::json res;
  res["job"] = job.id;
  res["fingerprint"] = job.fingerprint;
  res["index"] = job.index;
  res["log"] = job.log;
  res["config"] = job.config;
  res["repeat"] = job.repeat;
  res["overrides"] = nlohmann::json::object();
  for (const auto& [k, v] : job.overrides) res["overrides"][k] = v;
  res["grid"] = nlohmann::json::object();
  for (const auto& [k, v] : job.grid_point) res["grid"][k] = v;
  res["error"] = "";
  nlohmann::json metrics = nlohmann::json::object();

  std::string rawlog, gt;
  try {
    std::tie(rawlog, gt) = prepareLog(spec, log, ctx);
  } catch (const core::Interrupted&) {
    throw;
  } catch (const std::exception& e) {
    res["status"] = "failed";
    res["exit_code"] = -1;
    res["error"] = e.what();
  }
  const fs::path run_dir = dir / "run";
  if (!res.contains("status")) {
    std::error_code ec;
    fs::remove_all(run_dir, ec);  // a killed attempt's partial outputs
    fs::remove(dir / "run.log", ec);
    std::vector<std::string> argv{ctx.orbis, "run", "-i", rawlog, "-o", run_dir.string(), "--threads", std::to_string(job.threads)};
    if (!cfg.file.empty()) argv.insert(argv.end(), {"-c", cfg.file});
    for (const auto& [k, v] : job.overrides) argv.insert(argv.end(), {"--set", k + "=" + v});
    {
      std::ofstream cmd(dir / "command.txt");
      for (const auto& a : argv) cmd << shellQuote(a) << " ";
      cmd << "\n";
    }
    const auto r = spawn(argv, (dir / "run.log").string(), false, spec.timeout_s, ctx.stop);
    // A stop reaches the run too (same process group): whichever noticed first, no result.
    if (r.stopped || (ctx.stop && ctx.stop->load())) throw core::Interrupted("stopped during job " + job.id);
    res["exit_code"] = r.exit_code;
    res["wall_s"] = r.wall_s;
    res["peak_rss_mb"] = r.peak_rss_mb;
    if (r.timed_out) {
      res["status"] = "timeout";
      res["error"] = "killed after timeout_s = " + core::formatDouble(spec.timeout_s);
    } else if (r.exit_code != 0) {
      res["status"] = "failed";
      res["error"] = lastErrorLine((dir / "run.log").string());
    } else {
      res["status"] = "ok";
    }
    const fs::path summary = run_dir / "summary.json";
    nlohmann::json summary_json = nlohmann::json::object();
    if (fs::is_regular_file(summary)) {
      try {
        summary_json = nlohmann::json::parse(readText(summary.string()));
        flattenNumbers(summary_json, "summary", metrics);
      } catch (const std::exception& e) {
        res["status"] = "failed";
        res["error"] = std::string("summary.json unreadable: ") + e.what();
      }
    }
    const fs::path est = run_dir / "trajectory_tum.txt";
    if (res["status"] == "ok" && !gt.empty() && fs::is_regular_file(est)) {
      try {
        eval::EvalParams ep;
        const fs::path eff = run_dir / "config_effective.ini";
        if (fs::is_regular_file(eff)) ep.load(core::IniDocument::loadFile(eff.string()));
        const auto gt_traj = io::readTrajectory(gt), est_traj = io::readTrajectory(est.string());
        const auto report = eval::evaluate(gt_traj, est_traj, ep);
        flattenNumbers(eval::toJson(report), "eval", metrics);
        // The GPS-SLAM paper's erroneous frames (> 1 m, each map aligned on its own), as orbis compare.
        const bool mono = summary_json.value("mode", std::string()) == "monocular";
        metrics["eval.erroneous_frames_1m"] =
            eval::erroneousFrames(gt_traj, est_traj,
                                  eval::readFrameMaps((run_dir / "frames.csv").string()), mono ? "sim3" : "se3", 1.0);
        // False map points (the paper's), where the log is simulated: its world is known.
        const fs::path sim_cfg = fs::path(rawlog).parent_path() / (fs::path(rawlog).stem().string() + ".config_effective.ini");
        if (fs::is_regular_file(sim_cfg) && fs::is_regular_file(run_dir / "map_points.csv")) {
          const auto doc = core::IniDocument::loadFile(sim_cfg.string());
          if (doc.section("sim")) {
            sim::SimConfig sc;
            sc.load(doc);
            const auto world = sim::buildWorld(sc);  // 0.5 s for the car sample's world
            const auto fp = eval::falseMapPoints(eval::readMapPoints((run_dir / "map_points.csv").string()),
                                                 io::readTum((run_dir / "keyframes_tum.txt").string()), gt_traj,
                                                 world);
            metrics["eval.false_map_points.percent"] = fp.percent();
            metrics["eval.false_map_points.false"] = fp.false_points;
            metrics["eval.false_map_points.points"] = fp.points;
          }
        }
        // The path for the report's overlays: at most 600 aligned points with their error.
        nlohmann::json track;
        track["gt"] = nlohmann::json::array();
        track["est"] = nlohmann::json::array();
        track["err"] = nlohmann::json::array();
        track["t"] = nlohmann::json::array();
        const size_t n = report.ape.gt_xyz.size();
        const size_t step = std::max<size_t>(1, (n + 599) / 600);
        for (size_t i = 0; i < n; i += step) {
          const auto& g = report.ape.gt_xyz[i];
          const auto& e = report.ape.est_xyz_aligned[i];
          track["gt"].push_back({g.x(), g.y(), g.z()});
          track["est"].push_back({e.x(), e.y(), e.z()});
          track["err"].push_back(report.ape.errors_m[i]);
          track["t"].push_back(report.ape.times_s[i]);
        }
        const std::string text = track.dump();
        core::writeFileAtomically((dir / "track.json").string(), {&text}, "the job's aligned track");
      } catch (const std::exception& e) {
        // The run succeeded but cannot be compared (nothing tracked, no overlap in time).
        res["status"] = "eval_failed";
        res["error"] = std::string("eval: ") + e.what();
      }
    }
  }
  res["metrics"] = metrics;
  res["ground_truth"] = gt;
  char host[256] = {};
  ::gethostname(host, sizeof host - 1);
  res["host"] = host;
  res["finished_at"] = nowIso();
  const std::string text = res.dump(1);
  core::writeFileAtomically(result_path.string(), {&text}, "the job's result");
  return res;
}

namespace {
std::vector<size_t> pendingJobs(const std::vector<Job>& jobs, const RunContext& ctx) {
  std::vector<size_t> out;
  for (const auto& j : jobs)
    if (!finished(ctx, j)) out.push_back(j.index);
  return out;
}
}  // namespace

size_t runLocal(const std::vector<Job>& jobs, const RunContext& ctx, int workers) {
  const auto pending = pendingJobs(jobs, ctx);
  if (pending.size() < jobs.size())
    std::cerr << "sweep: " << jobs.size() - pending.size() << " of " << jobs.size() << " jobs already finished (kept)\n";
  std::atomic<size_t> next{0};
  std::atomic<size_t> done{0};
  std::mutex out_mutex;
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  workers = std::max(1, workers);
  auto worker = [&](int slot) {
    for (;;) {
      if (ctx.stop && ctx.stop->load()) return;
      const size_t k = next.fetch_add(1);
      if (k >= pending.size()) return;
      const Job& job = jobs[pending[k]];
      fs::create_directories(jobDir(ctx, job));
      // With several workers each job gets a core of its own (its extraction and BA threads
      // share it), so jobs do not compete; alone, a job may use every core.
      std::vector<int> cpus;
      if (workers > 1) cpus.push_back(slot % cores);
      const auto r = spawn({ctx.orbis, "sweep", "-c", ctx.sweep_ini, "-o", ctx.out_dir, "--job", std::to_string(job.index), "-q"},
                           (fs::path(jobDir(ctx, job)) / "job.log").string(), true, 0, ctx.stop, cpus);
      const size_t d = ++done;
      std::string status = r.stopped ? "stopped" : "exit " + std::to_string(r.exit_code);
      if (!r.stopped && finished(ctx, job)) {
        try {
          const auto res = nlohmann::json::parse(readText((fs::path(jobDir(ctx, job)) / "result.json").string()));
          status = res.value("status", std::string("?"));
          if (status != "ok") status += ": " + res.value("error", std::string());
        } catch (const std::exception&) {
        }
      }
      std::lock_guard<std::mutex> g(out_mutex);
      std::cerr << "sweep: [" << d << "/" << pending.size() << "] " << job.id << ": " << status << " ("
                << std::fixed << std::setprecision(1) << r.wall_s << " s)\n";
    }
  };
  std::vector<std::thread> threads;
  for (int w = 0; w < workers; ++w) threads.emplace_back(worker, w);
  for (auto& t : threads) t.join();
  return done.load();
}

int runParallel(const std::vector<Job>& jobs, const RunContext& ctx, int workers, const std::string& extra_args) {
  const auto pending = pendingJobs(jobs, ctx);
  const fs::path dir = fs::path(ctx.out_dir) / "parallel";
  fs::create_directories(dir);
  std::string list;
  for (size_t k : pending) list += std::to_string(k) + "\n";
  core::writeFileAtomically((dir / "jobs.txt").string(), {&list}, "the job list");
  if (pending.empty()) return 0;
  // {%} is parallel's slot number (1..N): each slot's job pinned to a core of its own, as in the local pool.
  const std::string cmd = "parallel --will-cite --halt never -j " + std::to_string(std::max(1, workers)) + " " + extra_args +
                          " -a " + shellQuote((dir / "jobs.txt").string()) + " --joblog " +
                          shellQuote((dir / "joblog.txt").string()) + " " + shellQuote(ctx.orbis) + " sweep -c " +
                          shellQuote(ctx.sweep_ini) + " -o " + shellQuote(ctx.out_dir) + " --job {} --slot {%} -q";
  std::cerr << "sweep: " << cmd << "\n";
  const auto r = spawn({"/bin/sh", "-c", cmd}, (dir / "parallel.log").string(), true, 0, ctx.stop);
  return r.exit_code;
}

int runSlurm(const SweepSpec& spec, const std::vector<Job>& jobs, const RunContext& ctx, int workers, bool submit,
             const std::string& extra_args) {
  const auto pending = pendingJobs(jobs, ctx);
  const fs::path dir = fs::path(ctx.out_dir) / "slurm";
  fs::create_directories(dir);
  if (pending.empty()) return 0;
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# Written by orbis sweep: one array task per unfinished job of " << spec.path << ".\n"
    << "# Each task runs `orbis sweep --job K`; `orbis sweep -c ... -o ... --collect` gathers the results.\n"
    << "#SBATCH --job-name=orbis-" << spec.name << "\n"
    << "#SBATCH --array=" << ranges(pending) << (workers > 0 ? "%" + std::to_string(workers) : "") << "\n"
    << "#SBATCH --output=" << (dir / "%A_%a.out").string() << "\n"
    << "#SBATCH --cpus-per-task=1\n"
    << "#SBATCH --ntasks=1\n"
    << "exec " << shellQuote(ctx.orbis) << " sweep -c " << shellQuote(ctx.sweep_ini) << " -o " << shellQuote(ctx.out_dir)
    << " --job \"$SLURM_ARRAY_TASK_ID\" -q\n";
  const std::string text = s.str();
  const std::string script = (dir / "sweep.sbatch").string();
  core::writeFileAtomically(script, {&text}, "the sbatch script");
  ::chmod(script.c_str(), 0755);
  if (!submit) {
    std::cerr << "sweep: wrote " << script << " (submit it with sbatch; then collect with --collect)\n";
    return 0;
  }
  const std::string cmd = "sbatch --wait --parsable " + extra_args + " " + shellQuote(script);
  std::cerr << "sweep: " << cmd << "\n";
  const std::string log = (dir / "sbatch.log").string();
  std::error_code ec;
  fs::remove(log, ec);
  const auto r = spawn({"/bin/sh", "-c", cmd}, log, true, 0, ctx.stop);
  if (r.stopped) {
    // The array lives on in Slurm after sbatch is gone: cancel it (--parsable printed its id).
    const std::string id = core::trim(core::split(readText(log), "\n;").empty() ? "" : core::split(readText(log), "\n;")[0]);
    if (!id.empty() && std::all_of(id.begin(), id.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
      std::cerr << "sweep: cancelling Slurm job " << id << "\n";
      spawn({"/bin/sh", "-c", "scancel " + id}, (dir / "scancel.log").string(), false, 30, nullptr);
    }
  }
  return r.exit_code;
}

nlohmann::json collect(const SweepSpec& spec, const std::vector<Job>& jobs, const RunContext& ctx) {
  (void)spec;
  nlohmann::json rows = nlohmann::json::array();
  std::set<std::string> metric_names;
  for (const auto& job : jobs) {
    nlohmann::json row;
    nlohmann::json res = nlohmann::json::object();
    if (finished(ctx, job)) res = nlohmann::json::parse(readText((fs::path(jobDir(ctx, job)) / "result.json").string()));
    std::string overrides;
    for (const auto& [k, v] : job.overrides) overrides += (overrides.empty() ? "" : ";") + k + "=" + v;
    row["job"] = job.id;
    row["index"] = job.index;
    row["log"] = job.log;
    row["config"] = job.config;
    row["repeat"] = job.repeat;
    row["overrides"] = overrides;
    row["status"] = res.value("status", std::string("pending"));
    row["exit_code"] = res.contains("exit_code") ? res["exit_code"] : nlohmann::json();
    row["error"] = res.value("error", std::string());
    row["wall_s"] = res.contains("wall_s") ? res["wall_s"] : nlohmann::json();
    row["peak_rss_mb"] = res.contains("peak_rss_mb") ? res["peak_rss_mb"] : nlohmann::json();
    if (res.contains("metrics"))
      for (auto it = res["metrics"].begin(); it != res["metrics"].end(); ++it) {
        row[it.key()] = *it;
        metric_names.insert(it.key());
      }
    rows.push_back(row);
  }
  const std::vector<std::string> fixed{"job", "index", "log", "config", "repeat", "overrides", "status", "exit_code", "error", "wall_s", "peak_rss_mb"};
  std::ostringstream csv;
  std::vector<std::string> cols = fixed;
  cols.insert(cols.end(), metric_names.begin(), metric_names.end());
  for (size_t i = 0; i < cols.size(); ++i) csv << (i ? "," : "") << csvField(cols[i]);
  csv << "\n";
  for (const auto& row : rows) {
    for (size_t i = 0; i < cols.size(); ++i) {
      if (i) csv << ",";
      if (!row.contains(cols[i]) || row[cols[i]].is_null()) continue;
      const auto& v = row[cols[i]];
      if (v.is_string())
        csv << csvField(v.get<std::string>());
      else if (v.is_number())
        csv << numberText(v.get<double>());
      else
        csv << csvField(v.dump());
    }
    csv << "\n";
  }
  const std::string csv_text = csv.str();
  const std::string json_text = rows.dump(1) + "\n";
  core::writeFileAtomically((fs::path(ctx.out_dir) / "results.csv").string(), {&csv_text}, "results.csv");
  core::writeFileAtomically((fs::path(ctx.out_dir) / "results.json").string(), {&json_text}, "results.json");
  return rows;
}

}  // namespace orbis::sweep
