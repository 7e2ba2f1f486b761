#include "orbis/bench/Bench.h"
#include "CaseHelpers.h"
#include "orbis/core/Paths.h"

#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/obs/CObservationImage.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <optional>

#include "orbis/backend/PoseGraph.h"
#include "orbis/core/Error.h"
#include "orbis/core/SplitMix.h"
#include "orbis/core/Strings.h"
#include "orbis/core/Ini.h"
#include "orbis/eval/MapPoints.h"
#include "orbis/eval/Metrics.h"
#include "orbis/eval/PaperMetrics.h"
#include "orbis/eval/Report.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Importers.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Trajectory.h"
#include "orbis/pipeline/Localization.h"
#include "orbis/pipeline/MapFile.h"
#include "orbis/pipeline/Run.h"
#include "orbis/pipeline/SlamSystem.h"
#include "orbis/sim/Simulator.h"

namespace fs = std::filesystem;

namespace orbis::bench {

std::string Metric::verdict() const {
  if (!hasTarget()) return "";
  if (not_applicable) return "n/a";
  return met() ? "yes" : "NO";
}

Metric reduction(const std::string& name, double before, double after, double target_percent) {
  Metric m{name, "%", before > 0 ? 100.0 * (before - after) / before : 0.0, target_percent, ">="};
  m.not_applicable = before <= 0;  // 0 -> 0 reduces nothing: neither met nor missed
  return m;
}

Spread spread(std::vector<double> v) {
  Spread s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.max = v.back();
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  return s;
}

Options defaultOptions() {
  Options o;
  o.data_dir = core::dataDir();
  // The extracts are not shipped: ORBIS_DATASETS_DIR, else the build tree's link to the folder
  // CMake was told (cases that need them skip loudly when it is absent).
  const char* env = std::getenv("ORBIS_DATASETS_DIR");
  o.datasets_dir = env && *env ? env : o.data_dir + "/datasets";
  o.vocabulary = o.data_dir + "/vocab/orbis_k10l4.voc";
  return o;
}

namespace {

std::vector<Metric> simulateCase(const std::string& ini_text, const fs::path& work, double target_s) {
  sim::SimConfig c;
  c.load(core::IniDocument::parse(ini_text, "bench"));
  const auto start = std::chrono::steady_clock::now();
  const auto r = sim::simulate(c, (work / "sim.rawlog").string());
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {{"wall time", "s", wall, target_s, "<="},
          {"camera frames", "", static_cast<double>(r.frames), 0, ""},
          {"frames per second", "1/s", r.frames / wall, 0, ""},
          {"ms per frame", "ms", 1000 * wall / std::max<size_t>(1, r.frames), 0, ""},
          {"route length", "m", r.route_length_m, 0, ""}};
}

}  // namespace

sim::SimConfig simConfig(const Options& o, const std::string& sim_ini, const std::string& extra) {
  auto doc = core::IniDocument::loadFile(o.data_dir + "/rawlogs/" + sim_ini);
  if (!extra.empty()) doc.merge(core::IniDocument::parse(extra, "bench"));
  sim::SimConfig c;
  c.load(doc);
  return c;
}

pipeline::RunConfig runConfig(const Options& o, const std::string& share_ini, const std::string& extra) {
  auto doc = core::IniDocument::loadFile(o.data_dir + "/config/" + share_ini);
  if (!extra.empty()) doc.merge(core::IniDocument::parse(extra, "bench"));
  if (!o.run_overrides.empty()) doc.merge(core::IniDocument::parse(o.run_overrides, "--set"));
  return pipeline::RunConfig::load(doc, o.vocabulary);
}

namespace {

/** The GPS-SLAM comparison on a simulated log: `sim_ini` (in rawlogs/) rendered as <stem>.rawlog,
 * run without and with GPS assistance; lost frames, erroneous frames (each map aligned on its own,
 * Sim3 for monocular runs), false map points against the simulated world, the geo-referenced
 * keyframes against the truth, and the tracking time. */
std::vector<Metric> gpsSlamCase(const Options& o, const fs::path& w, const std::string& sim_ini, const std::string& stem,
                                const std::string& without, const std::string& with, double error_m, double geo_target) {
  sim::SimConfig c = simConfig(o, sim_ini);
  const std::string rawlog = (w / (stem + ".rawlog")).string();
  sim::simulate(c, rawlog);
  const auto gt = io::readTrajectory((w / (stem + "_gt_camera.tum")).string());
  const sim::World world = sim::buildWorld(c);
  struct Out {
    double lost = 0, erroneous = 0, track_ms = 0, geo_rmse = -1, false_pct = 0;
  };
  auto runOne = [&](const std::string& ini, const std::string& name) {
    const fs::path dir = w / name;
    const auto s = pipeline::run(runConfig(o, ini), rawlog, dir.string());
    Out r;
    r.lost = s.json["gps_slam_metrics"]["lost_frames"].get<double>();
    r.track_ms = s.json["gps_slam_metrics"]["tracking_ms"]["median"].get<double>();
    const bool mono = s.json.value("mode", "stereo") == "monocular";
    r.erroneous = static_cast<double>(eval::erroneousFrames(gt, io::readTum((dir / "trajectory_tum.txt").string()),
                                                            eval::readFrameMaps((dir / "frames.csv").string()), mono ? "sim3" : "se3", error_m));
    r.false_pct = eval::falseMapPoints(eval::readMapPoints((dir / "map_points.csv").string()),
                                       io::readTum((dir / "keyframes_tum.txt").string()), gt, world)
                      .percent();
    r.geo_rmse = eval::geoKeyframeRmse((dir / "keyframes_geo.csv").string(), (w / (stem + "_origin.txt")).string(), gt);
    return r;
  };
  // Interleaved repeats A, B, A, B, ...: the sequential runs are deterministic, so accuracy comes
  // from the first pair; the timing ratio is the median of the pairs' ratios, with its spread.
  const Out a = runOne(without, "without_gps"), b = runOne(with, "with_gps");
  std::vector<double> ratios{b.track_ms / std::max(1e-9, a.track_ms)};
  for (int k = 1; k < o.repeats; ++k) {
    const Out ak = runOne(without, "without_gps_" + std::to_string(k)), bk = runOne(with, "with_gps_" + std::to_string(k));
    ratios.push_back(bk.track_ms / std::max(1e-9, ak.track_ms));
    fs::remove_all(w / ("without_gps_" + std::to_string(k)));
    fs::remove_all(w / ("with_gps_" + std::to_string(k)));
  }
  const Spread ratio = spread(ratios);
  const std::string err = "(> " + std::to_string(static_cast<int>(error_m)) + " m, per map)";
  Metric erroneous{"erroneous frames " + err + " with GPS", "", b.erroneous, a.erroneous, "<="};
  erroneous.not_applicable = a.erroneous == 0;  // nothing to reduce
  return {{"lost frames without GPS", "", a.lost, 0, ""},
          {"lost frames with GPS", "", b.lost, 0, ""},
          reduction("lost-frame reduction", a.lost, b.lost, 70.0),
          {"erroneous frames " + err + " without GPS", "", a.erroneous, 0, ""},
          erroneous,
          {"false map points without GPS", "%", a.false_pct, 0, ""},
          {"false map points with GPS", "%", b.false_pct, 0, ""},
          {"geo keyframe RMSE (horizontal) / GPS sigma", "", b.geo_rmse / c.gps.sigma_horizontal_m, geo_target, "<="},
          {"median tracking ms with / without GPS (median of " + std::to_string(ratio.n) + " interleaved pairs)", "",
           ratio.median, 1.10, "<="},
          {"tracking ms ratio, lowest of the pairs", "", ratio.min, 0, ""},
          {"tracking ms ratio, highest of the pairs", "", ratio.max, 0, ""}};
}


double estimatePathLength(const io::Trajectory& t) {
  double len = 0;
  for (size_t i = 1; i < t.size(); ++i) len += (t[i].pose.translation() - t[i - 1].pose.translation()).norm();
  return len;
}

/** Runs the tracker on `rawlog` and evaluates against `gt`; common metrics with targets. */
std::vector<Metric> trackAndEvaluate(const pipeline::RunConfig& rc, const std::string& rawlog, const std::string& gt,
                                     const fs::path& work, double ate_target, double drift_target, bool kitti_drift) {
  const auto s = pipeline::run(rc, rawlog, (work / "run").string());
  eval::EvalParams ep;
  ep.align = "se3";
  const auto gt_traj = io::readTrajectory(gt);
  const auto est = io::readTum((work / "run" / "trajectory_tum.txt").string());
  const auto report = eval::evaluate(gt_traj, est, ep);
  std::vector<Metric> m;
  m.push_back({"ATE RMSE (se3)", "m", report.ape.translation_m.rmse, ate_target, "<="});
  if (drift_target > 0) {
    const double drift = kitti_drift && report.kitti ? report.kitti->translation_percent : report.end_point_drift_percent;
    m.push_back({kitti_drift && report.kitti ? "drift (KITTI t_rel)" : "end-point drift", "%", drift, drift_target, "<="});
  }
  m.push_back({"drift from the start pose (no alignment)", "%", report.start_pose_drift_percent, 0, ""});
  m.push_back({"RPE 1 frame (trans)", "m", report.rpe_frames.translation_m.rmse, 0, ""});
  m.push_back({"path length (ground truth)", "m", report.path_length_m, 0, ""});
  m.push_back({"frames tracked", "", static_cast<double>(s.tracked), static_cast<double>(s.frames), ">="});
  m.push_back({"losses", "", static_cast<double>(s.losses), 0, "<="});
  m.push_back({"keyframes", "", static_cast<double>(s.json["keyframes_in_map"].get<size_t>()), 0, ""});
  m.push_back({"median ms per frame (all stages)", "ms", s.median_ms, 0, ""});
  m.push_back({"p95 ms per frame", "ms", s.p95_ms, 0, ""});
  m.push_back({"median ms tracking (no mapping)", "ms", s.json["ms_tracking_only"]["median"].get<double>(), 30.0, "<="});
  m.push_back({"median ms ORB left+right", "ms", s.json["ms_per_stage"]["extract"]["median"].get<double>(), 0, ""});
  m.push_back({"pipeline frames per second", "1/s", s.json["frames_per_second"].get<double>(), 12.0, ">="});
  m.push_back({"estimated path length", "m", estimatePathLength(est), 0, ""});
  return m;
}


/** Scale error of stretches: over every window of `window_m` ground-truth path (one starting
 * every 5 frames), |estimated displacement| / |true displacement| - 1, and the mean number of
 * close stereo matches in it (frames.csv close_matches). Returns the mean signed and absolute
 * error of the windows at or below the median close count (far-point-heavy) and above it. */
struct StretchScale {
  double far_mean = 0, far_abs = 0, near_mean = 0, near_abs = 0;
  double median_close = 0;
  size_t windows = 0;
};
StretchScale stretchScale(const io::Trajectory& gt, const io::Trajectory& est, const fs::path& frames_csv, double window_m) {
  const std::map<long long, double> close_at = eval::readFrameColumn(frames_csv.string(), "close_matches");  // by time in us
  std::map<long long, Eigen::Vector3d> truth;
  for (const auto& p : gt) truth[std::llround(p.time_s * 1e6)] = p.pose.translation();
  std::vector<Eigen::Vector3d> G, E;
  std::vector<double> C, s;
  for (const auto& p : est) {
    const long long key = std::llround(p.time_s * 1e6);
    const auto it = truth.find(key);
    if (it == truth.end()) continue;
    G.push_back(it->second);
    E.push_back(p.pose.translation());
    const auto close = close_at.find(key);
    C.push_back(close != close_at.end() ? close->second : 0.0);
    s.push_back(s.empty() ? 0.0 : s.back() + (G.back() - G[G.size() - 2]).norm());
  }
  std::vector<std::pair<double, double>> windows;  // (scale error, mean close)
  for (size_t k = 0; k < s.size(); k += 5) {
    const size_t j = static_cast<size_t>(std::lower_bound(s.begin(), s.end(), s[k] + window_m) - s.begin());
    if (j >= s.size()) break;
    double close = 0;
    for (size_t i = k; i < j; ++i) close += C[i];
    windows.emplace_back((E[j] - E[k]).norm() / (G[j] - G[k]).norm() - 1, close / static_cast<double>(j - k));
  }
  StretchScale r;
  r.windows = windows.size();
  if (windows.empty()) return r;
  std::vector<double> closes;
  for (const auto& w : windows) closes.push_back(w.second);
  std::nth_element(closes.begin(), closes.begin() + closes.size() / 2, closes.end());
  r.median_close = closes[closes.size() / 2];
  size_t nf = 0, nn = 0;
  for (const auto& [e, c] : windows)
    if (c <= r.median_close) r.far_mean += e, r.far_abs += std::abs(e), ++nf;
    else r.near_mean += e, r.near_abs += std::abs(e), ++nn;
  if (nf) r.far_mean /= nf, r.far_abs /= nf;
  if (nn) r.near_mean /= nn, r.near_abs /= nn;
  return r;
}

/** Item 1 of issue 13: the simulated highway (rawlogs/highway_stereo.ini, the whole 1.5 km road at
 * up to 25 m/s, far features), dense maps off; far stereo matches at the default weight against
 * ORB-SLAM2's full stereo weighting and against bearings ([tracking] far_disparity_weight 0.25, 1,
 * 0). */
std::vector<Metric> highwayCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "highway_stereo.ini");
  c.sim.duration_s = 0;
  sim::simulate(c, (w / "highway.rawlog").string());
  const auto gt = io::readTrajectory((w / "highway_gt_camera.tum").string());
  std::vector<Metric> m;
  const std::vector<std::pair<std::string, double>> variants{
      {"far matches weighted 0.25 (default)", 0.25}, {"far matches as stereo (ORB-SLAM2)", 1.0}, {"far matches as bearings", 0.0}};
  for (const auto& [label, weight] : variants) {
    const fs::path dir = w / ("weight_" + std::to_string(weight));
    char extra[96];
    std::snprintf(extra, sizeof(extra), "[mapping]\nenabled = false\n[tracking]\nfar_disparity_weight = %g\n", weight);
    const auto s = pipeline::run(runConfig(o, "sim_highway_stereo.ini", extra), (w / "highway.rawlog").string(), dir.string());
    const auto est = io::readTum((dir / "trajectory_tum.txt").string());
    eval::EvalParams ep;
    ep.align = "se3";
    const auto report = eval::evaluate(gt, est, ep);
    const StretchScale sc = stretchScale(gt, est, dir / "frames.csv", 100.0);
    const bool main = label == variants.front().first;
    m.push_back({label + ": drift from the start pose (no alignment)", "%", report.start_pose_drift_percent, main ? 1.0 : 0.0, main ? "<=" : ""});
    if (report.kitti) m.push_back({label + ": KITTI t_rel", "%", report.kitti->translation_percent, 0, ""});
    m.push_back({label + ": ATE RMSE (se3)", "m", report.ape.translation_m.rmse, 0, ""});
    m.push_back({label + ": scale error, far-point-heavy 100 m stretches (mean)", "%", 100 * sc.far_mean, 0, ""});
    m.push_back({label + ": |scale error|, far-point-heavy stretches", "%", 100 * sc.far_abs, 0, ""});
    m.push_back({label + ": |scale error|, other stretches", "%", 100 * sc.near_abs, 0, ""});
    m.push_back({label + ": frames tracked", "", static_cast<double>(s.tracked), static_cast<double>(s.frames), main ? ">=" : ""});
    m.push_back({label + ": keyframes", "", static_cast<double>(s.json["keyframes_in_map"].get<size_t>()), 0, ""});
    if (main) {
      m.push_back({"path length (ground truth)", "m", report.path_length_m, 0, ""});
      m.push_back({"median close stereo matches per frame in a stretch (far-heavy: at or below)", "", sc.median_close, 0, ""});
    }
  }
  return m;
}

