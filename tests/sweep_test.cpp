// orbis sweep and orbis report end to end: 3 logs x 4 configs x 2 repeats through the local pool,
// killed half way and resumed, through GNU parallel and a real single-node Slurm, a failing job,
// and the report in headless Chromium.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>

#include "Harness.h"

namespace fs = std::filesystem;
using namespace orbis;

namespace {

/** results.csv as rows of column -> text. */
std::vector<std::map<std::string, std::string>> readCsv(const std::string& path) {
  std::vector<std::map<std::string, std::string>> rows;
  std::ifstream in(path);
  std::string line;
  auto fields = [](const std::string& l) {
    std::vector<std::string> f;
    std::string cur;
    bool q = false;
    for (size_t i = 0; i < l.size(); ++i) {
      const char c = l[i];
      if (q) {
        if (c == '"' && i + 1 < l.size() && l[i + 1] == '"') cur += '"', ++i;
        else if (c == '"') q = false;
        else cur += c;
      } else if (c == '"') {
        q = true;
      } else if (c == ',') {
        f.push_back(cur), cur.clear();
      } else {
        cur += c;
      }
    }
    f.push_back(cur);
    return f;
  };
  if (!std::getline(in, line)) return rows;
  const auto header = fields(line);
  while (std::getline(in, line)) {
    const auto f = fields(line);
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < header.size() && i < f.size(); ++i) row[header[i]] = f[i];
    rows.push_back(row);
  }
  return rows;
}

/** The columns of results.csv that are measured times or memory (as sweep::isMeasurement). */
bool measurement(const std::string& c) {
  if (c == "wall_s" || c == "peak_rss_mb") return true;
  static const std::regex tok("(^|[._])(ms|fps|second|seconds|wall|cpu|rss)([._]|$)");
  return std::regex_search(c, tok);
}

/** Differences between two results.csv outside the measured columns ("" when none). */
std::string compareResults(const std::string& a, const std::string& b) {
  const auto ra = readCsv(a), rb = readCsv(b);
  if (ra.size() != rb.size()) return "row counts " + std::to_string(ra.size()) + " vs " + std::to_string(rb.size());
  std::string out;
  size_t compared = 0;
  for (size_t i = 0; i < ra.size(); ++i) {
    for (const auto& [k, v] : ra[i]) {
      if (measurement(k)) continue;
      ++compared;
      const auto it = rb[i].find(k);
      if (it == rb[i].end() || it->second != v) out += ra[i].at("job") + " " + k + ": " + v + " vs " + (it == rb[i].end() ? "(none)" : it->second) + "\n";
      if (out.size() > 2000) return out;
    }
  }
  if (compared < ra.size() * 50) out += "too few columns compared\n";
  return out;
}

struct SweepData {
  fs::path dir;
  std::string sweep_ini;
  std::string reference;  ///< results.csv of the uninterrupted local sweep
};

/** The logs and the reference sweep, made once per build of the orbis program and shared by the
 * tests of this file (ctest runs each in its own process, maybe two at once: a lock orders them). */
