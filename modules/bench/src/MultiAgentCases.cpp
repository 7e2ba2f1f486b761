// Multi-agent cases (issue 16, CALC-CSLAM): the simulator's two-agent pair (rawlogs/agent_a.ini,
// agent_b.ini: opposite directions round the same blocks of the default city, which repeats its
// appearance) run as one multi-agent job with the holistic prefilter and with bag of words; and
// three agents at once for time and memory per keyframe.
#include <algorithm>
#include <chrono>
#include <filesystem>

#include "CaseHelpers.h"
#include "orbis/core/Ini.h"
#include "orbis/eval/MapPoints.h"
#include "orbis/eval/Metrics.h"
#include "orbis/mapping/MapBuilder.h"
#include "orbis/io/Trajectory.h"
#include "orbis/multiagent/Server.h"
#include "orbis/sim/Simulator.h"

namespace fs = std::filesystem;

namespace orbis::bench {

namespace {

multiagent::MultiAgentParams multiAgentParams(const Options& o, const std::string& extra) {
  auto doc = core::IniDocument::loadFile(o.data_dir + "/config/sim_two_agents.ini");
  if (!extra.empty()) doc.merge(core::IniDocument::parse(extra, "bench"));
  if (!o.run_overrides.empty()) doc.merge(core::IniDocument::parse(o.run_overrides, "--set"));
  multiagent::MultiAgentParams p;
  p.loadAndValidate(doc);
  return p;
}

struct AgentTruth {
  std::string name;
  io::Trajectory gt;
};

/** How one multi-agent run did against the truth. */
struct Outcome {
  double joint_ate = -1;                 ///< both agents, one alignment (se3)
  std::vector<double> self_ate;          ///< each agent aligned by itself
  std::vector<double> merged_ate;        ///< each agent's error under the joint alignment
  double first_merge_s = -1;             ///< from the first agent's start
  size_t merges = 0, merges_undone = 0, out_of_reach = 0, used_loops = 0, false_used = 0, verifications = 0, queries = 0, early_exits = 0;
  double ms_per_keyframe = 0, mb_per_keyframe = 0, ms_matching = 0;
  size_t keyframes = 0;
  core::Sim3 joint_alignment;               ///< estimate -> world, all agents
  std::vector<core::Sim3> self_alignment;   ///< estimate -> world, each agent by itself
};

Outcome evaluateRun(const multiagent::MultiRunSummary& s, const fs::path& out, const std::vector<AgentTruth>& truth) {
  Outcome r;
  std::vector<io::Trajectory> gts, ests;
  for (size_t k = 0; k < truth.size(); ++k) {
    gts.push_back(truth[k].gt);
    ests.push_back(io::readTum((out / "agents" / truth[k].name / "trajectory_tum.txt").string()));
    const auto self = eval::computeApe(gts.back(), ests.back(), eval::associate(gts.back(), ests.back(), 0.01), "se3");
    r.self_ate.push_back(self.translation_m.rmse);
    r.self_alignment.push_back(self.alignment);
  }
  const auto joint = eval::computeJointApe(gts, ests, 0.01, "se3");
  r.joint_ate = joint.translation_m.rmse;
  r.joint_alignment = joint.alignment;
  for (size_t k = 0; k < truth.size(); ++k) {
    std::vector<double> e;
    for (size_t i = 0; i < joint.part.size(); ++i)
      if (joint.part[i] == k) e.push_back(joint.errors_m[i]);
    r.merged_ate.push_back(eval::computeStats(e).rmse);
  }
  const auto& m = s.json["multiagent"];
  const double t0 = truth.front().gt.empty() ? 0 : truth.front().gt.front().time_s;
  for (const auto& mg : m["merges"]) {
    if (mg.value("undone", false)) {
      ++r.merges_undone;
      continue;
    }
    if (r.merges == 0) r.first_merge_s = mg["time_s"].get<double>() - t0;
    ++r.merges;
  }
  auto truePosition = [&](const std::string& agent, double t) -> Eigen::Vector3d {
    for (const auto& a : truth)
      if (a.name == agent)
        if (const auto* p = io::nearestInTime(a.gt, t, 0.06)) return p->pose.translation();
    return Eigen::Vector3d::Constant(1e9);
  };
  for (const auto& c : m["candidates"]) {
    const std::string v = c["verdict"];
    if (v != "accepted (merge)" && v != "accepted (loop edge)" && v.rfind("accepted (waiting", 0) != 0) continue;
    ++r.used_loops;
    const double d = (truePosition(c["query_agent"], c["query_time_s"]) - truePosition(c["match_agent"], c["match_time_s"])).norm();
    if (d > 15.0) ++r.false_used;
  }
  r.verifications = m["orb_verifications"].get<size_t>();
  r.out_of_reach = m.value("out_of_reach", size_t{0});
  r.queries = m["keyframes_queried"].get<size_t>();
  r.early_exits = m["early_exits"].get<size_t>();
  r.ms_matching = m["ms"]["orb_matching_total"].get<double>() + m["ms"]["ransac_total"].get<double>();
  r.keyframes = s.keyframes;
  r.ms_per_keyframe = s.json["ms_per_keyframe"].get<double>();
  r.mb_per_keyframe = s.json["rss_mb_per_keyframe"].get<double>();
  return r;
}

std::vector<AgentTruth> simulateAgents(const Options& o, const fs::path& w, const std::vector<std::pair<std::string, std::string>>& agents,
                                       std::vector<std::string>& logs) {
  std::vector<AgentTruth> truth;
  for (const auto& [name, ini] : agents) {
    const fs::path log = w / (name + ".rawlog");
    sim::simulate(simConfig(o, ini.substr(0, ini.find('\n')), ini.find('\n') == std::string::npos ? "" : ini.substr(ini.find('\n') + 1)),
                  log.string());
    logs.push_back(log.string());
    truth.push_back({name, io::readTrajectory((w / (name + "_gt_camera.tum")).string())});
  }
  return truth;
}

/** A run's map/cloud.ply (its "maps" object says where the map frame is in the trajectories'
 * frame) against the simulated world, carried there by `alignment` (trajectory -> world). */
eval::SurfaceDistance cloudAgainstWorld(const fs::path& map_dir, const nlohmann::json& maps, const core::Sim3& alignment,
                                        const sim::World& world) {
  if (!maps.value("enabled", false) || !maps.contains("T_trajectory_map") || !fs::exists(map_dir / "cloud.ply")) return {};
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = maps["T_trajectory_map"][static_cast<size_t>(4 * r + c)].get<double>();
  const core::Sim3 T_world_map = alignment * core::Sim3(1.0, M.block<3, 3>(0, 0), M.block<3, 1>(0, 3));
  return eval::cloudToSurface(mapping::readPly((map_dir / "cloud.ply").string()).xyz, T_world_map, world);
}

/** The merged LiDAR map's metrics (the merged cloud under the joint alignment, each agent's own
 * cloud under its own). */
void lidarMetrics(std::vector<Metric>& m, const std::string& tag, const multiagent::MultiRunSummary& s, const fs::path& out, const Outcome& r,
                  const std::vector<AgentTruth>& truth, const sim::World& world) {
  const std::string p = tag + ": ";
  const auto merged = cloudAgainstWorld(out / "map", s.json["maps"], r.joint_alignment, world);
  const size_t agents = s.json["maps"].value("agents", nlohmann::json::array()).size();
  m.push_back({p + "agents in the merged LiDAR map", "", static_cast<double>(agents), 0, ""});
  m.push_back({p + "merged LiDAR cloud: points evaluated", "", static_cast<double>(merged.points), 0, ""});
  m.push_back({p + "merged LiDAR cloud: median point-to-surface distance (joint alignment)", "m", merged.median_m, 0.05, "<="});
  m.push_back({p + "merged LiDAR cloud: p90 point-to-surface distance", "m", merged.p90_m, 0, ""});
  m.push_back({p + "merged LiDAR cloud: points within 5 cm of a surface", "%", merged.within_0_05_percent, 0, ""});
  const auto& mm = s.json["merged_map"];
  if (mm.value("written", false)) {
    m.push_back({p + "merged map file: keyframes", "", mm["keyframes"].get<double>(), 0, ""});
    m.push_back({p + "merged map file: points of the agents' maps", "", mm["points_copied"].get<double>(), 0, ""});
    m.push_back({p + "merged map file: points after fusing duplicates across agents", "", mm["points"].get<double>(), 0, ""});
    m.push_back({p + "merged map file: covisibility links between agents", "", mm["covisibility_links_across_agents"].get<double>(), 0, ""});
    m.push_back({p + "merged map file: build and write", "ms", mm["ms"].get<double>(), 0, ""});
  }
  for (size_t k = 0; k < truth.size() && k < s.agents.size(); ++k) {
    const fs::path dir = out / "agents" / truth[k].name;
    const auto own = cloudAgainstWorld(dir / "map", s.agents[k].summary.json["maps"], r.self_alignment[k], world);
    m.push_back({p + "agent " + truth[k].name + "'s own LiDAR cloud: median point-to-surface distance (aligned by itself)", "m", own.median_m, 0,
                 ""});
  }
}


/** The LiDAR links of a run's merged pose graph: how many of each kind, and how many disagree
 * with the truth (the true relative pose of their two keyframes' cameras) by more than 0.3 m or
 * 1 deg. */
void lidarLinkMetrics(std::vector<Metric>& m, const std::string& tag, const multiagent::MultiRunSummary& s, const std::vector<AgentTruth>& truth) {
  const std::string p = tag + ": ";
  size_t between = 0, same = 0, sequential = 0, wrong = 0;
  double ms = 0, worst_m = 0;
  auto truthAt = [&](const std::string& agent, double t) -> const io::StampedPose* {
    for (const auto& a : truth)
      if (a.name == agent) return io::nearestInTime(a.gt, t, 0.06);
    return nullptr;
  };
  for (const auto& g : s.json["multiagent"]["joint_optimisation"].value("groups", nlohmann::json::array())) {
    if (!g.contains("lidar_links")) continue;
    const auto& l = g["lidar_links"];
    ms += l.value("ms", 0.0);
    for (const auto& k : l.value("links", nlohmann::json::array())) {
      const std::string kind = k["kind"];
      ++(kind == "sequential" ? sequential : kind == "revisit" ? same : between);
      const auto* a = truthAt(k["from_agent"], k["from_keyframe_time_s"]);
      const auto* b = truthAt(k["to_agent"], k["to_keyframe_time_s"]);
      if (!a || !b) continue;
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      const auto& q = k["T_from_to"]["q_xyzw"];
      T.linear() = Eigen::Quaterniond(q[3].get<double>(), q[0].get<double>(), q[1].get<double>(), q[2].get<double>()).toRotationMatrix();
      T.translation() = Eigen::Vector3d(k["T_from_to"]["t"][0].get<double>(), k["T_from_to"]["t"][1].get<double>(), k["T_from_to"]["t"][2].get<double>());
      const Eigen::Isometry3d d = (a->pose.inverse() * b->pose).inverse() * T;
      worst_m = std::max(worst_m, d.translation().norm());
      if (d.translation().norm() > 0.3 || Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI > 1.0) ++wrong;
    }
  }
  m.push_back({p + "LiDAR links between agents", "", static_cast<double>(between), 0, ""});
  m.push_back({p + "LiDAR links of an agent's revisits", "", static_cast<double>(same), 0, ""});
  m.push_back({p + "sequential LiDAR links (each agent's scans lidar_sequential_m apart)", "", static_cast<double>(sequential), 0, ""});
  m.push_back({p + "LiDAR links off the truth by > 0.3 m or 1 deg", "", static_cast<double>(wrong), 0, ""});
  m.push_back({p + "LiDAR links: largest error against the truth", "m", worst_m, 0, ""});
  m.push_back({p + "LiDAR links: ICP time, all rounds", "ms", ms, 0, ""});
  // The merge check: the share of the first round's pairs that registered.
  for (const auto& g : s.json["multiagent"]["joint_optimisation"].value("groups", nlohmann::json::array()))
    if (g.contains("lidar_links") && g["lidar_links"]["merge_check"].contains("share"))
      m.push_back({p + "LiDAR check of the merge: share of its pairs within merge_check_radius_m registered", "%",
                   100.0 * g["lidar_links"]["merge_check"]["share"].get<double>(), 0, ""});
}
}  // namespace

std::vector<Metric> multiAgentPairCase(const Options& o, const fs::path& w) {
  std::vector<std::string> logs;
  const auto truth = simulateAgents(o, w, {{"A", "agent_a.ini"}, {"B", "agent_b.ini"}}, logs);
  const auto rc = runConfig(o, "sim_two_agents.ini");
  // The external odometry alone (the baseline of the pose-source target).
  // The odometry gives the vehicle's (body) poses: it is measured against the body's truth.
  auto odometryAte = [&](const std::string& name) {
    const auto gt = io::readTrajectory((w / (name + "_gt_body.tum")).string());
    const auto odo = io::readTum((w / (name + "_odometry.tum")).string());
    return eval::computeApe(gt, odo, eval::associate(gt, odo, 0.01), "se3").translation_m.rmse;
  };
  const double odo_ate = odometryAte("A");
  const sim::World world = sim::buildWorld(simConfig(o, "agent_a.ini"));
  // The dense (LiDAR) maps are made in the holistic run and the odometry run with local BA only.
  const std::string no_maps = "[mapping]\nenabled = false\n";
  const auto holistic = multiagent::runAgents(rc, multiAgentParams(o, ""), logs, (w / "holistic").string());
  const Outcome h = evaluateRun(holistic, w / "holistic", truth);
  // The same without LiDAR links: the visual loops alone.
  const auto visual = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", no_maps), multiAgentParams(o, "[multiagent]\nlidar_links = false\n"), logs,
                                            (w / "visual").string());
  const Outcome v = evaluateRun(visual, w / "visual", truth);
  // With the LiDAR links of session 17 only (between agents and revisits): what the sequential
  // links (LiDAR odometry) add.
  const std::string no_sequential = "[multiagent]\nlidar_sequential_m = 0\n";
  const auto revisits = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", no_maps), multiAgentParams(o, no_sequential), logs,
                                              (w / "revisits").string());
  const Outcome rv = evaluateRun(revisits, w / "revisits", truth);
  const auto bow = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", no_maps), multiAgentParams(o, "[multiagent]\ndetector = bow\n"), logs,
                                         (w / "bow").string());
  const Outcome b = evaluateRun(bow, w / "bow", truth);
  // External odometry (2 % drift) as each agent's pose source instead of the tracker: with local
  // BA off (the poses are the odometry's, corrected by loops and the merge only) and on (the
  // keyframes refined visually, the frames between them from the odometry).
  const std::string pose_files = "[multiagent]\npose_files = " + (w / "A_odometry.tum").string() + ", " + (w / "B_odometry.tum").string() + "\n";
  const auto odometry = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", no_maps + "[local_mapping]\nlocal_bundle_adjustment = false\n"),
                                              multiAgentParams(o, pose_files), logs, (w / "odometry").string());
  const Outcome e = evaluateRun(odometry, w / "odometry", truth);
  const auto odometry_ns = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", no_maps + "[local_mapping]\nlocal_bundle_adjustment = false\n"),
                                                 multiAgentParams(o, pose_files + "lidar_sequential_m = 0\n"), logs, (w / "odometry_ns").string());
  const Outcome ens = evaluateRun(odometry_ns, w / "odometry_ns", truth);
  const auto odometry_ba = multiagent::runAgents(runConfig(o, "sim_two_agents.ini"), multiAgentParams(o, pose_files), logs, (w / "odometry_ba").string());
  const Outcome eb = evaluateRun(odometry_ba, w / "odometry_ba", truth);
  const double odo_b_ate = odometryAte("B");
  const double cut = b.verifications > 0 ? 100.0 * (1.0 - static_cast<double>(h.verifications) / b.verifications) : 0;
  std::vector<Metric> m;
  for (const auto& [tag, r] : {std::pair{"holistic", &h}, std::pair{"bow", &b}}) {
    const std::string p = std::string(tag) + ": ";
    m.push_back({p + "maps merged", "", static_cast<double>(r->merges), 0, ""});
    m.push_back({p + "merges undone by the LiDAR check", "", static_cast<double>(r->merges_undone), 0, ""});
    m.push_back({p + "first merge after agent A's start", "s", r->first_merge_s, 0, ""});
    m.push_back({p + "inter-map loops used (merge, loop edges, waiting)", "", static_cast<double>(r->used_loops), 0, ""});
    m.push_back({p + "false inter-map loops used (true distance > 15 m)", "", static_cast<double>(r->false_used), 0, "<="});
    // Without a merge (none made, or the one made undone) the agents are in frames of their own.
    if (r->merges > 0) m.push_back({p + "joint ATE, both agents under one alignment", "m", r->joint_ate, 0, ""});
    for (size_t k = 0; k < truth.size(); ++k) {
      if (r->merges > 0) m.push_back({p + "agent " + truth[k].name + " ATE under the joint alignment", "m", r->merged_ate[k], 0.10, "<="});
      m.push_back({p + "agent " + truth[k].name + " ATE aligned by itself", "m", r->self_ate[k], 0, ""});
    }
    m.push_back({p + "keyframes queried", "", static_cast<double>(r->queries), 0, ""});
    m.push_back({p + "early exits (no candidate passes min_cosine and min_z)", "", static_cast<double>(r->early_exits), 0, ""});
    m.push_back({p + "ORB verifications", "", static_cast<double>(r->verifications), 0, ""});
    m.push_back({p + "candidates out of reach in the merged frame (not matched)", "", static_cast<double>(r->out_of_reach), 0, ""});
    m.push_back({p + "ORB matching + RANSAC", "ms", r->ms_matching, 0, ""});
    m.push_back({p + "wall time per keyframe (both agents)", "ms", r->ms_per_keyframe, 0, ""});
  }
  lidarLinkMetrics(m, "holistic", holistic, truth);
  lidarLinkMetrics(m, "bow", bow, truth);
  m.push_back({"holistic, LiDAR links off: joint ATE, both agents under one alignment", "m", v.joint_ate, 0, ""});
  for (size_t k = 0; k < truth.size(); ++k)
    m.push_back({"holistic, LiDAR links off: agent " + truth[k].name + " ATE under the joint alignment", "m", v.merged_ate[k], 0, ""});
  m.push_back({"holistic, no sequential LiDAR links: joint ATE, both agents under one alignment", "m", rv.joint_ate, 0, ""});
  for (size_t k = 0; k < truth.size(); ++k)
    m.push_back({"holistic, no sequential LiDAR links: agent " + truth[k].name + " ATE under the joint alignment", "m", rv.merged_ate[k], 0, ""});
  lidarMetrics(m, "holistic", holistic, w / "holistic", h, truth, world);
  m.push_back({"ORB verifications cut by the holistic prefilter against bow", "%", cut, 80, ">="});
  m.push_back({"agent A's external odometry alone: ATE (se3, against the body's truth)", "m", odo_ate, 0, ""});
  m.push_back({"agent B's external odometry alone: ATE (se3, against the body's truth)", "m", odo_b_ate, 0, ""});
  for (const auto& [tag, r] : {std::pair{"odometry as pose source, local BA off", &e},
                               std::pair{"odometry as pose source, local BA off, no sequential LiDAR links", &ens},
                               std::pair{"odometry as pose source, local BA on", &eb}}) {
    const std::string p = std::string(tag) + ": ";
    m.push_back({p + "maps merged", "", static_cast<double>(r->merges), 0, ""});
    m.push_back({p + "merges undone by the LiDAR check", "", static_cast<double>(r->merges_undone), 0, ""});
    m.push_back({p + "false inter-map loops used", "", static_cast<double>(r->false_used), 0, "<="});
    m.push_back({p + "joint ATE, both agents", "m", r->joint_ate, 0, ""});
    for (size_t k = 0; k < truth.size(); ++k) {
      const double alone = k == 0 ? odo_ate : odo_b_ate;
      m.push_back({p + "agent " + truth[k].name + " ATE aligned by itself", "m", r->self_ate[k], 0, ""});
      m.push_back({p + "agent " + truth[k].name + " ATE reduction against the odometry alone", "%",
                   100.0 * (1.0 - r->self_ate[k] / std::max(1e-9, alone)), 90, ">="});
    }
  }
  lidarLinkMetrics(m, "odometry as pose source, local BA on", odometry_ba, truth);
  lidarMetrics(m, "odometry as pose source, local BA on", odometry_ba, w / "odometry_ba", eb, truth, world);
  return m;
}