/** Item 2 of issue 13: the simulated photo survey (rawlogs/uav_photo_survey.ini: nadir photos 40
 * m apart at 100 m, heading and tilt noise, no IMU), run with the real photo sets' settings. */
std::vector<Metric> surveyCase(const Options& o, const fs::path& w) {
  // One flight of the scenario (`sim_extra` on top of it) simulated as <stem>.rawlog and tracked
  // into w/<run>.
  auto fly = [&](const std::string& stem, const std::string& run, const std::string& sim_extra) {
    sim::SimConfig c = simConfig(o, "uav_photo_survey.ini", sim_extra);
    sim::simulate(c, (w / (stem + ".rawlog")).string());
    return pipeline::run(runConfig(o, "sim_uav_photo_survey.ini"), (w / (stem + ".rawlog")).string(), (w / run).string());
  };
  auto trackedPercent = [](const pipeline::RunSummary& r) {
    return r.frames > 0 ? 100.0 * static_cast<double>(r.tracked) / static_cast<double>(r.frames) : 0.0;
  };
  // Tracked is not right: the photos whose pose is within 5 m of the truth once each map is
  // aligned on its own (Sim3), and the geo-referenced keyframes against the true positions.
  auto rightPercent = [&](const std::string& stem, const std::string& run, const pipeline::RunSummary& r) {
    const auto truth = io::readTrajectory((w / (stem + "_gt_camera.tum")).string());
    const double wrong = static_cast<double>(eval::erroneousFrames(truth, io::readTum((w / run / "trajectory_tum.txt").string()),
                                                                   eval::readFrameMaps((w / run / "frames.csv").string()), "sim3", 5.0));
    return r.frames > 0 ? 100.0 * (static_cast<double>(r.tracked) - wrong) / static_cast<double>(r.frames) : 0.0;
  };
  auto geoRmse = [&](const std::string& stem, const std::string& run) {
    return eval::geoKeyframeRmse((w / run / "keyframes_geo.csv").string(), (w / (stem + "_origin.txt")).string(),
                                 io::readTrajectory((w / (stem + "_gt_camera.tum")).string()));
  };
  const auto s = fly("survey", "run", "");
  std::vector<Metric> m;
  m.push_back({"photos tracked", "%", trackedPercent(s), 95.0, ">="});
  m.push_back({"photos", "", static_cast<double>(s.frames), 0, ""});
  m.push_back({"maps", "", static_cast<double>(s.maps), 1.0, "<="});
  m.push_back({"losses", "", static_cast<double>(s.losses), 0, ""});
  m.push_back({"keyframes in the final map", "", static_cast<double>(s.json["keyframes_in_map"].get<size_t>()), 0, ""});
  m.push_back({"photos tracked within 5 m of the truth (each map Sim3-aligned)", "%", rightPercent("survey", "run", s), 0, ""});
  m.push_back({"geo-referenced keyframes, horizontal RMSE to the truth", "m", geoRmse("survey", "run"), 0, ""});
  // The same flight over the low-flight grass texture (sparse speckles on flat grey from 100 m).
  const auto sg = fly("grass", "grass", "[sim_world]\nfield_texture = grass\n");
  m.push_back({"photos tracked, grass texture", "%", trackedPercent(sg), 0, ""});
  m.push_back({"maps, grass texture", "", static_cast<double>(sg.maps), 0, ""});
  m.push_back({"photos tracked within 5 m of the truth, grass texture", "%", rightPercent("grass", "grass", sg), 0, ""});
  // The same scenario with other random seeds (other heading and tilt noise, other fields), never
  // tuned on: what a held-out survey of the same kind may give.
  for (const int seed : {21, 22, 23}) {
    const std::string stem = "seed" + std::to_string(seed);
    const auto r = fly(stem, stem, "[sim]\nseed = " + std::to_string(seed) + "\n");
    const std::string label = "seed " + std::to_string(seed) + ": ";
    m.push_back({label + "photos tracked", "%", trackedPercent(r), 0, ""});
    m.push_back({label + "maps", "", static_cast<double>(r.maps), 0, ""});
    m.push_back({label + "photos tracked within 5 m of the truth", "%", rightPercent(stem, stem, r), 0, ""});
    m.push_back({label + "geo-referenced keyframes, horizontal RMSE to the truth", "m", geoRmse(stem, stem), 0, ""});
  }
  return m;
}

std::pair<double, double> acceptedLoops(const nlohmann::json& summary, const io::Trajectory& gt);

/** Loop closing on a simulated two-lap car route (`blocks_x` x `blocks_y` city), GPS off: ATE with
 * the back-end against [backend] enabled = false, the loops it accepted, and how many of those
 * are false by the ground truth (query and match more than 5 m apart). */
std::vector<Metric> loopCase(const Options& o, const fs::path& w, int blocks_x, int blocks_y, const std::string& sim_extra,
                             double ate_target) {
  sim::SimConfig c = simConfig(o, "car_stereo_gps.ini", "[sim]\nduration_s = 0\n[sim_world]\ncity_blocks_x = " + std::to_string(blocks_x) +
                                                          "\ncity_blocks_y = " + std::to_string(blocks_y) + "\n" + sim_extra);
  const std::string rawlog = (w / "car.rawlog").string();
  sim::simulate(c, rawlog);
  const auto gt = io::readTrajectory((w / "car_gt_camera.tum").string());
  eval::EvalParams ep;
  ep.align = "se3";
  // The last pose's error with both trajectories expressed from their first pose, over the path.
  auto startPoseDrift = [&](const io::Trajectory& truth, const std::string& dir) {
    const auto est = io::readTum((w / dir / "trajectory_tum.txt").string());
    const auto m = eval::associate(truth, est, 0.01);
    if (m.size() < 2) return -1.0;
    const auto& [g0, e0] = m.front();
    const auto& [g1, e1] = m.back();
    const Eigen::Vector3d t_gt = (truth[g0].pose.inverse() * truth[g1].pose).translation();
    const Eigen::Vector3d t_est = (est[e0].pose.inverse() * est[e1].pose).translation();
    double path = 0;
    for (size_t k = 1; k < m.size(); ++k) path += (truth[m[k].first].pose.translation() - truth[m[k - 1].first].pose.translation()).norm();
    return path > 0 ? 100 * (t_est - t_gt).norm() / path : -1.0;
  };
  auto report = [&](const std::string& dir) { return eval::evaluate(gt, io::readTum((w / dir / "trajectory_tum.txt").string()), ep); };
  pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini", "[backend]\nenabled = false\n"), rawlog, (w / "off").string());
  const auto on = pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini"), rawlog, (w / "on").string());
  const auto r_off = report("off"), r_on = report("on");
  const double ate_off = r_off.ape.translation_m.rmse, ate_on = r_on.ape.translation_m.rmse;
  const auto& b = on.json["backend"];
  const auto [accepted, false_accepted] = acceptedLoops(on.json, gt);
  const double candidates = static_cast<double>(b["loops"].size());
  return {{"ATE RMSE, back-end off", "m", ate_off, 0, ""},
          {"ATE RMSE, back-end on", "m", ate_on, ate_target, ate_target > 0 ? "<=" : ""},
          {"ATE on / off", "%", 100 * ate_on / std::max(1e-9, ate_off), 30, "<="},
          {"end-point drift from the start pose (no alignment), back-end off", "%", startPoseDrift(gt, "off"), 0, ""},
          {"end-point drift from the start pose (no alignment), back-end on", "%", startPoseDrift(gt, "on"), 0, ""},
          {"loops accepted", "", accepted, 1, ">="},
          {"false loops accepted (relative pose > 2 m from the truth)", "", false_accepted, 0, "<="},
          {"candidates verified", "", candidates, 0, ""},
          {"loops rejected by the optimiser", "", b["loops_rejected_by_optimiser"].get<double>(), 0, ""},
          {"median ms loop detection per keyframe", "ms", b["ms_loop_detection"]["median"].get<double>(), 10, "<="},
          {"largest solve", "ms", b["ms_solve"]["max"].get<double>(), 0, ""},
          {"frames tracked", "", static_cast<double>(on.tracked), static_cast<double>(on.frames), ">="}};
}