SweepData& data() {
  static SweepData d;
  if (!d.dir.empty()) return d;
  d.dir = fs::path(ORBIS_BINARY_DIR) / "tests_sweep";
  fs::create_directories(d.dir.parent_path());
  const int lock = ::open((d.dir.string() + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
  ::flock(lock, LOCK_EX);  // released when this test process ends
  const std::string stamp = std::to_string(fs::file_size(test::orbis())) + " " +
                            std::to_string(fs::last_write_time(test::orbis()).time_since_epoch().count());
  d.sweep_ini = (d.dir / "sweep.ini").string();
  d.reference = (d.dir / "ref" / "results.csv").string();
  if (test::fileText((d.dir / "stamp").string()) == stamp && fs::exists(d.reference)) return d;
  fs::remove_all(d.dir);
  fs::create_directories(d.dir);
  std::string logs;
  for (int i = 0; i < 3; ++i) {
    const std::string stem = (d.dir / ("log" + std::to_string(i))).string();
    const auto r = test::run(test::orbis() + " simulate -q -c " + std::string(ORBIS_SOURCE_DIR) + "/rawlogs/car_stereo_gps.ini -o " +
                             stem + ".rawlog --set sim.duration_s=3 --set sim_camera.width_px=320 --set sim_camera.height_px=240"
                             " --set sim_camera.fx_px=250 --set sim_camera.fy_px=250 --set sim.texture_size_px=256"
                             " --set sim_route.loop_start_fraction=" + std::to_string(0.1 + 0.3 * i));
    EXPECT_EQ(r.rc, 0) << r.output;
    logs += "[log.l" + std::to_string(i) + "]\nrawlog = " + stem + ".rawlog\nground_truth = " + stem + "_gt_camera.tum\n\n";
  }
  const std::string cfg = std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_car_stereo.ini";
  std::ofstream(d.dir / "sweep.ini") << "[sweep]\nname = it\nrepeats = 2\nab_pairs = a:b\n\n" << logs
                                     << "[config.a]\nfile = " << cfg << "\ngrid.orb.features = 1000, 1500\n\n"
                                     << "[config.b]\nfile = " << cfg << "\ngnss.enabled = false\ngrid.orb.features = 1000, 1500\n";
  const auto r = test::run(test::orbis() + " sweep -c " + d.sweep_ini + " -o " + (d.dir / "ref").string() + " -j 2");
  EXPECT_EQ(r.rc, 0) << r.output;
  if (r.rc == 0) std::ofstream(d.dir / "stamp") << stamp;
  return d;
}

size_t finishedJobs(const fs::path& sweep_dir) {
  size_t n = 0;
  if (!fs::exists(sweep_dir / "jobs")) return 0;
  for (const auto& e : fs::directory_iterator(sweep_dir / "jobs"))
    if (fs::exists(e.path() / "result.json")) ++n;
  return n;
}

}  // namespace

TEST(Sweep, ThreeLogsFourConfigsTwoRepeatsGiveOneRowPerJobWithEveryMetric) {
  auto& d = data();
  const auto rows = readCsv(d.reference);
  ASSERT_EQ(rows.size(), 24u);
  std::set<std::string> ids;
  for (const auto& r : rows) {
    ids.insert(r.at("job"));
    EXPECT_EQ(r.at("status"), "ok") << r.at("job") << ": " << r.at("error");
    EXPECT_FALSE(r.at("eval.ape.translation_m.rmse").empty()) << r.at("job");
    EXPECT_FALSE(r.at("summary.frames").empty());
    EXPECT_GT(std::stod(r.at("peak_rss_mb")), 10.0);
    EXPECT_GT(std::stod(r.at("wall_s")), 0.0);
  }
  EXPECT_EQ(ids.size(), 24u);
  // The offline pipeline is deterministic: the two repeats of a job agree outside the timings.
  for (size_t i = 0; i + 1 < rows.size(); i += 2)
    EXPECT_EQ(rows[i].at("eval.ape.translation_m.rmse"), rows[i + 1].at("eval.ape.translation_m.rmse")) << rows[i].at("job");
  // A second run of the finished sweep runs nothing and rewrites the same results.
  const auto before = test::fileText((d.dir / "ref/jobs" / rows[0].at("job") / "result.json").string());
  const auto r = test::run(test::orbis() + " sweep -c " + d.sweep_ini + " -o " + (d.dir / "ref").string() + " -j 2");
  EXPECT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("24 of 24 jobs already finished"), std::string::npos) << r.output;
  EXPECT_EQ(before, test::fileText((d.dir / "ref/jobs" / rows[0].at("job") / "result.json").string()));
}

