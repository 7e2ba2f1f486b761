#include "orbis/pipeline/Outputs.h"

#include "orbis/core/Log.h"
#include "orbis/core/Stats.h"
#include "orbis/io/PoseConversions.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"

#include <mrpt/obs/CObservation3DRangeScan.h>
#include <mrpt/obs/CObservationPointCloud.h>
#include <mrpt/maps/CPointsMap.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "AppearanceAssist.h"
#include "GnssAssist.h"
#include "ImuAssist.h"
#include "orbis/backend/G2o.h"
#include "orbis/core/Error.h"
#include "orbis/io/GeoWriters.h"
#include "orbis/io/Trajectory.h"
#include "orbis/pipeline/MapFile.h"

namespace fs = std::filesystem;

namespace orbis::pipeline {

using core::percentile;

namespace {

nlohmann::json skippedJson(const std::vector<std::string>& list) {
  return {{"count", list.size()}, {"first", list.empty() ? nlohmann::json() : nlohmann::json(list.front())}};
}

/** Writes <dir>/trajectory_geo.csv|kml|geojson (every frame of every map, each through its own
 * map's final alignment; frames of maps without a valid alignment are left out) and
 * keyframes_geo.csv (the current map's keyframes). Returns each map's alignment. */
std::map<int, gnss::Alignment> writeGeo(const std::string& dir, const io::Trajectory& traj, const std::vector<int>& frame_maps,
                                        const io::Trajectory& keyframes, int current_map, map::Atlas& atlas, const GnssAssist& assist,
                                        const backend::Backend* backend, const MapFile* saved, size_t* frames_written,
                                        const AppearanceAssist* appearance) {
  std::map<int, gnss::Alignment> alignments;
  if (saved) {
    // Localisation (no back-end): the saved map's own alignments (its keyframes were not taken
    // with this log).
    alignments = saved->alignments();
  } else {
    for (int m : atlas.mapIds()) alignments[m] = assist.alignMap(*atlas.read(m));
  }
  // The pose graph estimated the alignment with the keyframes (GPS priors in ENU): it is the one
  // the solution agrees with, so it replaces the fit made afterwards.
  if (backend) {
    const backend::BackendStats st = backend->stats();
    for (const auto& [m, A] : st.alignments) {
      gnss::Alignment& a = alignments[m];
      a.valid = true;
      a.status = "pose graph";
      a.R = A.R;
      a.t = A.t;
      a.scale = A.scale;
      for (const auto& o : st.optimisations)
        if (o.map == m && o.gps_priors > 0) {
          a.pairs = a.inliers = o.gps_priors;
          a.rmse_m = a.rmse_all_m = o.gps_rmse_m;
          a.rmse_horizontal_m = o.gps_horizontal_rmse_m;
        }
    }
  }
  // An appearance map's initial alignment where nothing better exists (no back-end, or no solve
  // since it was initialised).
  if (appearance)
    for (const auto& [m, A] : appearance->alignments()) {
      gnss::Alignment& a = alignments[m];
      if (a.valid) continue;
      a.valid = true;
      a.status = "appearance map";
      a.R = A.R;
      a.t = A.t;
      a.scale = A.scale;
    }
  const gnss::FixFilter& filter_ = assist.policy().filter();
  *frames_written = 0;
  // The geo frame: the GPS's, else (no fix in the log) the appearance map's.
  const io::LocalEnuFrame* enu_frame = filter_.hasOrigin() ? &filter_.frame() : appearance ? &appearance->frame() : nullptr;
  if (!enu_frame) return alignments;
  auto geo = [&](const io::StampedPose& s, const gnss::Alignment& a) {
    const Eigen::Vector3d llh = enu_frame->toGeodetic(a.toEnu(s.pose.translation()));
    io::GeoPoint g;
    g.time_s = s.time_s;
    g.latitude_deg = llh.x();
    g.longitude_deg = llh.y();
    g.altitude_m = llh.z();
    return g;
  };
  std::vector<io::GeoPoint> frames, kfs;
  for (size_t i = 0; i < traj.size(); ++i) {
    auto it = alignments.find(frame_maps[i]);
    if (it != alignments.end() && it->second.valid) frames.push_back(geo(traj[i], it->second));
  }
  auto cur = alignments.find(current_map);
  if (cur != alignments.end() && cur->second.valid)
    for (const auto& k : keyframes) kfs.push_back(geo(k, cur->second));
  *frames_written = frames.size();
  if (frames.empty()) return alignments;
  io::writeGeoCsv((fs::path(dir) / "trajectory_geo.csv").string(), frames);
  io::writeKml((fs::path(dir) / "trajectory.kml").string(), "orbis trajectory", frames);
  io::writeGeoJson((fs::path(dir) / "trajectory.geojson").string(), "orbis trajectory", frames);
  if (!kfs.empty()) io::writeGeoCsv((fs::path(dir) / "keyframes_geo.csv").string(), kfs);
  return alignments;
}

/** The map's good points (world frame of the reported camera poses) with the time of their
 * reference keyframe: what the false-map-point count needs (orbis compare with a simulated log).
 * The world frame is that of the reported camera poses (T_w_left = T_w_rect T_rect_left). */
void writeMapPoints(const std::string& path, const tracking::Map& map) {
  std::ofstream out(path);
  if (!out) throw core::Error(path + ": cannot write");
  out << "id,x,y,z,observations,reference_keyframe_time_s\n";
  char line[256];
  for (const auto& [id, p] : map.points()) {
    if (p.bad || p.observations.empty()) continue;
    long ref = p.reference_keyframe;
    if (!map.keyframes().count(ref) || map.keyframe(ref).bad) ref = p.observations.begin()->first;
    std::snprintf(line, sizeof(line), "%ld,%.6f,%.6f,%.6f,%zu,%.9f\n", id, p.position.x(), p.position.y(), p.position.z(),
                  p.observations.size(), map.keyframe(ref).time_s);
    out << line;
  }
}

/** summary.json -> backend: every verified loop candidate with its verdict, the solves and their
 * times, the final GPS residuals; writes pose_graph.g2o (the current map's graph). */
nlohmann::json backendJson(const backend::Backend& b, int current_map, const std::string& out_dir) {
  const backend::BackendStats st = b.stats();
  nlohmann::json loops = nlohmann::json::array();
  for (const auto& c : st.candidates)
    loops.push_back({{"query_keyframe", c.query}, {"match_keyframe", c.match}, {"query_time_s", c.query_time_s},
                     {"match_time_s", c.match_time_s}, {"score", c.score}, {"bow_matches", c.bow_matches},
                     {"ransac_inliers", c.ransac_inliers}, {"inliers", c.inliers}, {"correction_m", c.correction_m},
                     {"correction_deg", c.correction_deg}, {"path_m", c.path_m}, {"accepted", c.verdict == "accepted"},
                     {"query_in_match_m", c.verdict == "accepted" || c.verdict == "rejected by the optimiser"
                                              ? nlohmann::json{c.T_match_query.t.x(), c.T_match_query.t.y(), c.T_match_query.t.z()}
                                              : nlohmann::json()},
                     {"verdict", c.verdict}});
  std::vector<double> solve_ms, build_ms;
  nlohmann::json solves = nlohmann::json::array();
  nlohmann::json last_gps;
  for (const auto& o : st.optimisations) {
    solve_ms.push_back(o.ms_solve);
    build_ms.push_back(o.ms_build + o.ms_apply);
    solves.push_back({{"map", o.map}, {"reason", o.reason}, {"at_keyframe", o.at_keyframe}, {"vertices", o.vertices},
                      {"edges", o.edges}, {"loops", o.loops}, {"gps_priors", o.gps_priors}, {"appearance_priors", o.enu_priors}, {"initial_cost", o.initial_cost}, {"final_cost", o.final_cost}, {"rejected_solution", o.rejected_solution}, {"ms_solve", o.ms_solve},
                      {"ms_build_and_apply", o.ms_build + o.ms_apply}, {"iterations", o.iterations}, {"applied", o.applied},
                      {"rejected_loops", o.rejected_loops.size()}, {"loop_chi2_rise", o.loop_chi2_rise},
                      {"fused_points", o.fused_points}, {"ms_global_ba", o.ms_global_ba}, {"global_ba_applied", o.global_ba_applied}});
    if (o.gps_priors > 0 && o.map == current_map)
      last_gps = {{"priors", o.gps_priors}, {"rmse_m", o.gps_rmse_m}, {"horizontal_rmse_m", o.gps_horizontal_rmse_m}};
  }
  size_t accepted = 0;
  for (const auto& c : st.candidates) accepted += c.verdict == "accepted";
  nlohmann::json j = {{"enabled", true},
                      {"keyframes", st.keyframes},
                      {"loop_candidates_verified", st.candidates.size()},
                      {"loops_accepted", accepted},
                      {"loops_rejected_by_optimiser", st.loops_rejected_by_optimiser},
                      {"loops", loops},
                      {"optimisations", st.optimisations.size()},
                      {"ms_solve", {{"median", percentile(solve_ms, 0.5)}, {"max", solve_ms.empty() ? 0.0 : *std::max_element(solve_ms.begin(), solve_ms.end())}}},
                      {"ms_build_and_apply", {{"median", percentile(build_ms, 0.5)}}},
                      {"ms_loop_detection", {{"median", percentile(st.ms_loop_detection, 0.5)}, {"p95", percentile(st.ms_loop_detection, 0.95)}}},
                      {"solves", solves},
                      {"gps_residuals", last_gps}};
  const backend::PoseGraph g = b.graph(current_map);
  const auto ids = backend::writeG2o(g, (fs::path(out_dir) / "pose_graph.g2o").string());
  j["pose_graph"] = {{"file", "pose_graph.g2o"}, {"map", current_map}, {"vertices", ids.size()}, {"edges", g.edges().size()}};
  return j;
}

/** Localisation on a saved map: <dir>/localization.csv (per frame whether it was localised, its
 * segment and position) and the summary's "localization" (rates per segment). */
nlohmann::json writeLocalization(const std::string& dir, const std::vector<FrameRecord>& records, const Eigen::Isometry3d& T_rect_left,
                                 const LocalizationParams& params, const std::string& map_file, int map) {
  std::vector<double> times;
  std::vector<std::optional<Eigen::Isometry3d>> poses;
  std::vector<bool> localised;
  size_t n_ok = 0, relocs = 0;
  long first = -1;
  double first_t = 0;
  for (const auto& r : records) {
    times.push_back(r.time_s);
    localised.push_back(r.result.has_pose);
    poses.push_back(r.result.has_pose ? std::optional<Eigen::Isometry3d>(r.result.T_wc) : std::nullopt);
    if (r.result.has_pose) {
      ++n_ok;
      if (first < 0) first = r.index, first_t = r.time_s - records.front().time_s;
    }
    relocs += r.result.relocalised ? 1 : 0;
  }
  const auto segments = classifySegments(times, poses, params);
  std::ofstream csv(fs::path(dir) / "localization.csv");
  csv << "frame,time_s,localised,relocalised,inliers,segment,x,y,z\n";
  for (size_t i = 0; i < records.size(); ++i) {
    const auto& r = records[i];
    char line[256];
    if (r.result.has_pose) {
      const Eigen::Vector3d c = (r.result.T_wc * T_rect_left).translation();
      std::snprintf(line, sizeof line, "%ld,%.9f,1,%d,%d,%s,%.6f,%.6f,%.6f\n", r.index, r.time_s, r.result.relocalised ? 1 : 0,
                    r.result.inliers, segments[i].c_str(), c.x(), c.y(), c.z());
    } else {
      std::snprintf(line, sizeof line, "%ld,%.9f,0,0,0,%s,,,\n", r.index, r.time_s, segments[i].c_str());
    }
    csv << line;
  }
  return {{"map_file", map_file},
          {"map", map},
          {"frames", records.size()},
          {"localised_frames", n_ok},
          {"rate", records.empty() ? 0.0 : static_cast<double>(n_ok) / records.size()},
          {"first_localised_frame", first},
          {"first_localised_after_s", first >= 0 ? nlohmann::json(first_t) : nlohmann::json()},
          {"relocalisations", relocs},
          {"segments", segmentRates(segments, localised)},
          {"segment_rule", {{"start_s", params.start_s}, {"turn_rate_deg_s", params.turn_rate_deg_s}, {"turn_window_s", params.turn_window_s}}},
          {"file", "localization.csv"}};
}

}  // namespace

std::optional<Eigen::Isometry3d> finalFramePose(const map::Atlas& atlas, const FrameRecord& r) {
  if (!r.result.has_pose || r.result.reference_keyframe < 0 || !atlas.hasMap(r.result.map_index)) return std::nullopt;
  const auto map = atlas.read(r.result.map_index);
  if (!map->hasKeyFrame(r.result.reference_keyframe)) return std::nullopt;
  Eigen::Isometry3d T_ref_c = r.result.T_ref_c;
  T_ref_c.translation() *= map->scaleSince(r.result.map_corrections, r.result.reference_keyframe);  // rescaled since
  return map->keyFramePose(r.result.reference_keyframe).inverse() * T_ref_c;
}

std::optional<InterpolatedPose> interpolatePose(const std::vector<std::pair<double, Eigen::Isometry3d>>& samples, double t, double max_gap_s) {
  auto it = std::lower_bound(samples.begin(), samples.end(), t, [](const auto& v, double x) { return v.first < x; });
  if (it != samples.end() && std::abs(it->first - t) < 1e-6) {
    const auto i = static_cast<size_t>(it - samples.begin());
    return InterpolatedPose{it->second, i, i};
  }
  if (it == samples.end() || it == samples.begin()) return std::nullopt;
  const auto& b = *it;
  const auto& a = *(it - 1);
  if (b.first - a.first > max_gap_s) return std::nullopt;
  const double u = (t - a.first) / (b.first - a.first);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(a.second.linear()).slerp(u, Eigen::Quaterniond(b.second.linear())).toRotationMatrix();
  T.translation() = (1 - u) * a.second.translation() + u * b.second.translation();
  const auto hi = static_cast<size_t>(it - samples.begin());
  return InterpolatedPose{T, hi - 1, hi};
}

void forEachLidarScan(const std::string& rawlog, const std::string& label, const std::optional<Eigen::Isometry3d>& pose_override,
                      const std::function<void(double, const Eigen::Isometry3d&, const std::vector<Eigen::Vector3f>&)>& f) {
  if (label.empty()) return;
  try {
    io::RawlogReader reader(rawlog);
    io::RawlogItem item;
    std::vector<Eigen::Vector3f> pts;
    while (reader.next(item)) {
      if (!item.observation || item.observation->sensorLabel != label) continue;
      pts.clear();
      if (auto pc = std::dynamic_pointer_cast<mrpt::obs::CObservationPointCloud>(item.observation)) {
        if (!pc->pointcloud) continue;
        const auto& xs = pc->pointcloud->getPointsBufferRef_x();
        const auto& ys = pc->pointcloud->getPointsBufferRef_y();
        const auto& zs = pc->pointcloud->getPointsBufferRef_z();
        for (size_t k = 0; k < xs.size(); ++k) pts.emplace_back(xs[k], ys[k], zs[k]);
      } else if (auto rs = std::dynamic_pointer_cast<mrpt::obs::CObservation3DRangeScan>(item.observation)) {
        if (!rs->hasPoints3D) continue;
        for (size_t k = 0; k < rs->points3D_x.size(); ++k) pts.emplace_back(rs->points3D_x[k], rs->points3D_y[k], rs->points3D_z[k]);
      } else {
        continue;
      }
      // No-return beams some drivers write as NaN or infinity.
      pts.erase(std::remove_if(pts.begin(), pts.end(), [](const Eigen::Vector3f& x) { return !x.allFinite(); }), pts.end());
      mrpt::poses::CPose3D pose;
      item.observation->getSensorPose(pose);
      f(io::toUnixSeconds(item.observation->timestamp), pose_override ? *pose_override : io::toEigen(pose), pts);
    }
  } catch (const std::exception& e) {  // a truncated log: the scans read so far still count
    core::logWarn("LiDAR scans of " + rawlog + ": " + e.what());
  }
}

const std::vector<std::string>& runOutputNames() {
  static const std::vector<std::string> names = {
      "trajectory_tum.txt", "keyframes_tum.txt", "trajectory_kitti.txt", "trajectory_enu_tum.txt", "frames.csv", "map_points.csv", "summary.json",
      "trajectory_geo.csv", "keyframes_geo.csv", "trajectory.kml", "trajectory.geojson", "pose_graph.g2o", "localization.csv",
      "map/cloud.ply", "map/octomap.bt", "map/grid.pgm", "map/grid.yaml", "map/grid.gridmap", "appearance_places.csv"};
  return names;
}

std::vector<std::string> removeEarlierOutputs(const std::string& out_dir) {
  std::vector<std::string> removed;
  for (const auto& name : runOutputNames()) {
    std::error_code ec;
    if (fs::remove(fs::path(out_dir) / name, ec)) removed.push_back(name);
    else if (ec && ec != std::errc::no_such_file_or_directory)
      throw core::InputError((fs::path(out_dir) / name).string() + ": cannot remove the earlier run's output: " + ec.message());
  }
  std::error_code ec;
  if (fs::is_directory(fs::path(out_dir) / "map", ec) && fs::is_empty(fs::path(out_dir) / "map", ec)) fs::remove(fs::path(out_dir) / "map", ec);
  return removed;
}

void writeStatusSummary(const std::string& out_dir, const std::string& status, const std::string& rawlog, const std::string& error) {
  nlohmann::json j = {{"status", status}, {"rawlog", rawlog}};
  if (status == "running")
    j["note"] = "the run has not finished: frames.csv and trajectory_tum.txt hold the frames processed so far (poses as tracked, "
                "before later corrections); the other outputs are written at the end";
  if (!error.empty()) j["error"] = error;
  const fs::path path = fs::path(out_dir) / "summary.json", tmp = fs::path(out_dir) / "summary.json.tmp";
  {
    std::ofstream out(tmp);
    out << j.dump(2) << "\n";
    if (!out) throw core::InputError(tmp.string() + ": cannot write");
  }
  fs::rename(tmp, path);
}

std::string frameCsvHeader() {
  return "frame,time_s,state,map,features,stereo_matches,tracked_points,inliers,keyframe,relocalised,"
         "triangulated_points,fused_points,culled_keyframes,ms_extract,ms_stereo,ms_motion,ms_local_map,ms_mapping,"
         "ms_triangulation,ms_fuse,ms_bundle_adjustment,ms_keyframe_culling,ms_relocalisation,ms_total,ms_dense_maps,"
         "close_matches,rss_mb\n";
}

std::string frameCsvRow(const FrameRecord& r) {
  char line[512];
  std::snprintf(line, sizeof(line), "%ld,%.9f,%s,%d,%zu,%zu,%d,%d,%d,%d,%d,%d,%d,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%zu,%.1f\n", r.index,
                r.time_s, tracking::toString(r.result.state).c_str(), r.result.map_index, r.features, r.stereo,
                r.result.matches, r.result.inliers, r.result.keyframe ? 1 : 0, r.result.relocalised ? 1 : 0,
                r.result.mapping.triangulated, r.result.mapping.fused, r.result.mapping.culled_keyframes, r.ms_extract,
                r.ms_stereo, r.result.ms_motion, r.result.ms_local_map, r.result.ms_mapping,
                r.result.mapping.ms_triangulation, r.result.mapping.ms_fuse, r.result.mapping.ms_bundle_adjustment,
                r.result.mapping.ms_keyframe_culling, r.result.ms_relocalisation,
                r.ms_total, r.ms_dense_maps, r.close_stereo, r.rss_mb);
  return line;
}

LiveOutputs::LiveOutputs(const std::string& out_dir)
    : frames_(fs::path(out_dir) / "frames.csv"), trajectory_(fs::path(out_dir) / "trajectory_tum.txt") {
  if (!frames_ || !trajectory_) throw core::InputError(out_dir + ": cannot write frames.csv / trajectory_tum.txt");
  frames_ << frameCsvHeader() << std::flush;
  trajectory_ << "# timestamp tx ty tz qx qy qz qw (as tracked: the run has not finished)\n" << std::flush;
}

void LiveOutputs::add(const FrameRecord& r, const Eigen::Isometry3d& T_rect_left) {
  frames_ << frameCsvRow(r) << std::flush;
  if (r.result.has_pose) trajectory_ << io::tumLine(r.time_s, r.result.T_wc * T_rect_left) << std::flush;
}

void LiveOutputs::close() {
  frames_.close();
  trajectory_.close();
}

RunSummary writeOutputs(const OutputContext& ctx, const std::vector<FrameRecord>& records, SlamSystem* system) {
  const std::string& out_dir = ctx.out_dir;
  const std::string& rawlog = ctx.rawlog;
  const bool mono = ctx.monocular;
  const std::string& label = ctx.camera_label;
  const std::string& gps_label = ctx.gps_label;
  const std::string& imu_label = ctx.imu_label;
  const double wall = ctx.wall_s;
  const int threads = ctx.threads;
  const std::string& error = ctx.error;
  tracking::Tracker* tracker = system ? &system->tracker() : nullptr;
  const Rectification rect = system ? system->rectification() : Rectification{};
  GnssAssist fallback(ctx.gnss, !mono, false);
  GnssAssist& assist = system ? system->gnss() : fallback;
  // Trajectories: each frame relative to its reference keyframe's final pose.
  RunSummary s;
  io::Trajectory traj, kfs;
  std::vector<int> frame_maps;
  const Eigen::Isometry3d T_rect_left = [&] {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = rect.R_rect_left;
    return T;
  }();
  const int current_map = tracker ? tracker->currentMapId() : 0;
  // (the maps are read without a lock: local mapping and event delivery have finished)
  for (const auto& r : records) {
    ++s.frames;
    if (r.result.keyframe) ++s.keyframes;
    if (!r.result.has_pose) {
      // Before the first pose the map is still starting (a monocular map needs two views):
      // those frames are not lost, and are reported on their own.
      if (s.tracked == 0)
        ++s.frames_before_initialisation;
      else
        ++s.lost_frames;
      continue;
    }
    ++s.tracked;
    const Eigen::Isometry3d T_wc = tracker ? finalFramePose(tracker->atlas(), r).value_or(r.result.T_wc) : r.result.T_wc;
    // Report the original (unrectified) left camera: T_w_left = T_w_rect * T_rect_left.
    traj.push_back({r.time_s, T_wc * T_rect_left});
    frame_maps.push_back(r.result.map_index);
  }
  if (tracker)
    for (const auto& [id, kf] : tracker->map().keyframes())
      if (!kf.bad) kfs.push_back({kf.time_s, kf.T_cw.inverse() * T_rect_left});
  for (size_t i = 1; i < records.size(); ++i)
    if (records[i].result.state != tracking::TrackingState::Ok && records[i - 1].result.state == tracking::TrackingState::Ok) ++s.losses;
  s.map_points = tracker ? tracker->map().goodPoints() : 0;
  s.maps = tracker ? tracker->atlas().mapIds().size() : 0;
  io::writeTum((fs::path(out_dir) / "trajectory_tum.txt").string(), traj);
  io::writeTum((fs::path(out_dir) / "keyframes_tum.txt").string(), kfs);
  {
    // KITTI's format has no time stamps and evo's KITTI mode pairs rows with ground truth by
    // index: one row per frame. A frame without a pose repeats the last pose (the first tracked
    // one before it), as ORB-SLAM2 does; frames.csv says which frames were tracked.
    io::Trajectory per_frame;
    size_t k = 0;
    for (const auto& r : records) {
      if (r.result.has_pose && k < traj.size()) ++k;
      if (!traj.empty()) per_frame.push_back({r.time_s, traj[k > 0 ? k - 1 : 0].pose});
    }
    io::writeKitti((fs::path(out_dir) / "trajectory_kitti.txt").string(), per_frame);
  }
  nlohmann::json gnss_json = assist.json();
  gnss_json["label"] = gps_label;
  gnss_json["imu_label"] = imu_label;
  std::optional<Eigen::Isometry3d> enu_from_world;  // the current map's geo-alignment (stereo: rigid)
  const AppearanceAssist* appearance = system ? system->appearance() : nullptr;
  if (appearance) appearance->writePlaces((fs::path(out_dir) / "appearance_places.csv").string());
  const bool appearance_geo = appearance && !assist.hasFixes() && !appearance->alignments().empty();
  if (tracker && (assist.hasFixes() || appearance_geo))
  {
    size_t geo_frames = 0;
    const auto alignments = writeGeo(out_dir, traj, frame_maps, kfs, current_map, tracker->atlas(), assist, system->backend(),
                                     system->localisationMap(), &geo_frames, appearance);
    s.alignments = alignments;
    auto cur = alignments.find(current_map);
    if (cur != alignments.end()) gnss_json["alignment"] = alignmentJson(cur->second);
    if (cur != alignments.end() && cur->second.valid && !mono) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = cur->second.R;
      T.translation() = cur->second.t;
      enu_from_world = T;
    }
    nlohmann::json per_map = nlohmann::json::object();
    for (const auto& [m, a] : alignments) per_map[std::to_string(m)] = alignmentJson(a);
    gnss_json["alignments_per_map"] = per_map;
    gnss_json["frames_geo_referenced"] = geo_frames;
    {
      // The geo-referenced frames in the local ENU frame of the GPS origin (orbis inspect and the
      // simulator's truth use the same one): evo against GPS or ENU ground truth, TUM format.
      io::Trajectory enu;
      for (size_t i = 0; i < traj.size(); ++i) {
        const auto a = alignments.find(frame_maps[i]);
        if (a == alignments.end() || !a->second.valid) continue;
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = a->second.R * traj[i].pose.linear();
        T.translation() = a->second.toEnu(traj[i].pose.translation());
        enu.push_back({traj[i].time_s, T});
      }
      if (!enu.empty()) io::writeTum((fs::path(out_dir) / "trajectory_enu_tum.txt").string(), enu);
    }
    if (geo_frames < traj.size()) {
      // Say which maps could not be put on the GPS track, and why, rather than leaving files out
      // without a word.
      std::map<int, size_t> frames_of;
      for (int m : frame_maps) frames_of[m]++;
      std::string why;
      for (const auto& [m, n] : frames_of) {
        const auto a = alignments.find(m);
        if (a != alignments.end() && a->second.valid) continue;
        why += (why.empty() ? "" : "; ") + std::string("map ") + std::to_string(m) + " (" + std::to_string(n) + " frames): " +
               (a == alignments.end() || a->second.status.empty() ? std::string("no alignment") : a->second.status);
      }
      core::logWarn(std::to_string(traj.size() - geo_frames) + " of " + std::to_string(traj.size()) +
                    " tracked frames are not geo-referenced (no valid SLAM-to-GPS alignment for their map" +
                    (geo_frames == 0 ? ", so no trajectory_geo.csv, KML or GeoJSON" : "") + "): " + why);
    }
  }
  std::ofstream csv(fs::path(out_dir) / "frames.csv");
  csv << frameCsvHeader();
  std::vector<double> totals, tracking_ms;
  for (const auto& r : records) {
    csv << frameCsvRow(r);
    totals.push_back(r.ms_total);
    tracking_ms.push_back(r.ms_total - r.result.ms_mapping - r.ms_dense_maps);
  }
  const nlohmann::json localization_json =
      system && system->localisationMap()
          ? writeLocalization(out_dir, records, T_rect_left, ctx.localization, system->localisationMap()->path(), current_map)
          : nlohmann::json();
  s.median_ms = percentile(totals, 0.5);
  s.p95_ms = percentile(totals, 0.95);
  double sum = 0;
  for (double v : totals) sum += v;
  s.mean_ms = totals.empty() ? 0 : sum / totals.size();
  auto stage = [&](auto get) {
    std::vector<double> v;
    for (const auto& r : records) v.push_back(get(r));
    return nlohmann::json{{"median", percentile(v, 0.5)}, {"p95", percentile(v, 0.95)}};
  };
  // The GPS-SLAM paper's robustness metrics (erroneous frames need ground truth: orbis compare).
  nlohmann::json paper;
  {
    long last_tracked = -1;
    int ref_calls = 0, prior_frames = 0, prior_relocs = 0;
    std::vector<double> track_ms, reloc_ms;
    for (const auto& r : records) {
      if (r.result.has_pose) last_tracked = r.index;
      ref_calls += r.result.used_reference_keyframe ? 1 : 0;
      prior_frames += r.result.used_prior_pose ? 1 : 0;
      prior_relocs += r.result.prior_relocalisation ? 1 : 0;
      track_ms.push_back(r.ms_total - r.result.ms_mapping - r.ms_dense_maps);
      if (r.result.ms_relocalisation > 0) reloc_ms.push_back(r.result.ms_relocalisation);
    }
    double mean = 0, var = 0, reloc_mean = 0;
    for (double v : track_ms) mean += v;
    mean = track_ms.empty() ? 0 : mean / track_ms.size();
    for (double v : track_ms) var += (v - mean) * (v - mean);
    for (double v : reloc_ms) reloc_mean += v;
    paper = {{"last_tracked_frame", last_tracked},
             {"times_lost", s.losses},
             {"lost_frames", s.lost_frames},
             {"frames_before_initialisation", s.frames_before_initialisation},
             {"lost_frames_per_loss", s.losses ? static_cast<double>(s.lost_frames) / s.losses : 0.0},
             {"track_reference_keyframe_calls", ref_calls},
             {"frames_seeded_by_prior", prior_frames},
             {"relocalisations_near_prior", prior_relocs},
             {"relocalisations_refused_by_prior", tracker ? tracker->rejectedRelocalisations() : 0},
             {"poses_rejected_by_prior", tracker ? tracker->posesInconsistentWithPrior() : 0},
             {"map_points", s.map_points},
             {"tracking_ms", {{"mean", mean}, {"std", track_ms.size() > 1 ? std::sqrt(var / (track_ms.size() - 1)) : 0.0},
                              {"median", percentile(track_ms, 0.5)}}},
             {"relocalisation_ms_mean", reloc_ms.empty() ? 0.0 : reloc_mean / reloc_ms.size()},
             {"relocalisation_attempts", reloc_ms.size()}};
  }
  nlohmann::json initialisations = nlohmann::json::array();
  if (tracker)
    for (const auto& i : tracker->initialisations())
      initialisations.push_back({{"map", i.map_index}, {"frames", {i.frame1, i.frame2}}, {"time_s", i.time_s},
                                 {"model", i.model}, {"points", i.points}, {"parallax_deg", i.parallax_deg},
                                 {"homography_ratio", i.ratio_h}, {"scale_from", i.scale_from},
                                 {"gps_baseline_m", i.gps_baseline_m}});
  if (tracker && !tracker->lastInitialisationFailure().empty())
    paper["last_initialisation_failure"] = tracker->lastInitialisationFailure();
  if (tracker) writeMapPoints((fs::path(out_dir) / "map_points.csv").string(), tracker->map());
  // Dense maps of the current map, from its final (corrected) keyframe poses.
  nlohmann::json maps_json = {{"enabled", false}};
  if (tracker && system && system->mapBuilder()) {
    if (!ctx.lidar_label.empty()) {
      // LiDAR scans placed by the vehicle's visual pose at their time: the current map's tracked
      // frames (final poses), interpolated between two frames at most 0.5 s apart.
      std::vector<std::pair<double, Eigen::Isometry3d>> vehicle;
      const Eigen::Isometry3d T_left_vehicle = rect.T_vehicle_left.inverse();
      for (size_t i = 0; i < traj.size(); ++i)
        if (frame_maps[i] == current_map) vehicle.emplace_back(traj[i].time_s, traj[i].pose * T_left_vehicle);
      mapping::MapBuilder* builder = system->mapBuilder();
      builder->setVehiclePoses([vehicle](double t) -> std::optional<Eigen::Isometry3d> {
        const auto p = interpolatePose(vehicle, t, 0.5);
        if (!p) return std::nullopt;
        return p->T;
      });
      forEachLidarScan(rawlog, ctx.lidar_label, ctx.lidar_pose,
                       [builder](double t, const Eigen::Isometry3d& T_vehicle_sensor, const std::vector<Eigen::Vector3f>& pts) {
                         builder->addScan(t, T_vehicle_sensor, pts);
                       });
    }
    const Eigen::Isometry3d T_vehicle_rect = rect.T_vehicle_rect();
    const auto frame =
        mapping::mapFrame(tracker->map(), T_vehicle_rect, enu_from_world, system->mapBuilder()->upInWorld(tracker->map(), T_vehicle_rect));
    try {
      maps_json = system->mapBuilder()->write(tracker->map(), frame, (fs::path(out_dir) / "map").string());
    } catch (const std::exception& e) {  // the trajectories and statistics are kept either way
      core::logWarn(std::string("maps not written: ") + e.what());
      maps_json = {{"enabled", true}, {"error", e.what()}};
    }
  }
  maps_json["count"] = s.maps;
  s.json = {{"rawlog", rawlog},
            {"gnss", gnss_json},
            {"gps_slam_metrics", paper},
            {"imu", system ? system->imu().json() : nlohmann::json{{"active", false}}},
            {"backend", system && system->backend() ? backendJson(*system->backend(), current_map, out_dir)
                                                    : nlohmann::json{{"enabled", false}}},
            {"mode", mono ? "monocular" : "stereo"},
            {"stereo_label", mono ? std::string() : label},
            {"camera_label", label},
            {"right_camera_label", ctx.right_label.empty() ? nlohmann::json() : nlohmann::json(ctx.right_label)},
            {"vocabulary", ctx.vocabulary.empty() ? nlohmann::json() : nlohmann::json(ctx.vocabulary)},
            {"initialisations", initialisations},
            {"frames", s.frames},
            {"tracked_frames", s.tracked},
            {"lost_frames", s.lost_frames},
            {"losses", s.losses},
            {"keyframes_inserted", s.keyframes},
            {"keyframes_in_map", tracker ? tracker->map().keyframes().size() : 0},
            {"map_points", s.map_points},
            {"maps", maps_json},
            {"camera", {{"fx", rect.camera.fx}, {"fy", rect.camera.fy}, {"cx", rect.camera.cx}, {"cy", rect.camera.cy},
                        {"baseline_m", rect.camera.baseline_m}, {"width", rect.camera.width}, {"height", rect.camera.height},
                        {"rectified_here", rect.needed},
                        // The offset added to every measured disparity: [stereo] disparity_offset_px and local BA's estimate.
                        {"disparity_offset_px", tracker && !rect.camera.monocular() ? nlohmann::json(tracker->map().disparityOffset()) : nlohmann::json()}}},
            {"ms_per_frame", {{"median", s.median_ms}, {"p95", s.p95_ms}, {"mean", s.mean_ms}}},
            {"ms_tracking_only", {{"median", percentile(tracking_ms, 0.5)}, {"p95", percentile(tracking_ms, 0.95)}}},
            {"ms_per_stage",
             {{"extract", stage([](const FrameRecord& r) { return r.ms_extract; })},
              {"stereo", stage([](const FrameRecord& r) { return r.ms_stereo; })},
              {"motion", stage([](const FrameRecord& r) { return r.result.ms_motion; })},
              {"local_map", stage([](const FrameRecord& r) { return r.result.ms_local_map; })},
              {"mapping", stage([](const FrameRecord& r) { return r.result.ms_mapping; })},
              {"dense_maps", stage([](const FrameRecord& r) { return r.ms_dense_maps; })}}},
            {"wall_s", wall},
            {"threads", threads},
            {"concurrent_mapping", threads >= 2},
            {"frames_per_second", wall > 0 ? s.frames / wall : 0},
            {"status", !error.empty() ? "stopped by an input error" : ctx.interrupted ? "interrupted" : "complete"},
            {"interrupted", ctx.interrupted},
            {"frames_skipped_missing_image", skippedJson(ctx.skipped.missing_image)},
            {"frames_skipped_time_order", skippedJson(ctx.skipped.time_order)},
            {"stereo_images_unpaired", skippedJson(ctx.skipped.unpaired)},
            {"appearance", appearance ? appearance->json(system->backend()) : nlohmann::json{{"enabled", false}}},
            {"localization", localization_json.is_null() ? nlohmann::json{{"enabled", false}} : localization_json},
            {"error", error.empty() ? nlohmann::json() : nlohmann::json(error)}};
  std::ofstream(fs::path(out_dir) / "summary.json") << s.json.dump(2) << "\n";
  return s;
}

}  // namespace orbis::pipeline
