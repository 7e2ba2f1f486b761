// orbis bench [--case NAME] [--out DIR]: named benchmark cases, each run in a child process so
// that its peak memory is its own; writes DIR/results.md and DIR/results.json.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>

#include "AppConfig.h"
#include "Verbs.h"
#include "orbis/bench/Bench.h"
#include "orbis/core/Error.h"

namespace fs = std::filesystem;

namespace orbis::app {
namespace {

/** Runs one case in a child process; returns its metrics plus peak RSS. */
nlohmann::json runIsolated(const bench::Case& c, const fs::path& work) {
  int fds[2];
  if (::pipe(fds) != 0) throw core::Error("bench: pipe failed");
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    nlohmann::json out;
    try {
      for (const auto& m : c.run(work))
        out["metrics"].push_back({{"name", m.name}, {"unit", m.unit}, {"value", m.value}, {"target", m.target},
                                  {"comparison", m.comparison},
                                  {"met", m.not_applicable || !m.hasTarget() ? nlohmann::json() : nlohmann::json(m.met())},
                                  {"verdict", m.verdict()}});
    } catch (const std::exception& e) {
      out["error"] = e.what();
    }
    const std::string text = out.dump();
    const ssize_t written = ::write(fds[1], text.data(), text.size());
    (void)written;
    ::close(fds[1]);
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string text;
  char buf[4096];
  ssize_t n;
  while ((n = ::read(fds[0], buf, sizeof(buf))) > 0) text.append(buf, static_cast<size_t>(n));
  ::close(fds[0]);
  int status = 0;
  rusage usage{};
  ::wait4(pid, &status, 0, &usage);
  nlohmann::json j = text.empty() ? nlohmann::json{{"error", "case crashed"}} : nlohmann::json::parse(text);
  j["peak_rss_mb"] = usage.ru_maxrss / 1024.0;
  return j;
}

}  // namespace

Runner addBenchVerb(CLI::App& app, CommonOptions& common) {
  auto* cmd = app.add_subcommand("bench", "Run benchmark cases and write results.md / results.json");
  struct Options {
    std::vector<std::string> only;
    std::string out = "bench";
    bool list = false;
    bool keep = false;
    int repeats = 3;
    std::string datasets;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("--case", o->only, "run only these cases (repeatable)");
  cmd->add_option("-o,--output,--out", o->out, "folder for results.md and results.json");
  cmd->add_option("--datasets", o->datasets, "folder of the real dataset extracts (default: ORBIS_DATASETS_DIR, else the build tree's link share/orbis/datasets)");
  cmd->add_flag("--list", o->list, "list the cases");
  cmd->add_flag("--keep", o->keep, "keep the generated data under <out>/work");
  cmd->add_option("--repeats", o->repeats, "interleaved repeats (A, B, A, B, ...) for timing ratios")->check(CLI::PositiveNumber);
  addCommonOptions(cmd, common);
  return [o, &common]() {
    bench::Options options = bench::defaultOptions();
    options.vocabulary = shippedVocabulary();
    options.repeats = o->repeats;
    if (!o->datasets.empty()) options.datasets_dir = o->datasets;
    // --set section.key=value: merged into every run configuration of the cases.
    for (const auto& ov : common.overrides) {
      const auto eq = ov.find('='), dot = ov.find('.');
      if (eq == std::string::npos || dot == std::string::npos || dot > eq)
        throw core::ConfigError("bench: --set expects section.key=value, got '" + ov + "'");
      options.run_overrides += "[" + ov.substr(0, dot) + "]\n" + ov.substr(dot + 1, eq - dot - 1) + " = " + ov.substr(eq + 1) + "\n";
    }
    const auto all = bench::cases(options);
    if (o->list) {
      for (const auto& c : all) std::printf("%-20s %s\n", c.name.c_str(), c.description.c_str());
      return 0;
    }
    for (const auto& name : o->only) {
      bool known = false;
      for (const auto& c : all) known = known || c.name == name;
      if (!known) throw core::ConfigError("bench: unknown case '" + name + "' (see orbis bench --list)");
    }
    fs::create_directories(o->out);
    nlohmann::json results;
    char host[256] = "";
    ::gethostname(host, sizeof(host) - 1);
    results["machine"] = {{"cores", ::sysconf(_SC_NPROCESSORS_ONLN)}, {"host", host}};
    results["repeats"] = o->repeats;
    std::ofstream md(fs::path(o->out) / "results.md");
    md << "# orbis bench results\n\n| case | metric | value | target | met |\n|---|---|---|---|---|\n";
    bool all_met = true;
    for (const auto& c : all) {
      if (!o->only.empty() && std::find(o->only.begin(), o->only.end(), c.name) == o->only.end()) continue;
      const fs::path work = fs::path(o->out) / "work" / c.name;
      fs::remove_all(work);
      fs::create_directories(work);
      std::fprintf(stderr, "bench: %s ...\n", c.name.c_str());
      nlohmann::json r = runIsolated(c, work);
      r["description"] = c.description;
      results["cases"][c.name] = r;
      if (r.contains("error")) {
        md << "| " << c.name << " | error | " << r["error"].get<std::string>() << " | | no |\n";
        all_met = false;
      }
      for (const auto& m : r["metrics"]) {
        char line[512];
        const std::string target = m["comparison"].get<std::string>().empty()
                                       ? ""
                                       : m["comparison"].get<std::string>() + " " + nlohmann::json(m["target"]).dump();
        std::snprintf(line, sizeof(line), "| %s | %s%s | %.4g | %s | %s |\n", c.name.c_str(),
                      m["name"].get<std::string>().c_str(),
                      m["unit"].get<std::string>().empty() ? "" : (" [" + m["unit"].get<std::string>() + "]").c_str(),
                      m["value"].get<double>(), target.c_str(), m["verdict"].get<std::string>().c_str());
        md << line;
        all_met = all_met && m["verdict"].get<std::string>() != "NO";
      }
      char rss[160];
      std::snprintf(rss, sizeof(rss), "| %s | peak RSS [MB] | %.1f | | |\n", c.name.c_str(), r["peak_rss_mb"].get<double>());
      md << rss;
      if (!o->keep) fs::remove_all(work);
    }
    std::ofstream(fs::path(o->out) / "results.json") << results.dump(2) << "\n";
    std::printf("bench results -> %s/results.md, %s/results.json (%s)\n", o->out.c_str(), o->out.c_str(),
                all_met ? "all targets met" : "some targets missed");
    return 0;
  };
}

}  // namespace orbis::app