std::vector<Metric> multiAgentWorldsCase(const Options& o, const fs::path& w) {
  // The pair in the simulator's other worlds (a market of stalls, an open field of little
  // contrast), and in the default city with agent B at dusk: merged or not, false loops, the
  // joint and per-agent ATE. Without dense maps (SLAM and the loop server only).
  std::vector<Metric> m;
  const auto rc = runConfig(o, "sim_two_agents.ini", "[mapping]\nenabled = false\n");
  const auto params = multiAgentParams(o, "");
  struct Variant {
    std::string tag, a_ini, b_ini;
  };
  const std::vector<Variant> variants{
      {"market", "agent_a.ini\n[sim_world]\ncity_style = market\n[sim_lidar]\nenabled = false\n",
       "agent_b.ini\n[sim_world]\ncity_style = market\n[sim_lidar]\nenabled = false\n"},
      {"open field", "agent_a.ini\n[sim_world]\ncity_style = open_field\n[sim_lidar]\nenabled = false\n",
       "agent_b.ini\n[sim_world]\ncity_style = open_field\n[sim_lidar]\nenabled = false\n"},
      // With the pair's LiDAR: the LiDAR check of a merge (doc/multiagent.md) judges the one made here.
      {"city, B at dusk", "agent_a.ini", "agent_b_dusk.ini"}};
  for (const auto& v : variants) {
    std::string dir = v.tag;
    std::replace(dir.begin(), dir.end(), ' ', '_');
    dir.erase(std::remove(dir.begin(), dir.end(), ','), dir.end());
    const fs::path wd = w / dir;
    fs::create_directories(wd);
    std::vector<std::string> logs;
    const auto truth = simulateAgents(o, wd, {{"A", v.a_ini}, {"B", v.b_ini}}, logs);
    const auto s = multiagent::runAgents(rc, params, logs, (wd / "run").string());
    const Outcome r = evaluateRun(s, wd / "run", truth);
    const std::string p = v.tag + ": ";
    size_t frames = 0, tracked = 0;
    for (const auto& a : s.agents) frames += a.summary.frames, tracked += a.summary.tracked;
    m.push_back({p + "frames tracked (both agents)", "%", frames ? 100.0 * static_cast<double>(tracked) / static_cast<double>(frames) : 0, 0, ""});
    m.push_back({p + "maps merged", "", static_cast<double>(r.merges), 0, ""});
    m.push_back({p + "merges undone by the LiDAR check", "", static_cast<double>(r.merges_undone), 0, ""});
    m.push_back({p + "first merge after agent A's start", "s", r.first_merge_s, 0, ""});
    m.push_back({p + "inter-map loops used", "", static_cast<double>(r.used_loops), 0, ""});
    m.push_back({p + "false inter-map loops used (true distance > 15 m)", "", static_cast<double>(r.false_used), 0, "<="});
    // Without a merge the agents are in frames of their own: no joint ATE to speak of.
    if (r.merges > 0) m.push_back({p + "joint ATE, both agents under one alignment", "m", r.joint_ate, 0, ""});
    for (size_t k = 0; k < truth.size(); ++k)
      m.push_back({p + "agent " + truth[k].name + " ATE aligned by itself", "m", r.self_ate[k], 0, ""});
    m.push_back({p + "early exits / keyframes queried", "%", r.queries ? 100.0 * static_cast<double>(r.early_exits) / static_cast<double>(r.queries) : 0, 0,
                 ""});
  }
  return m;
}