/** A 5,000-keyframe graph as a long drive makes it: a chain with covisibility edges to the next
 * three keyframes, a GPS fix (sigma 3 m) on every keyframe, odometry with a yaw drift; solved
 * once from the drifted poses. */
std::vector<Metric> poseGraphCase() {
  using core::Sim3;
  const int n = 5000;
  std::vector<Sim3> truth, est;
  uint64_t state = 7;
  double heading = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int k = 0; k < n + 10; ++k) {
    heading += 0.02 * std::sin(k / 150.0);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitY()).toRotationMatrix();
    truth.emplace_back(1, R, p);
    p += R * Eigen::Vector3d(0, 0, 1.0);
  }
  backend::PoseGraph g;
  est.push_back(truth[0]);
  for (int k = 1; k < n; ++k) {
    Sim3 rel = truth[k - 1].inverse() * truth[k];
    rel.R = rel.R * Eigen::AngleAxisd(2e-4, Eigen::Vector3d::UnitY()).toRotationMatrix();
    est.push_back(est.back() * rel);
  }
  for (int k = 0; k < n; ++k) g.addVertex(k, est[static_cast<size_t>(k)], k == 0);
  for (int k = 0; k < n; ++k)
    for (int d = 1; d <= 3 && k + d < n; ++d) {
      backend::Edge e;
      e.from = k;
      e.to = k + d;
      e.T_from_to = est[static_cast<size_t>(k)].inverse() * est[static_cast<size_t>(k + d)];
      e.sigma_rot_rad = 0.002 * d;
      e.sigma_trans = 0.02 * d;
      e.kind = d == 1 ? backend::EdgeKind::Odometry : backend::EdgeKind::Covisibility;
      g.addEdge(e);
    }
  const Sim3 A(1, Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix(), Eigen::Vector3d(100, 50, 0));
  for (int k = 0; k < n; ++k) {
    backend::GpsPrior q;
    q.vertex = k;
    const double ex = 3 * (core::splitMixUniform(state) + core::splitMixUniform(state) + core::splitMixUniform(state) - 1.5);
    const double ny = 3 * (core::splitMixUniform(state) + core::splitMixUniform(state) + core::splitMixUniform(state) - 1.5);
    q.enu = A.apply(truth[static_cast<size_t>(k)].t) + Eigen::Vector3d(ex, ny, 0);
    q.sigma_m = Eigen::Vector3d(3, 3, 6);
    g.addGps(q);
  }
  g.setAlignment(A);
  backend::GraphOptions opt;
  opt.max_time_s = 30;  // measured here, not bounded
  const auto cold = g.optimise(opt);
  double before = 0, after = 0;
  for (int k = 0; k < n; ++k) {
    before += (est[static_cast<size_t>(k)].t - truth[static_cast<size_t>(k)].t).squaredNorm();
    after += (g.pose(k).t - truth[static_cast<size_t>(k)].t).squaredNorm();
  }
  // The solve a run makes every [backend] optimise_every_keyframes: ten new keyframes (odometry
  // from the last solved pose, their edges and fixes) on the graph solved before.
  for (int k = n; k < n + 10; ++k) {
    const Sim3 rel = truth[static_cast<size_t>(k - 1)].inverse() * truth[static_cast<size_t>(k)];
    g.addVertex(k, g.pose(k - 1) * rel);
    backend::Edge e;
    e.from = k - 1;
    e.to = k;
    e.T_from_to = rel;
    e.sigma_rot_rad = 0.002;
    e.sigma_trans = 0.02;
    g.addEdge(e);
    backend::GpsPrior q;
    q.vertex = k;
    q.enu = A.apply(truth[static_cast<size_t>(k)].t);
    q.sigma_m = Eigen::Vector3d(3, 3, 6);
    g.addGps(q);
  }
  const auto warm = g.optimise(opt);
  return {{"re-solve after 10 new keyframes (5010 keyframes, GPS on each)", "ms", warm.ms, 500, "<="},
          {"re-solve iterations", "", static_cast<double>(warm.iterations), 0, ""},
          {"cold solve from raw odometry (289 m off)", "ms", cold.ms, 0, ""},
          {"cold solve iterations", "", static_cast<double>(cold.iterations), 0, ""},
          {"position RMSE before", "m", std::sqrt(before / n), 0, ""},
          {"position RMSE after the cold solve", "m", std::sqrt(after / n), 0, ""}};
}

/** Accepted loops of a run's summary.json, and those that are false by the ground truth: the
 * query's position in the match's camera frame is more than 2 m from the true one. */
std::pair<double, double> acceptedLoops(const nlohmann::json& summary, const io::Trajectory& gt) {
  auto truthAt = [&](double t) {
    const auto it = std::lower_bound(gt.begin(), gt.end(), t, [](const auto& a, double v) { return a.time_s < v; });
    return (it == gt.end() ? gt.back() : *it).pose;
  };
  double accepted = 0, false_accepted = 0;
  for (const auto& l : summary["backend"]["loops"])
    if (l["accepted"].get<bool>()) {
      accepted += 1;
      const Eigen::Vector3d t_true = (truthAt(l["match_time_s"].get<double>()).inverse() * truthAt(l["query_time_s"].get<double>())).translation();
      const auto& q = l["query_in_match_m"];
      const Eigen::Vector3d t_est(q[0].get<double>(), q[1].get<double>(), q[2].get<double>());
      false_accepted += (t_est - t_true).norm() > 2.0;
    }
  return {accepted, false_accepted};
}

/** A city whose blocks are all built alike with one facade texture: every place has look-alikes
 * with the same geometry. Loops with GPS gating off (geometry and the drift gate alone) and on. */
std::vector<Metric> repeatedCityCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "car_stereo_gps.ini", "[sim]\nduration_s = 0\n[sim_world]\ncity_blocks_x = 2\ncity_blocks_y = 2\n"
                                     "city_facade_textures = 1\ncity_repeated_blocks = true\n");
  const std::string rawlog = (w / "car.rawlog").string();
  sim::simulate(c, rawlog);
  const auto gt = io::readTrajectory((w / "car_gt_camera.tum").string());
  const auto off = pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini"), rawlog, (w / "no_gps").string());
  const auto on = pipeline::run(runConfig(o, "sim_car_stereo.ini", "[loop_closing]\ngps_gate_m = 30\n"), rawlog, (w / "gps_gate").string());
  const auto [a_off, f_off] = acceptedLoops(off.json, gt);
  const auto [a_on, f_on] = acceptedLoops(on.json, gt);
  eval::EvalParams ep;
  ep.align = "se3";
  const double ate = eval::evaluate(gt, io::readTum((w / "no_gps" / "trajectory_tum.txt").string()), ep).ape.translation_m.rmse;
  return {{"false loops accepted, GPS gate off", "", f_off, 0, "<="},
          {"loops accepted, GPS gate off", "", a_off, 0, ""},
          {"candidates verified, GPS gate off", "", static_cast<double>(off.json["backend"]["loops"].size()), 0, ""},
          {"false loops accepted, GPS gate 30 m", "", f_on, 0, "<="},
          {"loops accepted, GPS gate 30 m", "", a_on, 0, ""},
          {"ATE RMSE, GPS off", "m", ate, 0, ""}};
}

/** GPS on with sigma 3 m and two 40 s outages on the 2x2 city: every frame's geo position against
 * the truth, no alignment, with the back-end and without. */
std::vector<Metric> gpsOutageCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "car_stereo_gps.ini", "[sim]\nduration_s = 0\n[sim_world]\ncity_blocks_x = 2\ncity_blocks_y = 2\n"
                                     "[sim_gps]\nsigma_horizontal_m = 3\noutages = 30+40, 100+40\n");
  const std::string rawlog = (w / "car.rawlog").string();
  sim::simulate(c, rawlog);
  const auto gt = io::readTrajectory((w / "car_gt_camera.tum").string());
  const double t0 = gt.front().time_s;
  auto measure = [&](const std::string& name, const std::string& extra) {
    const auto s = pipeline::run(runConfig(o, "sim_car_stereo.ini", extra), rawlog, (w / name).string());
    const auto e = eval::geoHorizontalErrors((w / name / "trajectory_geo.csv").string(), (w / "car_origin.txt").string(), gt);
    double sum = 0, max_out = 0;
    for (const auto& [t, d] : e) {
      sum += d * d;
      const double r = t - t0;
      if ((r >= 30 && r <= 70) || (r >= 100 && r <= 140)) max_out = std::max(max_out, d);
    }
    return std::array<double, 5>{e.empty() ? -1 : std::sqrt(sum / e.size()), max_out, static_cast<double>(e.size()),
                                 static_cast<double>(s.frames), static_cast<double>(s.tracked)};
  };
  const auto off = measure("backend_off", "[backend]\nenabled = false\n");
  const auto on = measure("backend_on", "");
  return {{"geo RMSE of every frame, back-end on", "m", on[0], 0.35, "<="},
          {"largest geo error inside the outages, back-end on", "m", on[1], 1.0, "<="},
          {"frames geo-referenced, back-end on (target: every tracked frame)", "", on[2], on[4], ">="},
          {"geo RMSE of every frame, back-end off", "m", off[0], 0, ""},
          {"largest geo error inside the outages, back-end off", "m", off[1], 0, ""},
          {"frames geo-referenced, back-end off", "", off[2], 0, ""},
          {"frames", "", on[3], 0, ""},
          {"frames tracked, back-end on", "", on[4], 0, ""}};
}

/** Keyframe tilt (roll and pitch) error against the truth, relative to the first keyframe (a map
 * without GPS has the first camera as its world; a one-row path leaves an alignment's roll free):
 * the true gravity direction of the first keyframe carried through each estimated relative
 * orientation, against that keyframe's true gravity direction. RMS and largest, degrees. */
std::pair<double, double> tiltErrorDeg(const io::Trajectory& est, const io::Trajectory& gt) {
  std::vector<std::pair<Eigen::Matrix3d, Eigen::Matrix3d>> R;  // camera-to-world, estimated and true
  for (const auto& k : est) {
    const auto it = std::lower_bound(gt.begin(), gt.end(), k.time_s, [](const auto& a, double v) { return a.time_s < v; });
    if (it == gt.end() || std::abs(it->time_s - k.time_s) > 1e-3) continue;
    R.emplace_back(k.pose.linear(), it->pose.linear());
  }
  if (R.size() < 2) return {-1, -1};
  const Eigen::Vector3d down_world(0, 0, -1);
  const Eigen::Vector3d down0 = R.front().second.transpose() * down_world;  // first camera, truth
  double sum = 0, max = 0;
  for (const auto& [Re, Rt] : R) {
    const Eigen::Vector3d de = Re.transpose() * (R.front().first * down0), dt = Rt.transpose() * down_world;
    const double a = std::acos(std::clamp(de.dot(dt), -1.0, 1.0)) * 180 / M_PI;
    sum += a * a;
    max = std::max(max, a);
  }
  return {std::sqrt(sum / R.size()), max};
}

/** The simulated orchard with its IMU: keyframe roll/pitch with gravity priors and without; and
 * the hard car's fast turns with and without the gyro in the motion model. */