TEST(Sweep, KilledHalfWayAndResumedRunsNoJobTwiceAndLosesNone) {
  auto& d = data();
  const fs::path out = d.dir / "killed";
  fs::remove_all(out);
  {
    test::Background sweep(test::orbis() + " sweep -c " + d.sweep_ini + " -o " + out.string() + " -j 2", (d.dir / "killed.log").string());
    ASSERT_TRUE(sweep.waitFor([&] { return finishedJobs(out) >= 12; }, 300)) << test::fileText((d.dir / "killed.log").string());
    sweep.signal(SIGTERM);
    EXPECT_EQ(sweep.wait(), 143) << test::fileText((d.dir / "killed.log").string());
  }
  const size_t done = finishedJobs(out);
  EXPECT_GE(done, 12u);
  EXPECT_LT(done, 24u) << "the sweep ended before it was killed";
  // What each finished job wrote, to check that the resume leaves it alone.
  std::map<std::string, std::string> kept;
  for (const auto& e : fs::directory_iterator(out / "jobs"))
    if (fs::exists(e.path() / "result.json")) kept[e.path().filename().string()] = test::fileText((e.path() / "result.json").string());
  // The jobs killed mid-run left no result and no stray process.
  // ("kille[d]": a pattern that does not match the shell running pgrep itself.)
  EXPECT_NE(test::run("pgrep -f 'tests_sweep/kille[d] --job'").rc, 0) << "job processes outlived the sweep";
  const auto r = test::run(test::orbis() + " sweep -c " + d.sweep_ini + " -o " + out.string() + " -j 2");
  EXPECT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find(std::to_string(done) + " of 24 jobs already finished"), std::string::npos) << r.output;
  std::regex started("\\[\\d+/(\\d+)\\]");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.output, m, started)) << r.output;
  EXPECT_EQ(std::stoul(m[1]), 24 - done) << "the resume ran jobs that had finished";
  for (const auto& [id, text] : kept) EXPECT_EQ(text, test::fileText((out / "jobs" / id / "result.json").string())) << id << " ran twice";
  EXPECT_EQ(compareResults(d.reference, (out / "results.csv").string()), "");
}

TEST(Sweep, GnuParallelGivesTheLocalPoolsResults) {
  if (!test::haveTool("parallel")) {
    std::fprintf(stderr, "\n*** SKIPPING: GNU parallel not installed (Debian package 'parallel') ***\n\n");
    GTEST_SKIP() << "GNU parallel not installed";
  }
  auto& d = data();
  fs::remove_all(d.dir / "parallel");
  const auto r = test::run(test::orbis() + " sweep -c " + d.sweep_ini + " -o " + (d.dir / "parallel").string() + " -j 2 --engine parallel");
  EXPECT_EQ(r.rc, 0) << r.output;
  EXPECT_TRUE(fs::exists(d.dir / "parallel/parallel/joblog.txt"));
  EXPECT_EQ(compareResults(d.reference, (d.dir / "parallel/results.csv").string()), "");
}

TEST(Sweep, ASingleNodeSlurmGivesTheLocalPoolsResults) {
  auto& d = data();
  const fs::path slurm = d.dir / "slurmd";
  fs::remove_all(slurm);
  fs::remove_all(d.dir / "slurm");
  const auto start = test::run(std::string(ORBIS_SOURCE_DIR) + "/scripts/slurm_localhost.sh start " + slurm.string());
  if (start.rc == 3 || start.rc == 4) {
    std::fprintf(stderr, "\n*** SKIPPING: no single-node Slurm here: %s ***\n\n", start.output.c_str());
    GTEST_SKIP() << start.output;
  }
  ASSERT_EQ(start.rc, 0) << start.output;
  const std::string env = "SLURM_CONF=" + (slurm / "slurm.conf").string() + " ";
  const auto r = test::run(env + test::orbis() + " sweep -c " + d.sweep_ini + " -o " + (d.dir / "slurm").string() + " -j 2 --engine slurm");
  test::run(std::string(ORBIS_SOURCE_DIR) + "/scripts/slurm_localhost.sh stop " + slurm.string());
  EXPECT_EQ(r.rc, 0) << r.output << test::fileText((d.dir / "slurm/slurm/sbatch.log").string());
  const std::string script = test::fileText((d.dir / "slurm/slurm/sweep.sbatch").string());
  EXPECT_NE(script.find("#SBATCH --array=0-23%2"), std::string::npos) << script;
  EXPECT_EQ(compareResults(d.reference, (d.dir / "slurm/results.csv").string()), "");
}

