// Multi-agent runs end to end, through the orbis program: two simulated agents in one city
// (agent B starts 2 s after agent A, 15 m ahead of A's start on the same route), merged by an
// inter-map loop into one frame; each agent's outputs in agents/<name>/, the server's summary,
// the merged keyframes; one alignment for both agents against the truth; and a corrupt log
// that ends one agent without losing the other's results.
#include <mrpt/obs/CObservationOdometry.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>

#include "Harness.h"
#include "orbis/eval/Metrics.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;
using namespace orbis;

namespace {

struct TwoAgents {
  fs::path dir, a, b;
};

/** The two logs, simulated once per build of the orbis program (about 10 s each) and shared by
 * the tests of this file: ctest runs each test in its own process, maybe two at once, so a lock
 * orders them and a stamp, written last, says the logs are complete. */
const TwoAgents& twoAgents() {
  static TwoAgents t = [] {
    TwoAgents x;
    x.dir = fs::path(ORBIS_BINARY_DIR) / "tests_multiagent";
    fs::create_directories(x.dir.parent_path());
    x.a = x.dir / "agent_a.rawlog";
    x.b = x.dir / "agent_b.rawlog";
    const int lock = ::open((x.dir.string() + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    ::flock(lock, LOCK_EX);
    const std::string src = ORBIS_SOURCE_DIR;
    const std::string a_ini = "@include " + src + "/rawlogs/agent_a.ini\n[sim]\nduration_s = 20\n";
    const std::string b_ini = "@include " + src + "/rawlogs/agent_a.ini\n[sim]\nduration_s = 20\nstart_time_s = 1700000002\n"
                              "[sim_route]\nloop_start_fraction = 0.035\n[sim_camera]\nlabel = STEREO_B\n[sim_odometry]\nenabled = false\n";
    const std::string stamp = std::to_string(fs::file_size(test::orbis())) + " " +
                              std::to_string(fs::last_write_time(test::orbis()).time_since_epoch().count()) + "\n" + a_ini + b_ini;
    if (test::fileText((x.dir / "stamp").string()) != stamp) {
      fs::remove_all(x.dir);
      fs::create_directories(x.dir);
      std::ofstream(x.dir / "a.ini") << a_ini;
      std::ofstream(x.dir / "b.ini") << b_ini;
      bool ok = true;
      for (const auto& [ini, log] : {std::pair{x.dir / "a.ini", x.a}, std::pair{x.dir / "b.ini", x.b}}) {
        const auto r = test::run(test::orbis() + " simulate -q -c " + test::quote(ini.string()) + " -o " + test::quote(log.string()));
        EXPECT_EQ(r.rc, 0) << r.output;
        ok = ok && r.rc == 0;
      }
      if (ok) std::ofstream(x.dir / "stamp") << stamp;
    }
    ::close(lock);  // the logs are only read from here on
    return x;
  }();
  return t;
}

std::string runCommand(const std::string& a, const std::string& b, const fs::path& out, const std::string& extra = "") {
  return test::orbis() + " run -q -c " + std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_two_agents.ini -i " + test::quote(a) +
         " -i " + test::quote(b) + " -o " + test::quote(out.string()) + " " + extra;
}

}  // namespace

TEST(MultiAgent, TwoAgentsOnOneRouteAreMergedIntoOneFrame) {
  const auto& t = twoAgents();
  test::TempDir tmp("multiagent");
  const fs::path out = tmp.path / "two";
  const auto r = test::run(runCommand(t.a.string(), t.b.string(), out));
  ASSERT_EQ(r.rc, 0) << r.output;
  for (const char* agent : {"A", "B"})
    for (const char* f : {"trajectory_tum.txt", "keyframes_tum.txt", "frames.csv", "summary.json"})
      EXPECT_TRUE(fs::exists(out / "agents" / agent / f)) << agent << "/" << f;
  const auto s = nlohmann::json::parse(test::fileText((out / "summary.json").string()));
  EXPECT_EQ(s["status"], "ok");
  ASSERT_EQ(s["agents"].size(), 2u);
  EXPECT_EQ(s["agents"][1]["first_map_id"].get<int>(), 1000);
  const auto& m = s["multiagent"];
  ASSERT_GE(m["merges"].size(), 1u) << m.dump(2).substr(0, 4000);
  EXPECT_EQ(m["merges"][0]["moved_agent"], "B");  // B's map is the smaller when they meet
  EXPECT_EQ(m["group_of_map"]["1000"].get<int>(), 0);
  EXPECT_GT(m["orb_verifications"].get<int>(), 0);
  // Every keyframe was queried once when it was announced (culled ones are not in the CSV).
  EXPECT_GE(m["keyframes_queried"].get<size_t>(), test::lineCount((out / "keyframes_merged.csv").string()) - 1);
  EXPECT_EQ(m["candidates"].size(), test::lineCount((out / "intermap_loops.csv").string()) - 1);
  // Every loop that was used (the merge, loop edges) joins two views of one place.
  const auto gta = io::readTrajectory((t.dir / "agent_a_gt_camera.tum").string());
  const auto gtb = io::readTrajectory((t.dir / "agent_b_gt_camera.tum").string());
  auto truePosition = [&](const std::string& agent, double time) {
    const auto* p = io::nearestInTime(agent == "A" ? gta : gtb, time, 0.06);
    return p ? p->pose.translation() : Eigen::Vector3d(1e9, 1e9, 1e9);
  };
  for (const auto& c : m["candidates"]) {
    const std::string v = c["verdict"];
    if (v != "accepted (merge)" && v != "accepted (loop edge)") continue;
    const double d = (truePosition(c["query_agent"], c["query_time_s"]) - truePosition(c["match_agent"], c["match_time_s"])).norm();
    EXPECT_LT(d, 15.0) << c.dump();
  }
  // One alignment for both agents: B is where it belongs in A's frame.
  const auto esta = io::readTrajectory((out / "agents/A/trajectory_tum.txt").string());
  const auto estb = io::readTrajectory((out / "agents/B/trajectory_tum.txt").string());
  const auto joint = eval::computeJointApe({gta, gtb}, {esta, estb}, 0.01, "se3");
  EXPECT_GT(joint.matched, esta.size() + estb.size() - 10);
  EXPECT_LT(joint.translation_m.rmse, 0.5) << "joint APE of both agents in the merged frame";
  // B alone, aligned by itself, is no better than that by much: the merge placed it right.
  const auto alone = eval::computeApe(gtb, estb, eval::associate(gtb, estb, 0.01), "se3");
  EXPECT_LT(joint.translation_m.rmse, alone.translation_m.rmse + 0.3);
  // LiDAR links: the agents' scans registered by ICP where the merged frame puts them together,
  // each agreeing with the true relative pose of its two keyframes' cameras.
  const auto& groups = m["joint_optimisation"]["groups"];
  ASSERT_EQ(groups.size(), 1u) << m["joint_optimisation"].dump();
  const auto& links = groups[0]["lidar_links"];
  EXPECT_GT(links["between_agents"].get<size_t>(), 5u) << links.dump().substr(0, 2000);
  EXPECT_FALSE(links["merge_check"].value("suspect", true)) << links["merge_check"].dump();  // a true merge: its pairs register
  for (const auto& l : links["links"]) {
    const auto* a = io::nearestInTime(l["from_agent"] == "A" ? gta : gtb, l["from_keyframe_time_s"].get<double>(), 0.06);
    const auto* b = io::nearestInTime(l["to_agent"] == "A" ? gta : gtb, l["to_keyframe_time_s"].get<double>(), 0.06);
    ASSERT_TRUE(a && b) << l.dump();
    const auto& q = l["T_from_to"]["q_xyzw"];
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::Quaterniond(q[3].get<double>(), q[0].get<double>(), q[1].get<double>(), q[2].get<double>()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(l["T_from_to"]["t"][0].get<double>(), l["T_from_to"]["t"][1].get<double>(), l["T_from_to"]["t"][2].get<double>());
    EXPECT_LT(((a->pose.inverse() * b->pose).inverse() * T).translation().norm(), 0.3) << l.dump();
  }
  // The merged LiDAR maps: both agents' scans (2 Hz, 20 s each) in one cloud, grid and OctoMap.
  const auto& maps = s["maps"];
  EXPECT_EQ(maps["agents"].size(), 2u) << maps.dump(2).substr(0, 2000);
  EXPECT_GT(maps["lidar_scans"]["placed"].get<size_t>(), 60u);
  for (const char* f : {"cloud.ply", "grid.pgm", "grid.yaml", "grid.gridmap", "octomap.bt"}) EXPECT_TRUE(fs::exists(out / "map" / f)) << f;
  // The merged map file: one map of both agents' keyframes, duplicates fused, covisibility across.
  const auto& mm = s["merged_map"];
  ASSERT_TRUE(mm.value("written", false)) << mm.dump();
  EXPECT_GT(mm["fused"].get<size_t>(), 1000u);
  EXPECT_LT(mm["points"].get<size_t>(), mm["points_copied"].get<size_t>());
  EXPECT_GT(mm["covisibility_links_across_agents"].get<size_t>(), 10u);
  auto r2 = test::run(test::orbis() + " inspect " + test::quote((out / "merged.orbismap").string()));
  EXPECT_EQ(r2.rc, 0) << r2.output;
  // Agent B's log localised on it lands on B's own trajectory in the merged frame.
  r2 = test::run(test::orbis() + " localize -q -c " + std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_two_agents.ini -m " +
                 test::quote((out / "merged.orbismap").string()) + " -i " + test::quote(t.b.string()) + " -o " + test::quote((tmp.path / "loc").string()) +
                 " --set sensors.stereo=STEREO_B --set mapping.enabled=false");
  ASSERT_EQ(r2.rc, 0) << r2.output;
  const auto loc = nlohmann::json::parse(test::fileText((tmp.path / "loc/summary.json").string()));
  EXPECT_GT(loc["localization"]["rate"].get<double>(), 0.9) << loc["localization"].dump();
  const auto located = io::readTrajectory((tmp.path / "loc/trajectory_tum.txt").string());
  size_t compared = 0;
  for (const auto& p : located)
    if (const auto* q = io::nearestInTime(estb, p.time_s, 0.01)) {
      EXPECT_LT((p.pose.translation() - q->pose.translation()).norm(), 1.0) << "at " << p.time_s;
      ++compared;
    }
  EXPECT_GT(compared, located.size() * 9 / 10);
}

TEST(MultiAgent, ACorruptLogEndsItsAgentOnlyAndNamesIt) {
  const auto& t = twoAgents();
  test::TempDir tmp("multiagent_corrupt");
  // B's log cut at 60 % of its bytes (its images beside it under the cut log's name).
  const fs::path cut = tmp.path / "b_cut.rawlog";
  {
    std::ifstream in(t.b, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() * 6 / 10);
  }
  fs::create_directory_symlink(t.dir / "agent_b_Images", tmp.path / "b_cut_Images");
  const fs::path out = tmp.path / "two";
  const auto r = test::run(runCommand(t.a.string(), cut.string(), out));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("agent B (" + cut.string() + ")"), std::string::npos) << r.output;
  // A is complete, B has the frames before the cut, and the server's outputs are there.
  const auto s = nlohmann::json::parse(test::fileText((out / "summary.json").string()));
  EXPECT_EQ(s["status"], "input_error");
  EXPECT_EQ(s["agents"][0]["error"], "");
  EXPECT_NE(s["agents"][1]["error"], "");
  EXPECT_EQ(s["agents"][0]["frames"].get<size_t>(), test::lineCount((t.dir / "agent_a_gt_camera.tum").string()) - 1);
  EXPECT_GT(s["agents"][1]["frames"].get<size_t>(), 20u);
  EXPECT_TRUE(fs::exists(out / "agents/B/trajectory_tum.txt"));
  EXPECT_TRUE(fs::exists(out / "keyframes_merged.csv"));
}

TEST(MultiAgent, ExternalOdometryDrivesTheTrackerAsItsPoseSource) {
  // Agent A's drifting odometry (the simulator's <stem>_odometry.tum) as the pose source, local
  // BA off: the trajectory follows the odometry (its error against the truth is the odometry's,
  // not the visual tracker's few centimetres), with keyframes and map points as usual.
  const auto& t = twoAgents();
  test::TempDir tmp("multiagent_odometry");
  const fs::path odometry = t.dir / "agent_a_odometry.tum";
  ASSERT_TRUE(fs::exists(odometry));
  const std::string config = std::string(ORBIS_SOURCE_DIR) + "/share/orbis/config/sim_two_agents.ini";
  auto r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.a.string()) + " -o " + test::quote((tmp.path / "odo").string()) +
                     " --set tracking.pose_source=file --set tracking.pose_file=" + test::quote(odometry.string()) +
                     " --set local_mapping.local_bundle_adjustment=false");
  ASSERT_EQ(r.rc, 0) << r.output;
  r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.a.string()) + " -o " + test::quote((tmp.path / "vis").string()));
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto gt = io::readTrajectory((t.dir / "agent_a_gt_camera.tum").string());
  auto ate = [&](const io::Trajectory& est) { return eval::computeApe(gt, est, eval::associate(gt, est, 0.01), "se3").translation_m.rmse; };
  const auto est = io::readTrajectory((tmp.path / "odo/trajectory_tum.txt").string());
  EXPECT_EQ(est.size(), gt.size());
  const auto s = nlohmann::json::parse(test::fileText((tmp.path / "odo/summary.json").string()));
  EXPECT_GT(s["keyframes_in_map"].get<int>(), 20);
  EXPECT_GT(s["map_points"].get<int>(), 1000);
  // The odometry's own error, its body poses moved to the camera by the simulator's truth
  // offset: the run's error is of that size, far above the visual tracker's.
  const double visual = ate(io::readTrajectory((tmp.path / "vis/trajectory_tum.txt").string()));
  const double external = ate(est);
  EXPECT_GT(external, 3 * visual) << "visual " << visual << " m, external " << external << " m";
  EXPECT_LT(external, 5.0);
  // The same odometry read from the log itself (CObservationOdometry ODOMETRY_A, planar x, y,
  // yaw) instead of the file: the same trajectory up to the file's small height and tilt noise.
  r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.a.string()) + " -o " + test::quote((tmp.path / "log").string()) +
                " --set tracking.pose_source=odometry --set local_mapping.local_bundle_adjustment=false");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto from_log = io::readTrajectory((tmp.path / "log/trajectory_tum.txt").string());
  ASSERT_EQ(from_log.size(), est.size());
  double worst = 0;
  for (size_t i = 0; i < est.size(); ++i) worst = std::max(worst, (from_log[i].pose.translation() - est[i].pose.translation()).norm());
  EXPECT_LT(worst, 0.25);
  EXPECT_GT(ate(from_log), 3 * visual);
  // A log without odometry (B's) is refused before any work, and says so.
  r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.b.string()) + " -o " + test::quote((tmp.path / "z").string()) +
                " --set tracking.pose_source=odometry --set sensors.stereo=STEREO_B");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("no CObservationOdometry"), std::string::npos) << r.output;
  // An odometry time that goes backwards is refused before any work, naming the observation.
  {
    const fs::path bad = tmp.path / "a_backwards.rawlog";
    io::RawlogReader in(t.a.string());
    io::RawlogWriter out(bad.string());
    io::RawlogItem item;
    size_t odometry = 0;
    while (in.next(item))
      if (item.observation) {
        out.write(*item.observation);
        if (auto o = std::dynamic_pointer_cast<mrpt::obs::CObservationOdometry>(item.observation); o && ++odometry == 30) {
          auto back = mrpt::obs::CObservationOdometry::Create(*o);
          back->timestamp = o->timestamp - std::chrono::milliseconds(500);
          out.write(*back);
        }
      }
    out.close();
    r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(bad.string()) + " -o " + test::quote((tmp.path / "w").string()) +
                  " --set tracking.pose_source=odometry");
    EXPECT_NE(r.rc, 0);
    EXPECT_NE(r.output.find("is not after the previous one's"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("CObservationOdometry 'ODOMETRY_A'"), std::string::npos) << r.output;
  }
  // A label that is not the log's odometry is refused before any work.
  r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.a.string()) + " -o " + test::quote((tmp.path / "y").string()) +
                " --set tracking.pose_source=odometry --set sensors.odometry=GPS");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("odometry = GPS"), std::string::npos) << r.output;
  // Without the file: the key is named.
  r = test::run(test::orbis() + " run -q -c " + config + " -i " + test::quote(t.a.string()) + " -o " + test::quote((tmp.path / "x").string()) +
                " --set tracking.pose_source=file");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("pose_file"), std::string::npos) << r.output;
}

TEST(MultiAgent, ConfigErrorsNameTheKey) {
  const auto& t = twoAgents();
  test::TempDir tmp("multiagent_config");
  auto r = test::run(runCommand(t.a.string(), t.b.string(), tmp.path / "x", "--set multiagent.names=only_one"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("[multiagent] names"), std::string::npos) << r.output;
  r = test::run(runCommand(t.a.string(), t.b.string(), tmp.path / "y", "--set multiagent.detecter=bow"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("detector"), std::string::npos) << r.output;  // did you mean
  r = test::run(runCommand(t.a.string(), t.b.string(), tmp.path / "z", "--save-map " + (tmp.path / "m.orbismap").string()));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.output.find("--save-map"), std::string::npos) << r.output;
}