std::vector<Metric> imuCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "orchard_stereo_imu.ini", "[sim]\nduration_s = 150\n");  // two rows and a headland turn
  sim::simulate(c, (w / "orchard.rawlog").string());
  const auto gt = io::readTrajectory((w / "orchard_gt_camera.tum").string());
  // The default configuration (gravity priors off) and the same with them on.
  pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini"), (w / "orchard.rawlog").string(), (w / "no_gravity").string());
  const auto grav = pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini", "[imu]\ngravity_priors = true\n"), (w / "orchard.rawlog").string(),
                                  (w / "gravity").string());
  const auto with = tiltErrorDeg(io::readTum((w / "gravity" / "keyframes_tum.txt").string()), gt);
  const auto without = tiltErrorDeg(io::readTum((w / "no_gravity" / "keyframes_tum.txt").string()), gt);
  sim::SimConfig h = simConfig(o, "car_hard.ini");
  sim::simulate(h, (w / "hard.rawlog").string());
  const auto g_on = pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini"), (w / "hard.rawlog").string(), (w / "gyro").string());
  const auto g_off = pipeline::run(runConfig(o, "sim_car_stereo_nogps.ini", "[imu]\ngyro_motion_model = false\n"),
                                   (w / "hard.rawlog").string(), (w / "no_gyro").string());
  Metric fewer{"lost frames with the gyro prior (hard car, fast turns)", "", static_cast<double>(g_on.lost_frames),
               static_cast<double>(g_off.lost_frames), "<="};
  fewer.not_applicable = g_off.lost_frames == 0;
  return {{"keyframe roll/pitch RMS error, default config (orchard, relative to the first keyframe)", "deg", without.first, 0.5, "<="},
          {"largest keyframe roll/pitch error, default config", "deg", without.second, 0, ""},
          {"keyframe roll/pitch RMS error with gravity priors ([imu] gravity_priors = true)", "deg", with.first, 0.5, "<="},
          {"largest keyframe roll/pitch error with gravity priors", "deg", with.second, 0, ""},
          {"keyframes with a gravity prior", "", grav.json["imu"]["keyframes_with_gravity_prior"].get<double>(), 0, ""},
          {"keyframes", "", grav.json["imu"]["keyframes"].get<double>(), 0, ""},
          fewer,
          {"lost frames without the gyro prior", "", static_cast<double>(g_off.lost_frames), 0, ""},
          {"losses with / without the gyro prior", "", static_cast<double>(g_on.losses), static_cast<double>(g_off.losses), "<="}};
}

/** Real-time mode (--threads 2): the tracking time per frame with the back-end on and off, on a
 * minute of the car sample with GPS, in interleaved pairs. The back-end solves its graph every 10
 * keyframes here (the default solves only after loops and at the end), so that the measured
 * overhead includes solves and their corrections running beside the tracker. */
std::vector<Metric> backendOverheadCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "car_stereo_gps.ini", "[sim]\nduration_s = 60\n");
  const std::string rawlog = (w / "car.rawlog").string();
  sim::simulate(c, rawlog);
  std::vector<double> ratios;
  double solves = 0;
  for (int k = 0; k < std::max(1, o.repeats); ++k) {
    const auto off = pipeline::run(runConfig(o, "sim_car_stereo.ini", "[backend]\nenabled = false\n"), rawlog, (w / "off").string(),
                                   nullptr, {}, 2);
    const auto on = pipeline::run(runConfig(o, "sim_car_stereo.ini", "[backend]\noptimise_every_keyframes = 10\n"), rawlog,
                                  (w / "on").string(), nullptr, {}, 2);
    ratios.push_back(on.json["ms_tracking_only"]["median"].get<double>() / std::max(1e-9, off.json["ms_tracking_only"]["median"].get<double>()));
    solves = on.json["backend"]["optimisations"].get<double>();
  }
  const Spread r = spread(ratios);
  return {{"median tracking ms, back-end on / off, --threads 2 (median of " + std::to_string(r.n) + " interleaved pairs)", "", r.median,
           1.10, "<="},
          {"ratio, lowest of the pairs", "", r.min, 0, ""},
          {"ratio, highest of the pairs", "", r.max, 0, ""},
          {"graph solves in the run", "", solves, 0, ""}};
}

/** The run's 2D occupancy grid against the simulator's obstacle footprints: both in the simulated
 * world through the run's own frames (grid.yaml in the map frame, summary.json's
 * T_trajectory_map, and the trajectory aligned to the truth by SE(3) Umeyama). Precision: Orbis's
 * occupied cells within `tol_m` of a footprint; recall: points of the footprints' outlines every
 * 5 cm that Orbis observed (a known cell within tol_m) with an occupied cell within tol_m. */
std::vector<Metric> mapAccuracyCase(const Options& o, const fs::path& w, const std::string& sim_ini, const std::string& sim_extra,
                                    const std::string& run_ini, const std::string& what, const std::string& run_extra = "") {
  sim::SimConfig c = simConfig(o, sim_ini, sim_extra);
  const std::string rawlog = (w / "sim.rawlog").string();
  sim::simulate(c, rawlog);
  const sim::World world = sim::buildWorld(c);
  const auto s = pipeline::run(runConfig(o, run_ini, run_extra), rawlog, (w / "run").string());
  const auto& mj = s.json["maps"];
  if (!mj.value("enabled", false) || !mj.contains("grid")) throw core::Error("map accuracy: the run wrote no grid");
  Eigen::Matrix4d T_traj_map;
  for (int k = 0; k < 16; ++k) T_traj_map(k / 4, k % 4) = mj["T_trajectory_map"][static_cast<size_t>(k)].get<double>();
  const auto gt = io::readTrajectory((w / "sim_gt_camera.tum").string());
  const auto est = io::readTum((w / "run" / "trajectory_tum.txt").string());
  const auto matches = eval::associate(gt, est, 0.01);
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& [gi, ei] : matches) {
    src.push_back(est[ei].pose.translation());
    dst.push_back(gt[gi].pose.translation());
  }
  if (src.size() < 10) throw core::Error("map accuracy: too few trajectory matches");
  const core::Sim3 A = core::umeyama(src, dst, false);
  Eigen::Isometry3d T_gt_traj = Eigen::Isometry3d::Identity();
  T_gt_traj.linear() = A.R;
  T_gt_traj.translation() = A.t;
  const Eigen::Isometry3d T_gt_map = T_gt_traj * Eigen::Isometry3d(T_traj_map);
  mrpt::maps::COccupancyGridMap2D g;
  if (!g.loadFromROSMapServerYAML((w / "run" / "map" / "grid.yaml").string())) throw core::Error("map accuracy: grid.yaml not read");
  const double tol = 0.2, res = g.getResolution();
  auto rectDist = [](const sim::Footprint& f, double x, double y) {
    const double dx = std::max({f.x0 - x, 0.0, x - f.x1}), dy = std::max({f.y0 - y, 0.0, y - f.y1});
    return std::hypot(dx, dy);
  };
  // Orbis occupied and known cells, in the truth's frame.
  std::vector<Eigen::Vector2d> occupied_gt;
  size_t precise = 0, within_half_m = 0;
  std::vector<double> far_off;  // distances of the cells beyond the tolerance
  std::vector<double> signed_off;  // signed distances to the nearest outline (outside > 0)
  for (unsigned cy = 0; cy < g.getSizeY(); ++cy)
    for (unsigned cx = 0; cx < g.getSizeX(); ++cx) {
      if (g.getCell(static_cast<int>(cx), static_cast<int>(cy)) > 0.35f) continue;
      const Eigen::Vector3d pm(g.idx2x(static_cast<int>(cx)), g.idx2y(static_cast<int>(cy)), 0);
      const Eigen::Vector3d pg = T_gt_map * pm;
      occupied_gt.emplace_back(pg.x(), pg.y());
      // Distance to the nearest obstacle (0 inside one), and the signed distance to the nearest
      // outline (negative: inside a building).
      double best = 1e9, signed_best = 1e9;
      for (const auto& f : world.footprints) {
        const double d = rectDist(f, pg.x(), pg.y());
        best = std::min(best, d);
        const double sd = d > 0 ? d : -std::min({pg.x() - f.x0, f.x1 - pg.x(), pg.y() - f.y0, f.y1 - pg.y()});
        if (std::abs(sd) < std::abs(signed_best)) signed_best = sd;
      }
      precise += best <= tol;
      within_half_m += best <= 0.5;
      if (best > tol) far_off.push_back(best);
      if (std::abs(signed_best) < 1.0) signed_off.push_back(signed_best);
    }
  std::sort(far_off.begin(), far_off.end());
  std::sort(signed_off.begin(), signed_off.end());
  auto quant = [&](double q) { return signed_off.empty() ? 0.0 : signed_off[static_cast<size_t>(q * (signed_off.size() - 1))]; };
  const Eigen::Isometry3d T_map_gt = T_gt_map.inverse();
  auto knownNear = [&](const Eigen::Vector2d& pg) {
    const Eigen::Vector3d pm = T_map_gt * Eigen::Vector3d(pg.x(), pg.y(), 0);
    const int r = static_cast<int>(std::ceil(tol / res));
    const int cx = g.x2idx(pm.x()), cy = g.y2idx(pm.y());
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        const int x = cx + dx, y = cy + dy;
        if (x < 0 || y < 0 || x >= static_cast<int>(g.getSizeX()) || y >= static_cast<int>(g.getSizeY())) continue;
        const float pf = g.getCell(x, y);
        if (std::abs(pf - 0.5f) > 0.15f) return true;
      }
    return false;
  };
  size_t observed = 0, recalled = 0;
  for (const auto& f : world.footprints) {
    std::vector<Eigen::Vector2d> outline;
    for (double x = f.x0; x <= f.x1; x += 0.05) outline.emplace_back(x, f.y0), outline.emplace_back(x, f.y1);
    for (double y = f.y0; y <= f.y1; y += 0.05) outline.emplace_back(f.x0, y), outline.emplace_back(f.x1, y);
    for (const auto& p : outline) {
      if (!knownNear(p)) continue;
      ++observed;
      for (const auto& q : occupied_gt)
        if ((q - p).norm() <= tol) {
          ++recalled;
          break;
        }
    }
  }
  const double precision = occupied_gt.empty() ? 0 : 100.0 * precise / occupied_gt.size();
  const double recall = observed ? 100.0 * recalled / observed : 0;
  // Trunks (footprints under 0.5 m across): the centroid of the occupied cells within 0.4 m of
  // each true centre, for the trunks with at least 3 such cells.
  double trunk_sq = 0;
  size_t trunks = 0, trunks_seen = 0;
  for (const auto& f : world.footprints) {
    if (f.x1 - f.x0 > 0.5 || f.y1 - f.y0 > 0.5) continue;
    ++trunks;
    const Eigen::Vector2d centre(0.5 * (f.x0 + f.x1), 0.5 * (f.y0 + f.y1));
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int n = 0;
    for (const auto& q : occupied_gt)
      if ((q - centre).norm() <= 0.4) sum += q, ++n;
    if (n < 3) continue;
    ++trunks_seen;
    trunk_sq += (sum / n - centre).squaredNorm();
  }
  std::vector<Metric> trunk_metrics;
  if (trunks > 0) {
    trunk_metrics.push_back({"trunk centres from the grid, RMSE", "m", trunks_seen ? std::sqrt(trunk_sq / trunks_seen) : -1, 0.10, "<="});
    trunk_metrics.push_back({"trunks found / true trunks", "", static_cast<double>(trunks_seen) / trunks, 0, ""});
  }
  std::vector<Metric> out{{what + ": Orbis occupied cells within 0.2 m of a true obstacle", "%", precision, 90, ">="},
          {what + ": observed true obstacle outline within 0.2 m of an Orbis occupied cell", "%", recall, 90, ">="},
          {"occupied cells within 0.5 m of a true obstacle", "%", occupied_gt.empty() ? 0 : 100.0 * within_half_m / occupied_gt.size(), 0, ""},
          {"median distance of the occupied cells beyond 0.2 m", "m", far_off.empty() ? 0 : far_off[far_off.size() / 2], 0, ""},
          {"signed distance of occupied cells to the outline (outside > 0), 10th percentile", "m", quant(0.1), 0, ""},
          {"... median", "m", quant(0.5), 0, ""},
          {"... 90th percentile", "m", quant(0.9), 0, ""},
          {"occupied cells", "", static_cast<double>(occupied_gt.size()), 0, ""},
          {"observed outline points (5 cm)", "", static_cast<double>(observed), 0, ""},
          {"free cells", "", mj["grid"]["free_cells"].get<double>(), 0, ""},
          {"map keyframes", "", mj["keyframes"].get<double>(), 0, ""},
          {"mapping ms per keyframe, median", "ms", mj["ms_per_keyframe"]["median"].get<double>(), 0, ""},
          {"mapping ms per keyframe, p95", "ms", mj["ms_per_keyframe"]["p95"].get<double>(), 0, ""},
          {"assembling and writing the maps", "ms", mj["ms_assemble_and_write"].get<double>(), 0, ""},
          {"ATE of the run (SE3)", "m", eval::computeApe(gt, est, matches, "se3").translation_m.rmse, 0, ""}};
  out.insert(out.end(), trunk_metrics.begin(), trunk_metrics.end());
  return out;
}