TEST(Sweep, AFailingJobIsRecordedAndTheSweepGoesOn) {
  auto& d = data();
  const fs::path dir = d.dir / "failing";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "corrupt.rawlog") << "this is not a rawlog\n";
  std::ofstream(dir / "sweep.ini") << "[log.bad]\nrawlog = corrupt.rawlog\n\n[log.good]\nrawlog = " << (d.dir / "log0.rawlog").string()
                                   << "\n\n[config.c]\nfile = " << ORBIS_SOURCE_DIR << "/share/orbis/config/sim_car_stereo.ini\n";
  const auto r = test::run(test::orbis() + " sweep -c " + (dir / "sweep.ini").string() + " -o " + (dir / "out").string());
  EXPECT_EQ(r.rc, 1) << r.output;
  EXPECT_NE(r.output.find("2 jobs: 1 failed, 1 ok"), std::string::npos) << r.output;
  const auto rows = readCsv((dir / "out/results.csv").string());
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].at("status"), "failed");
  EXPECT_NE(rows[0].at("exit_code"), "0");
  EXPECT_NE(rows[0].at("error").find("corrupt.rawlog"), std::string::npos) << rows[0].at("error");
  EXPECT_EQ(rows[1].at("status"), "ok");
  // A misspelt key in a config's overrides stops the sweep before any job, naming the section.
  std::ofstream(dir / "typo.ini") << "[log.good]\nrawlog = " << (d.dir / "log0.rawlog").string() << "\n\n[config.c]\norb.featurs = 900\n";
  const auto t = test::run(test::orbis() + " sweep -c " + (dir / "typo.ini").string() + " -o " + (dir / "typo").string());
  EXPECT_EQ(t.rc, 2) << t.output;
  EXPECT_NE(t.output.find("[config.c] with orb.featurs=900"), std::string::npos) << t.output;
  EXPECT_NE(t.output.find("did you mean 'features'"), std::string::npos) << t.output;
  EXPECT_FALSE(fs::exists(dir / "typo/jobs"));
}

TEST(Sweep, TheReportLoadsInHeadlessChromiumWithEveryPlotDrawn) {
  auto& d = data();
  const std::string html = (d.dir / "report.html").string();
  const auto r = test::run(test::orbis() + " report " + (d.dir / "ref").string() + " -o " + html);
  ASSERT_EQ(r.rc, 0) << r.output;
  const std::string page = test::fileText(html);
  EXPECT_EQ(page.find("http://"), page.find("http://www.w3.org/2000/svg")) << "the page refers to the network";
  EXPECT_EQ(page.find("https://"), std::string::npos);
  EXPECT_NE(page.find("GPS-SLAM"), std::string::npos);
  std::string chromium;
  for (const char* c : {"chromium", "chromium-browser", "google-chrome"})
    if (test::haveTool(c)) {
      chromium = c;
      break;
    }
  if (chromium.empty()) {
    std::fprintf(stderr, "\n*** SKIPPING the browser check: chromium not installed (Debian package 'chromium') ***\n\n");
    GTEST_SKIP() << "chromium not installed";
  }
  for (const std::string& target : {html, (d.dir / "run_report.html").string()}) {
    if (target != html) {
      const auto rr = test::run(test::orbis() + " report " + (d.dir / "ref/jobs" / readCsv(d.reference)[0].at("job") / "run").string() +
                                " -o " + target);
      ASSERT_EQ(rr.rc, 0) << rr.output;
    }
    const std::string err = (d.dir / "chromium.err").string();
    const auto c = test::run(chromium + " --headless=new --no-sandbox --disable-gpu --enable-logging=stderr --v=0 "
                                        "--virtual-time-budget=5000 --dump-dom file://" + target + " 2>" + err);
    ASSERT_EQ(c.rc, 0) << c.output.substr(0, 2000);
    std::smatch m;
    ASSERT_TRUE(std::regex_search(c.output, m, std::regex("data-check=\"([^\"]*)\""))) << c.output.substr(0, 2000);
    const std::string check = m[1];
    EXPECT_EQ(check.substr(0, 3), "ok ") << target << ": " << check;
    std::regex_search(check, m, std::regex("plots=(\\d+)"));
    EXPECT_GE(std::stoi(m[1]), target == html ? 10 : 2) << check;
    // Console errors (a script error, an empty plot) are logged by Chromium as CONSOLE lines.
    const std::string log = test::fileText(err);
    EXPECT_EQ(log.find(":CONSOLE("), std::string::npos) << log.substr(0, 3000);
  }
}