std::vector<Metric> multiAgentThreeCase(const Options& o, const fs::path& w) {
  std::vector<std::string> logs;
  const std::string shorter = "\n[sim]\nduration_s = 40\n";
  const auto truth = simulateAgents(o, w,
                                    {{"A", "agent_a.ini" + shorter},
                                     {"B", "agent_a.ini" + shorter + "start_time_s = 1700000004\n[sim_route]\nloop_start_fraction = 0.06\n"},
                                     {"C", "agent_b.ini" + shorter}},
                                    logs);
  // Without the dense maps: time and memory per keyframe of SLAM and the loop server alone.
  const auto s = multiagent::runAgents(runConfig(o, "sim_two_agents.ini", "[mapping]\nenabled = false\n"), multiAgentParams(o, "[multiagent]\nnames = A, B, C\nstereo_labels = STEREO, STEREO, STEREO_B\n"),
                                       logs, (w / "three").string());
  const Outcome r = evaluateRun(s, w / "three", truth);
  // The agents whose every map ended in agent A's group (the merged frame): the joint ATE of those.
  std::vector<AgentTruth> merged;
  for (size_t k = 0; k < truth.size(); ++k) {
    bool all = true;
    for (const auto& g : s.json["agents"][k]["maps"]) all = all && g["group"].get<int>() == 0;
    if (all) merged.push_back(truth[k]);
  }
  const double merged_ate = merged.size() > 1 ? evaluateRun(s, w / "three", merged).joint_ate : -1;
  std::vector<Metric> m{{"agents", "", 3, 0, ""},
                        {"agents in agent A's merged frame at the end", "", static_cast<double>(merged.size()), 0, ""},
                        {"joint ATE of those agents under one alignment", "m", merged_ate, 0, ""},
                        {"keyframes (all agents)", "", static_cast<double>(r.keyframes), 0, ""},
                        {"maps merged", "", static_cast<double>(r.merges), 0, ""},
                        {"false inter-map loops used (true distance > 15 m)", "", static_cast<double>(r.false_used), 0, "<="},
                        {"wall time per keyframe", "ms", r.ms_per_keyframe, 0, ""},
                        {"resident memory per keyframe", "MB", r.mb_per_keyframe, 0, ""},
                        {"ORB verifications", "", static_cast<double>(r.verifications), 0, ""}};
  return m;
}

}  // namespace orbis::bench