/** Top-1 place recognition: each query's best database match is correct within `radius_m`.
 * Returns precision at no threshold (= recall) and precision/recall at the median best score. */
std::vector<Metric> placeRecognition(const std::string& name, const std::vector<features::BowVector>& db,
                                     const std::vector<Eigen::Vector3d>& db_pos, const std::vector<features::BowVector>& queries,
                                     const std::vector<Eigen::Vector3d>& q_pos, double radius_m,
                                     const std::function<bool(size_t, size_t)>& allowed) {
  std::vector<std::pair<double, bool>> best;
  for (size_t q = 0; q < queries.size(); ++q) {
    double s_best = -1;
    size_t i_best = 0;
    for (size_t i = 0; i < db.size(); ++i) {
      if (!allowed(q, i)) continue;
      const double sc = features::Vocabulary::score(queries[q], db[i]);
      if (sc > s_best) s_best = sc, i_best = i;
    }
    if (s_best >= 0) best.emplace_back(s_best, (db_pos[i_best] - q_pos[q]).norm() < radius_m);
  }
  size_t correct = 0;
  for (const auto& b : best) correct += b.second ? 1 : 0;
  std::vector<double> scores;
  for (const auto& b : best) scores.push_back(b.first);
  std::sort(scores.begin(), scores.end());
  const double th = scores.empty() ? 0 : scores[scores.size() / 2];
  size_t accepted = 0, accepted_correct = 0;
  for (const auto& b : best)
    if (b.first >= th) ++accepted, accepted_correct += b.second ? 1 : 0;
  return {{name + ": queries", "", static_cast<double>(best.size()), 0, ""},
          {name + ": top-1 precision (= recall)", "%", best.empty() ? 0 : 100.0 * correct / best.size(), 0, ""},
          {name + ": precision at median score", "%", accepted ? 100.0 * accepted_correct / accepted : 0, 0, ""},
          {name + ": recall at median score", "%", best.empty() ? 0 : 100.0 * accepted_correct / best.size(), 0, ""}};
}

}  // namespace

/** Localisation on a saved map (issue 12): a first orchard pass is mapped and saved; a second
 * pass 0.5 m beside it, at up to 1 m/s, under another sun, ambient light and exposure cycle, is
 * localised on the saved map. Per-frame pose error against the truth (the map's SLAM frame taken
 * to the truth by the first pass's trajectory), the success rate per segment (segments from the
 * true trajectory, with the localize rule), the save/load round trip and the first pass
 * localised on its own map against its keyframe poses. */
std::vector<Metric> localisationCase(const Options& o, const fs::path& w) {
  auto simulateTo = [&](const std::string& extra, const std::string& name) {
    sim::simulate(simConfig(o, "orchard_stereo_imu.ini", extra), (w / (name + ".rawlog")).string());
  };
  simulateTo("[sim]\nduration_s = 150\n", "first");
  simulateTo("[sim]\nduration_s = 140\n[sim_route]\nrow_offset_m = 0.5\nmax_speed_m_s = 1.0\nmax_turn_speed_m_s = 0.7\n"
             "[sim_photometry]\nsun_azimuth_deg = 240\nsun_elevation_deg = 25\nambient = 0.3\nexposure_variation = 0.3\n"
             "exposure_period_s = 23\nnoise_sigma_dn = 3\n",
             "second");
  // The dense maps are not needed to localise (they would double the mapping run's time here).
  const auto rc = runConfig(o, "sim_orchard_stereo.ini", "[mapping]\nenabled = false\n");
  const std::string map_path = (w / "first.orbismap").string();
  pipeline::RunOptions save;
  save.save_map = map_path;
  const auto first = pipeline::run(rc, (w / "first.rawlog").string(), (w / "first").string(), nullptr, {}, 0, {}, save);
  const pipeline::MapFile file = pipeline::MapFile::read(map_path);
  pipeline::RunOptions loc;
  loc.localize_on = &file;
  const auto second = pipeline::run(rc, (w / "second.rawlog").string(), (w / "second").string(), nullptr, {}, 0, {}, loc);
  const auto own = pipeline::run(rc, (w / "first.rawlog").string(), (w / "own").string(), nullptr, {}, 0, {}, loc);
  std::vector<Metric> m;
  // Round trip: the loaded maps saved again give the same bytes.
  {
    map::Atlas atlas(file.firstMapId());
    file.loadInto(atlas);
    pipeline::MapFileSource src;
    src.atlas = &atlas;
    src.current_map = file.currentMap();
    src.camera = file.camera();
    features::Vocabulary voc = features::Vocabulary::load(rc.vocabulary_path);
    src.vocabulary = &voc;
    src.vocabulary_path = rc.vocabulary_path;
    src.enu_origin = file.enuOrigin();
    src.alignments = file.alignments();
    src.rawlog = file.meta().value("rawlog", std::string());
    const std::string again = (w / "again.orbismap").string();
    pipeline::saveMapFile(again, src);
    auto bytes = [](const std::string& p) {
      std::ifstream in(p, std::ios::binary);
      return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    };
    m.push_back({"save/load round trip: the loaded map saved again is byte-identical", "", bytes(again) == bytes(map_path) ? 1.0 : 0.0, 1, ">="});
    size_t kfs = 0, pts = 0;
    for (int id : atlas.mapIds()) {
      auto r = atlas.read(id);
      for (const auto& [k, kf] : r->keyframes()) kfs += kf.bad ? 0 : 1;
      pts += r->goodPoints();
    }
    m.push_back({"map file: keyframes (all maps)", "", static_cast<double>(kfs), 0, ""});
    m.push_back({"map file: map points (all maps)", "", static_cast<double>(pts), 0, ""});
    m.push_back({"map file size", "MB", static_cast<double>(file.fileBytes()) / 1e6, 0, ""});
  }
  m.push_back({"first pass: maps", "", static_cast<double>(first.maps), 0, ""});
  // The first pass localised on its own map: its keyframe poses again.
  {
    const auto kfs = io::readTum((w / "first" / "keyframes_tum.txt").string());
    const auto est = io::readTum((w / "own" / "trajectory_tum.txt").string());
    const auto matches = eval::associate(kfs, est, 1e-4);
    std::vector<double> d;
    for (const auto& [ki, ei] : matches) d.push_back((kfs[ki].pose.translation() - est[ei].pose.translation()).norm());
    std::sort(d.begin(), d.end());
    m.push_back({"own log on its map: keyframes localised / keyframes", "", kfs.empty() ? 0.0 : static_cast<double>(d.size()) / kfs.size(), 1, ">="});
    m.push_back({"own log on its map: keyframe position difference, median", "mm", d.empty() ? 0.0 : 1000 * d[d.size() / 2], 0, ""});
    m.push_back({"own log on its map: keyframe position difference, max", "mm", d.empty() ? 1e9 : 1000 * d.back(), 10, "<="});
  }
  // The second pass against its truth, in the map's frame: the map's SLAM world taken to the
  // truth by the first pass's poses (rotations averaged, then translations). Positions alone
  // would leave the tilt of a nearly planar orchard path to noise (3.9 deg here), which the
  // rotation errors would then show.
  const auto gt_first = io::readTrajectory((w / "first_gt_camera.tum").string());
  const auto est_first = io::readTum((w / "first" / "trajectory_tum.txt").string());
  const auto first_matches = eval::associate(gt_first, est_first, 0.01);
  if (first_matches.size() < 10) throw core::Error("localisation: the first pass tracked too few frames");
  Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
  for (const auto& [gi, ei] : first_matches) R_sum += gt_first[gi].pose.linear() * est_first[ei].pose.linear().transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R_sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = -1;
    R = svd.matrixU() * D * svd.matrixV().transpose();
  }
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  for (const auto& [gi, ei] : first_matches) t_sum += gt_first[gi].pose.translation() - R * est_first[ei].pose.translation();
  Eigen::Isometry3d T_gt_slam = Eigen::Isometry3d::Identity();
  T_gt_slam.linear() = R;
  T_gt_slam.translation() = t_sum / static_cast<double>(first_matches.size());
  const auto gt = io::readTrajectory((w / "second_gt_camera.tum").string());
  const auto est = io::readTum((w / "second" / "trajectory_tum.txt").string());
  std::vector<double> times;
  std::vector<std::optional<Eigen::Isometry3d>> gt_poses;
  for (const auto& g : gt) times.push_back(g.time_s), gt_poses.push_back(g.pose);
  pipeline::LocalizationParams lp = rc.localization;
  const auto segments = pipeline::classifySegments(times, gt_poses, lp);
  std::vector<bool> localised(gt.size(), false), correct(gt.size(), false);
  std::vector<double> err_m, err_deg;
  for (const auto& [gi, ei] : eval::associate(gt, est, 0.01)) {
    const Eigen::Isometry3d T = T_gt_slam * est[ei].pose;
    const double e = (T.translation() - gt[gi].pose.translation()).norm();
    localised[gi] = true;
    correct[gi] = e < 0.5;
    err_m.push_back(e);
    err_deg.push_back(Eigen::AngleAxisd(gt[gi].pose.linear().transpose() * T.linear()).angle() * 180 / M_PI);
  }
  const auto rates = pipeline::segmentRates(segments, correct);
  const auto raw = pipeline::segmentRates(segments, localised);
  auto pct = [](const nlohmann::json& j) { return j["rate"].is_null() ? 0.0 : 100 * j["rate"].get<double>(); };
  m.push_back({"second pass: straight rows, localised within 0.5 m", "%", pct(rates["straight"]), 95, ">="});
  m.push_back({"second pass: straight-row frames", "", static_cast<double>(rates["straight"]["frames"].get<size_t>()), 0, ""});
  m.push_back({"second pass: turns, localised within 0.5 m", "%", pct(rates["turn"]), 0, ""});
  m.push_back({"second pass: turn frames", "", static_cast<double>(rates["turn"]["frames"].get<size_t>()), 0, ""});
  m.push_back({"second pass: start, localised within 0.5 m", "%", pct(rates["start"]), 0, ""});
  m.push_back({"second pass: all frames localised (tracker's word)", "%",
               100.0 * static_cast<double>(std::count(localised.begin(), localised.end(), true)) / std::max<size_t>(1, gt.size()), 0, ""});
  m.push_back({"second pass: straight rows, localised (tracker's word)", "%", pct(raw["straight"]), 0, ""});
  m.push_back({"second pass: position error, median", "m", eval::computeStats(err_m).median, 0, ""});
  m.push_back({"second pass: position error, RMSE", "m", eval::computeStats(err_m).rmse, 0, ""});
  m.push_back({"second pass: position error, max", "m", eval::computeStats(err_m).max, 0, ""});
  m.push_back({"second pass: rotation error, median", "deg", eval::computeStats(err_deg).median, 0, ""});
  const auto& lj = second.json["localization"];
  m.push_back({"second pass: first localised after", "s", lj["first_localised_after_s"].is_null() ? -1.0 : lj["first_localised_after_s"].get<double>(), 0, ""});
  m.push_back({"second pass: relocalisations", "", static_cast<double>(lj["relocalisations"].get<size_t>()), 0, ""});
  m.push_back({"second pass: median ms tracking per frame", "ms", second.json["ms_tracking_only"]["median"].get<double>(), 0, ""});
  m.push_back({"first pass (mapping): median ms tracking per frame", "ms", first.json["ms_tracking_only"]["median"].get<double>(), 0, ""});
  return m;
}

