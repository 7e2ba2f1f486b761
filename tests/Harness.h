// Helpers for integration tests: run the orbis program, find the datasets, skip loudly.
#pragma once

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <csignal>
#include <functional>
#include <thread>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace orbis::test {

struct RunResult {
  int rc = -1;
  std::string output;
};

/** Runs a shell command, capturing stdout and stderr together. */
inline RunResult run(const std::string& command) {
  RunResult r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

inline std::string orbis() { return ORBIS_BIN; }
inline std::string quote(const std::string& s) { return "'" + s + "'"; }

inline std::filesystem::path datasets() { return ORBIS_DATASETS_DIR; }

/** Skips (loudly, on stderr as well) when ../shared/datasets or a sub-folder is missing. */
#define ORBIS_REQUIRE_DATASET(sub)                                                          \
  do {                                                                                      \
    const auto _p = orbis::test::datasets() / (sub);                                        \
    if (!std::filesystem::exists(_p)) {                                                     \
      std::fprintf(stderr, "\n*** SKIPPING: dataset %s not found (../shared/datasets is "   \
                           "absent) ***\n\n", _p.string().c_str());                         \
      GTEST_SKIP() << "dataset not found: " << _p;                                          \
    }                                                                                       \
  } while (0)

struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& name) {
    path = std::filesystem::temp_directory_path() / ("orbis_it_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string operator/(const std::string& f) const { return (path / f).string(); }
};

/** Object count reported by MRPT's own `rawlog-edit --info` (run in the log's folder so that it
 * finds the external images), or -1 if it failed. */
inline long rawlogEditObjects(const std::string& rawlog, std::string* output = nullptr) {
  const std::filesystem::path p(rawlog);
  const auto r = run("cd " + quote(p.parent_path().string()) + " && rawlog-edit --info -i " +
                     quote(p.filename().string()));
  if (output) *output = r.output;
  if (r.rc != 0) return -1;
  const auto pos = r.output.find("Overall number of objects");
  if (pos == std::string::npos) return -1;
  const auto colon = r.output.find(':', pos);
  return std::stol(r.output.substr(colon + 1));
}

/** `orbis run -c share/orbis/config/<config> -i rawlog -o out`. */
inline RunResult runTracker(const std::string& config, const std::string& rawlog, const std::string& out,
                            const std::string& extra = "") {
  return run(orbis() + " run -c " + quote(std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/" + config) + " -i " +
             quote(rawlog) + " -o " + quote(out) + (extra.empty() ? "" : " " + extra));
}

/** `orbis eval --json` of an estimate against ground truth (`align`: se3 / sim3 / none, empty for
 * the config's); null (and a failure) if it fails. */
inline nlohmann::json evalJson(const std::string& gt, const std::string& est, const std::string& align = "") {
  const auto e = run(orbis() + " eval --json" + (align.empty() ? "" : " --align " + align) + " --gt " + quote(gt) + " --est " + quote(est));
  if (e.rc != 0) {
    ADD_FAILURE() << e.output;
    return {};
  }
  return nlohmann::json::parse(e.output.substr(e.output.find('{')));
}

/** A command started in the background (its own process group, output to `log`), for tests that
 * signal it mid-run. */
struct Background {
  pid_t pid = -1;
  int status_ = 0;
  bool reaped_ = false;
  Background(const std::string& command, const std::string& log) {
    pid = ::fork();
    if (pid == 0) {
      ::setpgid(0, 0);
      const std::string c = "exec " + command + " > " + quote(log) + " 2>&1";
      ::execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
  }
  /** Waits until `ready()` holds (polling every 50 ms) or `timeout_s` passes; false on timeout or
   * when the process ended first. */
  bool waitFor(const std::function<bool()>& ready, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (ready()) return true;
      if (::waitpid(pid, &status_, WNOHANG) == pid) {
        pid = -1;
        reaped_ = true;
        return ready();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }
  void signal(int sig) {
    if (pid > 0) ::kill(pid, sig);
  }
  /** The exit code, or 128 + the signal that ended it (as a shell reports it). */
  int wait() {
    if (pid > 0) {
      ::waitpid(pid, &status_, 0);
      pid = -1;
      reaped_ = true;
    }
    if (!reaped_) return -1;
    const int status = status_;
    return WIFEXITED(status) ? WEXITSTATUS(status) : WIFSIGNALED(status) ? 128 + WTERMSIG(status) : -1;
  }
  Background(const Background&) = delete;
  Background& operator=(const Background&) = delete;
  ~Background() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

/** A file's whole text ("" when it is absent). */
inline std::string fileText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/** Lines in a file (0 when it is absent). */
inline size_t lineCount(const std::string& path) {
  std::ifstream in(path);
  size_t n = 0;
  std::string line;
  while (std::getline(in, line)) ++n;
  return n;
}

inline bool haveRawlogEdit() { return run("command -v rawlog-edit").rc == 0; }
inline bool haveGraphSlam() { return run("command -v graph-slam").rc == 0; }
inline bool haveTool(const std::string& name) { return run("command -v " + name).rc == 0; }

}  // namespace orbis::test
