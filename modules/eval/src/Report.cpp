#include "orbis/eval/Report.h"

#include <cstdio>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/plot/Plot.h"

namespace orbis::eval {

EvalReport evaluate(const io::Trajectory& gt, const io::Trajectory& est, const EvalParams& p) {
  if (gt.empty()) throw core::InputError("ground truth is empty");
  if (est.empty()) throw core::InputError("estimate is empty");
  EvalReport r;
  r.gt_poses = gt.size();
  r.est_poses = est.size();
  r.align = p.align;
  const Matches m = associate(gt, est, p.max_time_difference_s);
  if (m.empty()) {
    char buf[256];
    std::snprintf(buf, sizeof(buf),
                  "no pose pairs within %g s: ground truth spans [%.3f, %.3f] s, estimate [%.3f, "
                  "%.3f] s",
                  p.max_time_difference_s, gt.front().time_s, gt.back().time_s, est.front().time_s,
                  est.back().time_s);
    throw core::InputError(buf);
  }
  r.ape = computeApe(gt, est, m, p.align);
  r.rpe_frames = computeRpeFrames(gt, est, m, p.rpe_delta_frames);
  r.path_length_m = pathLength(gt, m);
  if (r.path_length_m > p.rpe_delta_m) r.rpe_distance = computeRpeDistance(gt, est, m, p.rpe_delta_m);
  if (r.path_length_m >= 100.0) r.kitti = computeKitti(gt, est, m, static_cast<int>(p.kitti_step_frames));
  if (r.path_length_m > 0) r.end_point_drift_percent = 100.0 * r.ape.errors_m.back() / r.path_length_m;
  {
    const auto& [g0, e0] = m.front();
    const auto& [g1, e1] = m.back();
    const Eigen::Isometry3d T = gt[g0].pose * est[e0].pose.inverse();
    r.start_pose_end_error_m = (T * est[e1].pose.translation() - gt[g1].pose.translation()).norm();
    if (r.path_length_m > 0) r.start_pose_drift_percent = 100.0 * r.start_pose_end_error_m / r.path_length_m;
  }
  return r;
}

namespace {
nlohmann::json statsJson(const ErrorStats& s) {
  return {{"count", s.count}, {"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median},
          {"std", s.std},     {"min", s.min},   {"max", s.max},   {"sse", s.sse}};
}
nlohmann::json rpeJson(const RpeResult& r) {
  return {{"delta", r.delta}, {"pairs", r.pairs}, {"translation_m", statsJson(r.translation_m)},
          {"rotation_deg", statsJson(r.rotation_deg)}};
}
}  // namespace

nlohmann::json toJson(const EvalReport& r) {
  nlohmann::json j;
  j["gt_poses"] = r.gt_poses;
  j["est_poses"] = r.est_poses;
  j["matched_poses"] = r.ape.matched;
  j["align"] = r.align;
  const auto& a = r.ape.alignment;
  j["alignment"] = {{"scale", a.scale},
                    {"translation", {a.t.x(), a.t.y(), a.t.z()}},
                    {"rotation",
                     {{a.R(0, 0), a.R(0, 1), a.R(0, 2)},
                      {a.R(1, 0), a.R(1, 1), a.R(1, 2)},
                      {a.R(2, 0), a.R(2, 1), a.R(2, 2)}}}};
  j["ape"] = {{"translation_m", statsJson(r.ape.translation_m)},
              {"rotation_deg", statsJson(r.ape.rotation_deg)}};
  j["alignment_degenerate"] = r.ape.degenerate;
  j["gt_extent_m"] = {r.ape.extent_m, r.ape.lateral_m};
  if (!r.ape.warning.empty()) j["warning"] = r.ape.warning;
  j["rpe_frames"] = rpeJson(r.rpe_frames);
  if (r.rpe_distance) j["rpe_distance"] = rpeJson(*r.rpe_distance);
  j["path_length_m"] = r.path_length_m;
  j["end_point_drift_percent"] = r.end_point_drift_percent;
  j["start_pose_drift_percent"] = r.start_pose_drift_percent;
  j["start_pose_end_error_m"] = r.start_pose_end_error_m;
  if (r.kitti) {
    nlohmann::json per = nlohmann::json::array();
    for (const auto& [len, t] : r.kitti->per_length) per.push_back({{"length_m", len}, {"translation_percent", t}});
    j["kitti"] = {{"segments", r.kitti->segments},
                  {"translation_percent", r.kitti->translation_percent},
                  {"rotation_deg_per_100m", r.kitti->rotation_deg_per_100m},
                  {"per_length", per}};
  }
  return j;
}

std::string toText(const EvalReport& r) {
  std::ostringstream out;
  char buf[256];
  auto row = [&](const char* name, const ErrorStats& s, const char* unit) {
    std::snprintf(buf, sizeof(buf), "  %-22s rmse %.6f  mean %.6f  median %.6f  std %.6f  min %.6f  max %.6f %s\n",
                  name, s.rmse, s.mean, s.median, s.std, s.min, s.max, unit);
    out << buf;
  };
  std::snprintf(buf, sizeof(buf), "matched %zu of %zu estimated poses (%zu ground truth), alignment %s",
                r.ape.matched, r.est_poses, r.gt_poses, r.align.c_str());
  out << buf;
  if (r.align == "sim3") {
    std::snprintf(buf, sizeof(buf), ", scale %.6f", r.ape.alignment.scale);
    out << buf;
  }
  out << "\n";
  if (!r.ape.warning.empty()) out << "warning: " << r.ape.warning << "\n";
  out << "APE\n";
  row("translation", r.ape.translation_m, "m");
  row("rotation", r.ape.rotation_deg, "deg");
  out << "RPE over " << r.rpe_frames.delta << " (" << r.rpe_frames.pairs << " pairs)\n";
  row("translation", r.rpe_frames.translation_m, "m");
  row("rotation", r.rpe_frames.rotation_deg, "deg");
  if (r.rpe_distance) {
    out << "RPE over " << r.rpe_distance->delta << " (" << r.rpe_distance->pairs << " pairs)\n";
    row("translation", r.rpe_distance->translation_m, "m");
    row("rotation", r.rpe_distance->rotation_deg, "deg");
  }
  std::snprintf(buf, sizeof(buf), "path length %.3f m, end-point drift %.3f %% (aligned), %.3f %% from the start pose (%.3f m)\n",
                r.path_length_m, r.end_point_drift_percent, r.start_pose_drift_percent, r.start_pose_end_error_m);
  out << buf;
  if (r.kitti) {
    std::snprintf(buf, sizeof(buf), "KITTI (%zu segments of 100..800 m): t_rel %.4f %%  r_rel %.4f deg/100m\n",
                  r.kitti->segments, r.kitti->translation_percent, r.kitti->rotation_deg_per_100m);
    out << buf;
  }
  return out.str();
}

void plotReport(const EvalReport& r, const std::string& png_path) {
  plot::LinePlot p(1000, 800, "Trajectory (x-y, aligned " + r.align + ")");
  p.setLabels("x [m]", "y [m]");
  p.setEqualAspect(true);
  std::vector<double> gx, gy, ex, ey;
  for (const auto& v : r.ape.gt_xyz) gx.push_back(v.x()), gy.push_back(v.y());
  for (const auto& v : r.ape.est_xyz_aligned) ex.push_back(v.x()), ey.push_back(v.y());
  p.addLine(gx, gy, plot::kGrey, "ground truth", 3);
  p.addLine(ex, ey, plot::kBlue, "estimate", 2);
  p.save(png_path);
}

}  // namespace orbis::eval