/** Resident memory of this process in MB (/proc/self/statm). */
double residentMb() {
  std::ifstream in("/proc/self/statm");
  double pages = 0, resident = 0;
  in >> pages >> resident;
  return resident * static_cast<double>(::sysconf(_SC_PAGESIZE)) / 1e6;
}

/** Memory on a 3,000-frame log (issue 12): the simulated orchard at 15 Hz for 200 s with IMU,
 * dense maps on, resident memory sampled every 100 frames with the keyframe count. Fitted as
 * RSS = a + b keyframes + c frames: b is the map's share, c what grows per frame regardless. */
std::vector<Metric> memoryCase(const Options& o, const fs::path& w) {
  sim::SimConfig c = simConfig(o, "orchard_stereo_imu.ini", "[sim]\nduration_s = 200\n");
  const std::string rawlog = (w / "orchard.rawlog").string();
  sim::simulate(c, rawlog);
  pipeline::SlamSystem* system = nullptr;
  struct Sample {
    double frames, keyframes, rss_mb;
  };
  std::vector<Sample> samples;
  const double rss0 = residentMb();
  const auto s = pipeline::run(
      runConfig(o, "sim_orchard_stereo.ini"), rawlog, (w / "run").string(), nullptr,
      [&](size_t done, size_t) {
        if (done % 100 != 0 || !system) return;
        size_t kfs = 0;
        for (const auto& [id, kf] : system->tracker().map().keyframes()) kfs += kf.bad ? 0 : 1;
        samples.push_back({static_cast<double>(done), static_cast<double>(kfs), residentMb()});
      },
      0, [&](pipeline::SlamSystem& sys) { system = &sys; });
  std::vector<Metric> m;
  m.push_back({"frames", "", static_cast<double>(s.frames), 3000, ">="});
  m.push_back({"keyframes in the map", "", static_cast<double>(s.json["keyframes_in_map"].get<size_t>()), 0, ""});
  m.push_back({"resident memory before the run", "MB", rss0, 0, ""});
  if (samples.size() >= 4) {
    Eigen::MatrixXd A(samples.size(), 3);
    Eigen::VectorXd y(samples.size());
    for (size_t i = 0; i < samples.size(); ++i) {
      A(static_cast<Eigen::Index>(i), 0) = 1;
      A(static_cast<Eigen::Index>(i), 1) = samples[i].keyframes;
      A(static_cast<Eigen::Index>(i), 2) = samples[i].frames;
      y(static_cast<Eigen::Index>(i)) = samples[i].rss_mb;
    }
    const Eigen::Vector3d x = A.colPivHouseholderQr().solve(y);
    const Sample& half = samples[samples.size() / 2 - 1];
    const Sample& last = samples.back();
    m.push_back({"resident memory at frame " + std::to_string(static_cast<int>(half.frames)), "MB", half.rss_mb, 0, ""});
    m.push_back({"resident memory at frame " + std::to_string(static_cast<int>(last.frames)), "MB", last.rss_mb, 0, ""});
    m.push_back({"growth per keyframe between those frames", "MB", (last.rss_mb - half.rss_mb) / std::max(1.0, last.keyframes - half.keyframes), 0, ""});
    m.push_back({"fit: MB per keyframe (the map)", "MB", x[1], 0, ""});
    // Issue 12: memory grows with the map, not per frame (5 MB per 1000 frames is noise: the
    // allocator's pages).
    m.push_back({"fit: MB per 1000 frames beyond the keyframes", "MB", 1000 * x[2], 5, "<="});
  }
  if (s.json["maps"].contains("ms_per_keyframe")) {
    m.push_back({"mapping ms per keyframe, median", "ms", s.json["maps"]["ms_per_keyframe"]["median"].get<double>(), 0, ""});
    m.push_back({"mapping ms per keyframe, p95", "ms", s.json["maps"]["ms_per_keyframe"]["p95"].get<double>(), 0, ""});
  }
  return m;
}

/** Orbis's ORB extractor against OpenCV's cv::ORB on the same KITTI images (issue 13): same
 * feature count, scale factor and levels, one thread each, interleaved per image (A, B, A, B) so
 * that machine load hits both alike; the ratio of medians per repeat, with its spread. */
std::vector<Metric> orbVersusOpenCvCase(const Options& o, const fs::path&) {
  const auto dir = fs::path(o.datasets_dir) / "kitti_odometry_snippet" / "image_l";
  if (!fs::exists(dir)) throw core::InputError(dir.string() + " not found (../shared/datasets)");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".png") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<cv::Mat> images;
  for (const auto& f : files) images.push_back(cv::imread(f.string(), cv::IMREAD_GRAYSCALE));
  if (images.empty()) throw core::InputError(dir.string() + ": no PNG images");
  const auto rc = runConfig(o, "kitti_stereo.ini");
  features::OrbExtractor orbis(rc.orb);
  auto cv_orb = cv::ORB::create(rc.orb.features, static_cast<float>(rc.orb.scale_factor), rc.orb.levels, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31,
                                rc.orb.fast_threshold);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  std::vector<double> ratios, ours_all, theirs_all;
  size_t ours_n = 0, theirs_n = 0;
  for (int rep = 0; rep < std::max(1, o.repeats); ++rep) {
    std::vector<double> ours, theirs;
    for (const auto& img : images) {
      auto t0 = std::chrono::steady_clock::now();
      const auto f = orbis.extract(img);
      ours.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      std::vector<cv::KeyPoint> kps;
      cv::Mat desc;
      t0 = std::chrono::steady_clock::now();
      cv_orb->detectAndCompute(img, cv::noArray(), kps, desc);
      theirs.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      if (rep == 0) ours_n += f.keypoints.size(), theirs_n += kps.size();
    }
    ratios.push_back(spread(ours).median / spread(theirs).median);
    ours_all.insert(ours_all.end(), ours.begin(), ours.end());
    theirs_all.insert(theirs_all.end(), theirs.begin(), theirs.end());
  }
  cv::setNumThreads(threads);
  const Spread r = spread(ratios);
  std::vector<Metric> m;
  m.push_back({"images", "", static_cast<double>(images.size()), 0, ""});
  m.push_back({"Orbis ORB per image, median", "ms", spread(ours_all).median, 0, ""});
  m.push_back({"OpenCV ORB per image, median", "ms", spread(theirs_all).median, 0, ""});
  m.push_back({"time ratio Orbis / OpenCV (median of repeats)", "", r.median, 1.3, "<="});
  m.push_back({"... min over repeats", "", r.min, 0, ""});
  m.push_back({"... max over repeats", "", r.max, 0, ""});
  m.push_back({"keypoints per image, Orbis", "", static_cast<double>(ours_n) / images.size(), 0, ""});
  m.push_back({"keypoints per image, OpenCV", "", static_cast<double>(theirs_n) / images.size(), 0, ""});
  return m;
}

/** The rotation from each KITTI left image to the next of the images alone: OpenCV's ORB (4000,
 * once per image), ratio-test matches, a five-point essential matrix (RANSAC, 0.5 px) and its
 * rotation, independent of Orbis's tracker: element i maps frame i's camera to frame i + 1's. */
std::vector<Eigen::Matrix3d> imageRotations(const fs::path& dir, size_t frames, const nlohmann::json& camera) {
  auto orb = cv::ORB::create(4000);
  std::vector<std::vector<cv::KeyPoint>> kps(frames);
  std::vector<cv::Mat> desc(frames);
  for (size_t i = 0; i < frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.png", i);
    const cv::Mat img = cv::imread((dir / "image_l" / name).string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) throw core::InputError((dir / "image_l" / name).string() + ": missing or unreadable");
    orb->detectAndCompute(img, cv::noArray(), kps[i], desc[i]);
  }
  const cv::Mat K = (cv::Mat_<double>(3, 3) << camera["fx"].get<double>(), 0, camera["cx"].get<double>(), 0, camera["fy"].get<double>(),
                     camera["cy"].get<double>(), 0, 0, 1);
  std::vector<Eigen::Matrix3d> out;
  for (size_t i = 0; i + 1 < frames; ++i) {
    std::vector<std::vector<cv::DMatch>> knn;
    cv::BFMatcher(cv::NORM_HAMMING).knnMatch(desc[i], desc[i + 1], knn, 2);
    std::vector<cv::Point2f> pa, pb;
    for (const auto& m : knn)
      if (m.size() == 2 && m[0].distance < 0.75 * m[1].distance) pa.push_back(kps[i][m[0].queryIdx].pt), pb.push_back(kps[i + 1][m[0].trainIdx].pt);
    cv::setRNGSeed(1);
    cv::Mat mask, R, t;
    const cv::Mat E = cv::findEssentialMat(pa, pb, K, cv::RANSAC, 0.9999, 0.5, mask);
    cv::recoverPose(E, pa, pb, K, R, t, mask);
    Eigen::Matrix3d R_e;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R_e(r, c) = R.at<double>(r, c);
    out.push_back(R_e);
  }
  return out;
}

/** Issue 13's KITTI targets: accuracy (ATE, drift from the start pose) and speed in the sequential
 * mode (--threads 0: tracking median, p95 per frame), then the same log with --threads 1 (the
 * default, same results) and --threads 2 (real-time), with the dense maps on and off. */
std::vector<Metric> kittiSnippetCase(const Options& o, const fs::path& w) {
  const std::string rawlog = (w / "kitti.rawlog").string();
  auto m = trackAndEvaluate(runConfig(o, "kitti_stereo.ini"), rawlog, (w / "gt.tum").string(), w, 0.05, 0, false);
  for (auto& x : m) {
    if (x.name == "drift from the start pose (no alignment)") x.target = 0.5, x.comparison = "<=";
    if (x.name == "median ms tracking (no mapping)") x.target = 25.0;
    if (x.name == "p95 ms per frame") x.target = 80.0, x.comparison = "<=";
    if (x.name == "pipeline frames per second") x.name = "frames per second, --threads 0", x.target = 0, x.comparison = "";
  }
  // The drift from the start pose hangs on the ground truth's first pose. Over frames 0-10 the
  // truth turns differently from the images (essential matrices of the images alone, below):
  // the same drift measured from frame 10's pose, and the rotation check per ten frames.
  {
    const auto gt = io::readTrajectory((w / "gt.tum").string());
    const auto est = io::readTum((w / "run" / "trajectory_tum.txt").string());
    if (gt.size() > 11 && est.size() > 11) {
      eval::EvalParams ep;
      const auto from10 = eval::evaluate(io::Trajectory(gt.begin() + 10, gt.end()), io::Trajectory(est.begin() + 10, est.end()), ep);
      m.push_back({"drift from frame 10's pose (no alignment)", "%", from10.start_pose_drift_percent, 0, ""});
    }
    // Chained frame to frame (hundreds of matches each; a pair ten frames apart has too few),
    // with the camera the run used.
    const auto summary = nlohmann::json::parse(std::ifstream(w / "run" / "summary.json"));
    const auto R_images = imageRotations(fs::path(o.datasets_dir) / "kitti_odometry_snippet", gt.size(), summary.at("camera"));
    for (size_t a = 0; a + 10 < gt.size(); a += 10) {
      Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
      for (size_t i = a; i < a + 10; ++i) R = R_images[i] * R;
      const Eigen::Matrix3d R_truth = gt[a + 10].pose.linear().transpose() * gt[a].pose.linear();
      m.push_back({"rotation over frames " + std::to_string(a) + "-" + std::to_string(a + 10) +
                       ": ground truth against the images' essential matrix (OpenCV, not Orbis)",
                   "deg", Eigen::AngleAxisd(R.transpose() * R_truth).angle() * 180 / M_PI, 0, ""});
    }
  }
  auto fps = [&](int threads, const std::string& extra, const std::string& name) {
    const auto s = pipeline::run(runConfig(o, "kitti_stereo.ini", extra), rawlog, (w / name).string(), nullptr, {}, threads);
    return s.json["frames_per_second"].get<double>();
  };
  m.push_back({"frames per second, --threads 1 (default)", "1/s", fps(1, "", "threads1"), 0, ""});
  m.push_back({"frames per second, --threads 2", "1/s", fps(2, "", "threads2"), 25.0, ">="});
  m.push_back({"frames per second, --threads 2, dense maps off", "1/s", fps(2, "[mapping]\nenabled = false\n", "threads2_nomaps"), 0, ""});
  return m;
}

/** frames.csv's columns `names` (numbers), one vector each. */
std::map<std::string, std::vector<double>> frameColumns(const fs::path& csv, const std::vector<std::string>& names) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header = core::split(line, ",", false);
  std::map<std::string, std::vector<double>> out;
  std::map<size_t, std::string> wanted;
  for (const auto& n : names) {
    const auto it = std::find(header.begin(), header.end(), n);
    if (it == header.end()) throw core::Error(csv.string() + ": no column " + n);
    wanted[static_cast<size_t>(it - header.begin())] = n;
  }
  while (std::getline(in, line)) {
    const auto f = core::split(line, ",", false);
    for (const auto& [i, n] : wanted)
      if (i < f.size()) out[n].push_back(core::parseDouble(f[i]).value_or(0));
  }
  return out;
}

/** The soak: `frames` frames of a 2x2-block ring (small images), mapped whole (the map keeps
 * growing a little on each lap) and localised on the first lap's map (where it cannot grow):
 * resident memory and time per frame early and late in each run. */
std::vector<Metric> soakCase(const Options& o, const fs::path& w, int frames) {
  const double duration = frames / 10.0;
  sim::simulate(simConfig(o, "car_stereo_gps.ini",
                          "[sim]\nduration_s = " + core::formatDouble(duration) +
                              "\npng_compression = 1\n[sim_route]\nlaps = 1000\n[sim_world]\ncity_blocks_x = 2\ncity_blocks_y = 2\n"
                              "[sim_camera]\nwidth_px = 320\nheight_px = 240\nfx_px = 250\nfy_px = 250\n"),
                (w / "soak.rawlog").string());
  const auto rc = runConfig(o, "sim_car_stereo.ini", "[mapping]\nenabled = false\n");
  pipeline::RunOptions save;
  save.save_map = (w / "lap.orbismap").string();
  auto lap = rc;
  lap.run.max_frames = 850;  // the first lap (760 frames) and its loop
  pipeline::run(lap, (w / "soak.rawlog").string(), (w / "lap").string(), nullptr, {}, 0, {}, save);
  const auto whole = pipeline::run(rc, (w / "soak.rawlog").string(), (w / "whole").string());
  const pipeline::MapFile file = pipeline::MapFile::read(save.save_map);
  pipeline::RunOptions loc;
  loc.localize_on = &file;
  const auto local = pipeline::run(rc, (w / "soak.rawlog").string(), (w / "loc").string(), nullptr, {}, 0, {}, loc);
  std::vector<Metric> m;
  const size_t n = static_cast<size_t>(frames);
  auto window = [&](const std::vector<double>& v, size_t a, size_t b) { return std::vector<double>(v.begin() + a, v.begin() + std::min(b, v.size())); };
  for (const auto& [name, dir] : {std::pair{std::string("SLAM"), std::string("whole")}, std::pair{std::string("localisation"), std::string("loc")}}) {
    const auto c = frameColumns(w / dir / "frames.csv", {"ms_total", "rss_mb", "keyframe"});
    const auto& ms = c.at("ms_total");
    const auto& rss = c.at("rss_mb");
    if (ms.size() < n) throw core::Error(name + ": " + std::to_string(ms.size()) + " frames of " + std::to_string(n));
    const double early_ms = spread(window(ms, n / 10, n / 5)).median, late_ms = spread(window(ms, n - n / 10, n)).median;
    const auto early_rss = spread(window(rss, n / 10, n / 5)), late_rss = spread(window(rss, n - n / 10, n));
    m.push_back({name + ": ms per frame (median), frames " + std::to_string(n / 10) + "-" + std::to_string(n / 5), "ms", early_ms, 0, ""});
    m.push_back({name + ": ms per frame (median), last " + std::to_string(n / 10) + " frames", "ms", late_ms, 0, ""});
    m.push_back({name + ": late / early time per frame", "", late_ms / std::max(1e-9, early_ms), 1.25, "<="});
    m.push_back({name + ": resident memory, frames " + std::to_string(n / 10) + "-" + std::to_string(n / 5) + " (max)", "MB", early_rss.max, 0, ""});
    m.push_back({name + ": resident memory, last " + std::to_string(n / 10) + " frames (max)", "MB", late_rss.max, 0, ""});
    double kfs = 0;
    for (size_t i = n - n / 10; i < n; ++i) kfs += c.at("keyframe")[i];
    m.push_back({name + ": keyframes inserted in the last " + std::to_string(n / 10) + " frames", "", kfs, 0, ""});
    if (name == "localisation")  // the map cannot grow: memory must not either
      m.push_back({name + ": memory growth, last frames against early", "MB", late_rss.max - early_rss.max, 8.0, "<="});
  }
  m.push_back({"SLAM: tracked frames", "", static_cast<double>(whole.tracked), 0.99 * static_cast<double>(n), ">="});
  m.push_back({"localisation: frames", "", static_cast<double>(local.frames), 0, ""});
  return m;
}

std::vector<Case> cases(const Options& o) {
  return {
      {"kitti-snippet", "KITTI 06 frames 0-50 (imported on the fly): stereo tracking vs ground truth",
       [o](const fs::path& w) {
         const auto src = fs::path(o.datasets_dir) / "kitti_odometry_snippet";
         if (!fs::exists(src)) throw core::InputError(src.string() + " not found (../shared/datasets)");
         io::importKitti(src.string(), (w / "kitti.rawlog").string(), (w / "gt.tum").string(), io::ImportParams{});
         return kittiSnippetCase(o, w);
       }},
      {"orb-vs-opencv", "ORB extraction: Orbis's extractor against OpenCV's cv::ORB on the KITTI snippet's left images, one thread each",
       [o](const fs::path& w) { return orbVersusOpenCvCase(o, w); }},
      {"euroc-micro", "EuRoC V1_01 first 95 frames (imported on the fly), stereo only; the MAV moves 1.7 cm",
       [o](const fs::path& w) {
         const auto src = fs::path(o.datasets_dir) / "euroc_V1_01_micro";
         if (!fs::exists(src)) throw core::InputError(src.string() + " not found (../shared/datasets)");
         io::importEuroc(src.string(), (w / "euroc.rawlog").string(), (w / "gt.tum").string(), "camera", io::ImportParams{});
         auto m = trackAndEvaluate(runConfig(o, "euroc_stereo.ini"), (w / "euroc.rawlog").string(), (w / "gt.tum").string(), w,
                                   0.001, 0, false);
         // No spurious motion: the estimate's path stays within a few centimetres.
         for (auto& x : m)
           if (x.name == "estimated path length") x.target = 0.05, x.comparison = "<=";
         return m;
       }},
      {"soak", "10,000 frames (17 min of driving round a 2x2-block ring, 320x240): SLAM on all and localisation on the first lap's map; memory and time per frame early and late",
       [o](const fs::path& w) { return soakCase(o, w, 10000); }},
      {"loop-city-2x2", "simulated 2x2-block city, two laps (1.2 km), GPS off: loop closing vs [backend] enabled = false",
       [o](const fs::path& w) { return loopCase(o, w, 2, 2, "", 0.15); }},
      {"loop-city-4x3", "simulated 4x3-block city, two laps, GPS off: loop closing vs [backend] enabled = false",
       [o](const fs::path& w) { return loopCase(o, w, 4, 3, "", 0); }},
      {"false-loops-repeated-city", "simulated 2x2 city whose blocks are identical (one facade texture): false loops, GPS gate off and on",
       [o](const fs::path& w) { return repeatedCityCase(o, w); }},
      {"gps-outages-2x2", "2x2 city, GPS sigma 3 m with two 40 s outages: every frame's geo error, back-end on and off",
       [o](const fs::path& w) { return gpsOutageCase(o, w); }},
      {"imu-orchard", "orchard with IMU: keyframe roll/pitch by default and with gravity priors; hard car fast turns with the gyro prior",
       [o](const fs::path& w) { return imuCase(o, w); }},
      {"backend-overhead", "car sample, 60 s with GPS, --threads 2: tracking time with the back-end on vs off",
       [o](const fs::path& w) { return backendOverheadCase(o, w); }},
      {"maps-street", "simulated city street, 60 s with GPS: the occupancy grid against the true obstacles",
       [o](const fs::path& w) { return mapAccuracyCase(o, w, "car_stereo_gps.ini", "[sim]\nduration_s = 60\n", "sim_car_stereo.ini", "street"); }},
      {"maps-orchard", "simulated orchard, 90 s with IMU: the occupancy grid against the true trunks and canopies",
       [o](const fs::path& w) {
         // Obstacles for a ground robot in an orchard: the trunks below the canopy (the simulator's
         // true grid holds trunks and hedges, not canopies, which start at 1 m), mapped out to the
         // neighbouring rows (5 m apart) rather than 15 m (doc/mapping.md).
         return mapAccuracyCase(o, w, "orchard_stereo_imu.ini", "[sim]\nduration_s = 90\n", "sim_orchard_stereo.ini", "orchard");
       }},
      {"localize-orchard",
       "orchard: a 150 s pass mapped and saved; a second pass 0.5 m beside it at up to 1 m/s under another light and "
       "exposure, localised on the saved map; round trip and the first pass on its own map",
       [o](const fs::path& w) { return localisationCase(o, w); }},
      {"memory-3000", "orchard, 3,000 frames (200 s at 15 Hz) with IMU and dense maps: resident memory against keyframes and frames",
       [o](const fs::path& w) { return memoryCase(o, w); }},
      {"pose-graph-5000", "synthetic 5,000-keyframe pose graph with GPS priors: one solve",
       [](const fs::path&) { return poseGraphCase(); }},
      {"highway", "simulated 1.5 km highway at up to 25 m/s, far features, no GPS, dense maps off: drift and the scale error of "
                  "far-point-heavy stretches, far stereo matches at weight 0.25, 1 and 0 (about 45 min)",
       [o](const fs::path& w) { return highwayCase(o, w); }},
      {"survey-sim", "simulated UAV photo survey: nadir photos 40 m apart at 100 m with heading and tilt noise, no IMU, farmland texture: photos tracked (and over the grass texture, and with three other seeds)",
       [o](const fs::path& w) { return surveyCase(o, w); }},
      {"sim-car-1km", "simulated 1 km car loop (no loop closure): drift and losses",
       [o](const fs::path& w) {
         sim::SimConfig c = simConfig(o, "car_stereo_gps.ini");
         c.sim.duration_s = 0;
         c.route.laps = 1;
         sim::simulate(c, (w / "car.rawlog").string());
         auto m = trackAndEvaluate(runConfig(o, "sim_car_stereo.ini"), (w / "car.rawlog").string(), (w / "car_gt_camera.tum").string(),
                                   w, 0, 1.0, true);
         m.erase(m.begin());  // no ATE target on this case
         return m;
       }},
      {"gps-slam-car",
       "GPS-SLAM: 100 s simulated car with a fast turn, dropped frames, a low frame rate and a 30 s GPS outage, "
       "without and with GPS assistance",
       [o](const fs::path& w) {
         return gpsSlamCase(o, w, "car_gps_hard_short.ini", "car", "sim_car_stereo_nogps.ini", "sim_car_stereo.ini", 1.0, 1.5);
       }},
      {"gps-slam-uav",
       "GPS-SLAM, monocular: 120 s simulated nadir UAV survey with fast turns, dropped frames, a low frame rate and a "
       "30 s GPS outage, without and with GPS",
       [o](const fs::path& w) {
         return gpsSlamCase(o, w, "uav_gps_hard.ini", "uav", "sim_uav_mono_nogps.ini", "sim_uav_mono.ini", 5.0, 0.5);  // issue 11: <= 0.5 sigma
       }},
      {"uav-photos",
       "monocular + EXIF GPS on the caliterra UAV photo survey (67 photos, imported on the fly): frames tracked and "
       "keyframe-to-EXIF-GPS residual",
       [o](const fs::path& w) {
         const auto src = fs::path(o.datasets_dir) / "uav_caliterra" / "images";
         if (!fs::exists(src)) throw core::InputError(src.string() + " not found (../shared/datasets)");
         io::ImportParams ip;
         ip.loadAndValidate(core::IniDocument::loadFile(o.data_dir + "/config/import_uav_photos.ini"));
         io::importImages(src.string(), (w / "uav.rawlog").string(), ip);
         const auto s = pipeline::run(runConfig(o, "uav_photos_mono.ini"), (w / "uav.rawlog").string(), (w / "run").string());
         const auto& a = s.json["gnss"]["alignment"];
         const double frames = s.json["frames"].get<double>(), tracked = s.json["tracked_frames"].get<double>();
         // All keyframes of the final map against their EXIF fixes after a least-squares Sim3
         // (not only the alignment's RANSAC inliers).
         io::Trajectory exif;
         {
           io::RawlogReader reader((w / "uav.rawlog").string());
           io::RawlogItem item;
           std::optional<io::LocalEnuFrame> enu;
           while (reader.next(item))
             if (auto gps = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(item.observation))
               if (auto fix = io::extractGpsFix(*gps); fix && std::isfinite(fix->latitude_deg)) {
                 if (!enu) enu.emplace(fix->latitude_deg, fix->longitude_deg, std::isfinite(fix->altitude_m) ? fix->altitude_m : 0.0);
                 Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
                 T.translation() = enu->toEnu(fix->latitude_deg, fix->longitude_deg, std::isfinite(fix->altitude_m) ? fix->altitude_m : 0.0);
                 exif.push_back({fix->time_s, T});
               }
         }
         const auto kfs = io::readTum((w / "run" / "keyframes_tum.txt").string());
         // keyframes_geo.csv against the EXIF positions, no alignment (what a user sees on the map).
         double geo_rmse = -1;
         if (!exif.empty()) {
           io::RawlogReader reader((w / "uav.rawlog").string());
           io::RawlogItem item;
           while (reader.next(item))
             if (auto gps = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(item.observation))
               if (auto fix = io::extractGpsFix(*gps); fix && std::isfinite(fix->latitude_deg)) {
                 std::ofstream((w / "exif_origin.txt").string())
                     << "# latitude_deg longitude_deg altitude_m\n"
                     << std::setprecision(12) << fix->latitude_deg << " " << fix->longitude_deg << " "
                     << (std::isfinite(fix->altitude_m) ? fix->altitude_m : 0.0) << "\n";
                 break;
               }
           geo_rmse = eval::geoKeyframeRmse((w / "run" / "keyframes_geo.csv").string(), (w / "exif_origin.txt").string(), exif, 0.01);
         }
         const auto matches = eval::associate(exif, kfs, 0.01);
         const double all_rmse = matches.size() >= 3 ? eval::computeApe(exif, kfs, matches, "sim3").translation_m.rmse : -1;
         return std::vector<Metric>{{"frames tracked", "", tracked, frames - 5, ">="},
                                    {"frames", "", frames, 0, ""},
                                    {"maps", "", s.json["maps"]["count"].get<double>(), 1, "<="},
                                    {"keyframes", "", s.json["keyframes_in_map"].get<double>(), 0, ""},
                                    {"keyframes_geo.csv to EXIF GPS RMSE (horizontal, no alignment)", "m", geo_rmse, 5.0, "<="},
                                    {"keyframe-to-EXIF-GPS RMSE, all keyframes after Sim3", "m", all_rmse, 0, ""},
                                    {"keyframe-to-EXIF-GPS RMSE (horizontal, alignment inliers)", "m",
                                     a.value("rmse_horizontal_m", -1.0), 0, ""},
                                    {"alignment inliers / keyframe pairs", "", a.value("inliers", 0.0) / std::max(1.0, a.value("pairs", 0.0)), 0, ""}};
       }},

      {"vocab-place-recognition",
       "shipped vocabulary: revisits of the simulated city (a world not used in training) and overlapping UAV survey lines (real)",
       [o](const fs::path&) {
         const auto voc = features::Vocabulary::load(o.vocabulary);
         features::OrbParams op;
         features::OrbExtractor orb(op);
         std::vector<Metric> m{{"words", "", static_cast<double>(voc.words()), 0, ""}};
         // Simulated: lap 2 queries against lap 1, correct within 10 m.
         sim::SimConfig c;
         const sim::World world = sim::buildWorld(c);
         const sim::Route route = sim::buildRoute(c);
         const sim::Renderer renderer(world, sim::cameraModel(c.camera));
         const auto light = sim::lighting(c.photometry);
         const double lap = route.duration() / c.route.laps;
         std::vector<features::BowVector> db, qs;
         std::vector<Eigen::Vector3d> dbp, qp;
         for (double t = 2; t < 2 * lap - 2; t += 2.0) {
           const Eigen::Isometry3d T = route.at(t).pose() * sim::cameraMount(c.camera);
           sim::RenderResult r;
           renderer.render(T, light, r);
           sim::Random rng(static_cast<uint64_t>(t * 100));
           const auto v = voc.transform(orb.extract(sim::exposeImage(r.radiance, 1.0, 1.0, 2.0, rng)).descriptors);
           (t < lap ? db : qs).push_back(v);
           (t < lap ? dbp : qp).push_back(T.translation());
         }
         for (auto& x : placeRecognition("sim city revisits", db, dbp, qs, qp, 10.0, [](size_t, size_t) { return true; })) m.push_back(x);
         // Real: caliterra photos against photos at least 5 images away (other survey lines),
         // correct when their EXIF GPS positions are within 20 m (the footprint is ~60 m).
         const auto dir = fs::path(o.datasets_dir) / "uav_caliterra" / "images";
         if (fs::exists(dir)) {
           const fs::path log = fs::temp_directory_path() / ("orbis_bench_caliterra_" + std::to_string(::getpid()) + ".rawlog");
           io::importImages(dir.string(), log.string(), io::ImportParams{});
           std::vector<features::BowVector> photos;
           std::vector<Eigen::Vector3d> where;
           std::optional<io::LocalEnuFrame> frame;
           io::RawlogReader reader(log.string());
           io::RawlogItem item;
           Eigen::Vector3d last_gps = Eigen::Vector3d::Zero();
           while (reader.next(item)) {
             if (auto g = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(item.observation)) {
               const auto fix = io::extractGpsFix(*g);
               if (!frame) frame.emplace(fix->latitude_deg, fix->longitude_deg, 0.0);
               last_gps = frame->toEnu(fix->latitude_deg, fix->longitude_deg, 0.0);
             } else if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation)) {
               cv::Mat g;
               cv::cvtColor(im->image.asCvMat<cv::Mat>(mrpt::img::SHALLOW_COPY), g, cv::COLOR_BGR2GRAY);
               photos.push_back(voc.transform(orb.extract(g).descriptors));
               where.push_back(last_gps);
               im->image.unload();
             }
           }
           fs::remove(log);
           fs::remove_all(io::defaultImagesDir(log.string()));
           for (auto& x : placeRecognition("UAV photos, other survey lines", photos, where, photos, where, 20.0,
                                           [](size_t q, size_t i) { return (q > i ? q - i : i - q) >= 5; }))
             m.push_back(x);
         }
         return m;
       }},
      {"appearance-city", "AGA-SLAM: simulated 2 km random city drive, no GPS, no loop closing, appearance map of street images "
                          "10 m apart under another sun: ATE and geo-tags with and without the map",
       [o](const fs::path& w) { return appearanceCityCase(o, w, false); }},
      {"appearance-repeated", "AGA-SLAM: 1.2 km drive through a city of identical blocks (one facade texture): no wrong alignment accepted",
       [o](const fs::path& w) { return appearanceCityCase(o, w, true); }},
      {"appearance-l1", "l1 (homotopy) against brute-force cosine place recognition: a 2-minute drive's frames on its street images, "
                        "and on 40,000 entries (the street images plus synthetic distractors)",
       [o](const fs::path& w) { return appearanceL1Case(o, w); }},
      {"appearance-photos", "appearance maps of the shared real photos: caliterra across survey lines (BoW: vocab-place-recognition), Lund street",
       [o](const fs::path& w) { return appearancePhotosCase(o, w); }},
      {"multiagent-pair", "CALC-CSLAM: rawlogs/agent_a.ini + agent_b.ini (opposite directions round the same blocks, no GNSS) as one "
                          "multi-agent run, holistic prefilter against bag of words: merge, false loops, ATE under one alignment",
       [o](const fs::path& w) { return multiAgentPairCase(o, w); }},
      {"multiagent-three", "three 40-s agents at once in the default city: time and memory per keyframe",
       [o](const fs::path& w) { return multiAgentThreeCase(o, w); }},
      {"multiagent-worlds", "the agent pair in a market of stalls, in an open field of little contrast, and in the city with agent B at "
                            "dusk (rawlogs/agent_b_dusk.ini): merge, false loops, ATE",
       [o](const fs::path& w) { return multiAgentWorldsCase(o, w); }},
      {"sim-car-5min", "orbis simulate: 5-minute car log, 3000 stereo pairs 640x480 at 10 Hz, IMU 200 Hz, GPS 5 Hz",
       [o](const fs::path& w) {
         return simulateCase("[sim]\nscenario=car\nduration_s=300\n[sim_route]\nlaps=3\n", w, 300.0);
       }},
      {"sim-uav-1min", "orbis simulate: 1-minute UAV survey, mono 800x600 nadir at 2 Hz",
       [o](const fs::path& w) {
         return simulateCase("[sim]\nscenario=uav\nduration_s=60\n[sim_route]\ntype=lawnmower\n[sim_camera]\nstereo=false\n"
                             "nadir=true\nwidth_px=800\nheight_px=600\nfx_px=600\nfy_px=600\nrate_hz=2\n",
                             w, 60.0);
       }},
      {"sim-orchard-1min", "orbis simulate: 1-minute orchard traversal, stereo 640x480 at 15 Hz",
       [o](const fs::path& w) {
         return simulateCase("[sim]\nscenario=orchard\nduration_s=60\n[sim_route]\ntype=rows\nmax_speed_m_s=1.5\n"
                             "[sim_camera]\nrate_hz=15\nbaseline_m=0.12\nmount_pitch_down_deg=10\n[sim_gps]\nenabled=false\n",
                             w, 60.0);
       }},
  };
}


}  // namespace orbis::bench
