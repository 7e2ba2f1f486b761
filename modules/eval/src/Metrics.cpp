#include "orbis/eval/Metrics.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "orbis/core/Error.h"

namespace orbis::eval {

void EvalParams::describe(core::ParamTable& t) {
  t.add("max_time_difference_s", max_time_difference_s,
        "largest time difference for a ground-truth/estimate pair").min(0);
  t.add("align", align, "alignment before APE").oneOf({"se3", "sim3", "none"});
  t.add("rpe_delta_frames", rpe_delta_frames, "RPE step in matched poses").min(1);
  t.add("rpe_delta_m", rpe_delta_m, "RPE step in metres of ground-truth path").min(0, false);
  t.add("kitti_step_frames", kitti_step_frames,
        "KITTI metric: first frames of sub-sequences every this many poses").min(1);
}

Matches associate(const io::Trajectory& gt, const io::Trajectory& est, double max_dt) {
  Matches out;
  std::vector<bool> used(gt.size(), false);
  size_t j = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const double t = est[i].time_s;
    while (j + 1 < gt.size() && gt[j + 1].time_s <= t) ++j;
    // Candidates: gt[j] (<= t) and gt[j+1] (> t).
    size_t best = gt.size();
    double best_dt = max_dt;
    for (size_t k : {j, j + 1}) {
      if (k >= gt.size() || used[k]) continue;
      const double dt = std::abs(gt[k].time_s - t);
      if (dt <= best_dt && (best == gt.size() || dt < best_dt)) {
        best = k;
        best_dt = dt;
      }
    }
    if (best != gt.size()) {
      used[best] = true;
      out.emplace_back(best, i);
    }
  }
  return out;
}

ErrorStats computeStats(std::vector<double> v) {
  ErrorStats s;
  s.count = v.size();
  if (v.empty()) return s;
  double sum = 0, sq = 0;
  for (double x : v) {
    sum += x;
    sq += x * x;
  }
  s.sse = sq;
  s.mean = sum / v.size();
  s.rmse = std::sqrt(sq / v.size());
  double var = 0;
  for (double x : v) var += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(var / v.size());
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.max = v.back();
  const size_t m = v.size() / 2;
  s.median = v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
  return s;
}

namespace {
/** Rotation angle, accurate near 0 and pi (acos of the trace loses ~1e-8 rad near identity). */
double rotationAngleDeg(const Eigen::Matrix3d& r) {
  const Eigen::Vector3d axis(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  const double s = 0.5 * axis.norm();
  const double c = 0.5 * (r.trace() - 1.0);
  return std::atan2(s, c) * 180.0 / M_PI;
}
}  // namespace

ApeResult computeApe(const io::Trajectory& gt, const io::Trajectory& est, const Matches& matches,
                     const std::string& align) {
  if (align != "se3" && align != "sim3" && align != "none")
    throw core::ConfigError("alignment must be se3, sim3 or none, not '" + align + "'");
  if (matches.empty())
    throw core::InputError("no estimate pose has a ground-truth pose within the time tolerance");
  ApeResult r;
  r.matched = matches.size();
  Eigen::Matrix3Xd src(3, matches.size()), dst(3, matches.size());
  for (size_t k = 0; k < matches.size(); ++k) {
    src.col(k) = est[matches[k].second].pose.translation();
    dst.col(k) = gt[matches[k].first].pose.translation();
  }
  if (align != "none") {
    if (matches.size() < 3) throw core::InputError("alignment needs at least 3 matched poses");
    r.alignment = umeyama(src, dst, align == "sim3");
    // Positions nearly on a line fix no rotation about it: take that angle from the orientations.
    const Eigen::Vector3d c = dst.rowwise().mean();
    const Eigen::Matrix3Xd centred = dst.colwise() - c;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(centred * centred.transpose() / static_cast<double>(matches.size()));
    r.extent_m = std::sqrt(std::max(0.0, eig.eigenvalues()(2)));
    r.lateral_m = std::sqrt(std::max(0.0, eig.eigenvalues()(1)));
    if (r.extent_m > 0 && r.lateral_m < 0.02 * r.extent_m) {
      r.degenerate = true;
      const Eigen::Vector3d u = eig.eigenvectors().col(2).normalized();
      Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
      for (const auto& [gi, ei] : matches) sum += gt[gi].pose.linear() * (r.alignment.R * est[ei].pose.linear()).transpose();
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3d mean = svd.matrixU() * svd.matrixV().transpose();
      if (mean.determinant() < 0) {
        Eigen::Matrix3d U = svd.matrixU();
        U.col(2) *= -1;
        mean = U * svd.matrixV().transpose();
      }
      // Swing-twist: the part of the mean residual rotation about u.
      const Eigen::Quaterniond q(mean);
      const double angle = 2 * std::atan2(q.vec().dot(u), q.w());
      const Eigen::Matrix3d Q = Eigen::AngleAxisd(angle, u).toRotationMatrix();
      r.alignment.R = Q * r.alignment.R;
      r.alignment.t = Q * (r.alignment.t - c) + c;
      char buf[320];
      std::snprintf(buf, sizeof(buf),
                    "the ground truth is nearly a straight line (%.3f m across %.1f m): the position alignment leaves the rotation "
                    "about it free, so that rotation (%.1f deg) was taken from the orientations; the rotation APE is then "
                    "about the other two axes and the orientations' own noise",
                    r.lateral_m, r.extent_m, angle * 180 / M_PI);
      r.warning = buf;
    }
  }
  std::vector<double> terr, rerr;
  for (size_t k = 0; k < matches.size(); ++k) {
    const Eigen::Vector3d p = r.alignment.apply(src.col(k));
    terr.push_back((p - dst.col(k)).norm());
    const Eigen::Matrix3d r_est = r.alignment.R * est[matches[k].second].pose.linear();
    rerr.push_back(rotationAngleDeg(gt[matches[k].first].pose.linear().transpose() * r_est));
    r.times_s.push_back(est[matches[k].second].time_s);
    r.gt_xyz.push_back(dst.col(k));
    r.est_xyz_aligned.push_back(p);
  }
  r.errors_m = terr;
  r.translation_m = computeStats(terr);
  r.rotation_deg = computeStats(rerr);
  return r;
}

namespace {
void relativeError(const io::Trajectory& gt, const io::Trajectory& est, const Matches& m, size_t i,
                   size_t j, std::vector<double>& terr, std::vector<double>& rerr) {
  const Eigen::Isometry3d dg = gt[m[i].first].pose.inverse() * gt[m[j].first].pose;
  const Eigen::Isometry3d de = est[m[i].second].pose.inverse() * est[m[j].second].pose;
  const Eigen::Isometry3d e = dg.inverse() * de;
  terr.push_back(e.translation().norm());
  rerr.push_back(rotationAngleDeg(e.linear()));
}

std::vector<double> cumulativeDistance(const io::Trajectory& gt, const Matches& m) {
  std::vector<double> d(m.size(), 0.0);
  for (size_t k = 1; k < m.size(); ++k)
    d[k] = d[k - 1] + (gt[m[k].first].pose.translation() - gt[m[k - 1].first].pose.translation()).norm();
  return d;
}
}  // namespace

RpeResult computeRpeFrames(const io::Trajectory& gt, const io::Trajectory& est,
                           const Matches& matches, int delta_frames) {
  if (delta_frames < 1) throw core::ConfigError("RPE delta must be at least 1 frame");
  std::vector<double> terr, rerr;
  for (size_t i = 0; i + delta_frames < matches.size(); ++i)
    relativeError(gt, est, matches, i, i + delta_frames, terr, rerr);
  RpeResult r;
  r.pairs = terr.size();
  r.translation_m = computeStats(terr);
  r.rotation_deg = computeStats(rerr);
  r.delta = std::to_string(delta_frames) + " frames";
  return r;
}

RpeResult computeRpeDistance(const io::Trajectory& gt, const io::Trajectory& est,
                             const Matches& matches, double delta_m) {
  if (!(delta_m > 0)) throw core::ConfigError("RPE distance delta must be positive");
  const auto dist = cumulativeDistance(gt, matches);
  std::vector<double> terr, rerr;
  size_t j = 0;
  for (size_t i = 0; i < matches.size(); ++i) {
    j = std::max(j, i + 1);
    while (j < matches.size() && dist[j] - dist[i] < delta_m) ++j;
    if (j >= matches.size()) break;
    relativeError(gt, est, matches, i, j, terr, rerr);
  }
  RpeResult r;
  r.pairs = terr.size();
  r.translation_m = computeStats(terr);
  r.rotation_deg = computeStats(rerr);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%g m", delta_m);
  r.delta = buf;
  return r;
}

KittiResult computeKitti(const io::Trajectory& gt, const io::Trajectory& est,
                         const Matches& matches, int step) {
  static const double kLengths[] = {100, 200, 300, 400, 500, 600, 700, 800};
  const auto dist = cumulativeDistance(gt, matches);
  KittiResult r;
  double t_sum = 0, r_sum = 0;
  std::vector<double> t_by_len(8, 0.0);
  std::vector<size_t> n_by_len(8, 0);
  for (size_t first = 0; first < matches.size(); first += static_cast<size_t>(std::max(1, step))) {
    for (int li = 0; li < 8; ++li) {
      const double len = kLengths[li];
      size_t last = first;
      while (last < matches.size() && dist[last] <= dist[first] + len) ++last;
      if (last >= matches.size()) continue;
      std::vector<double> terr, rerr;
      relativeError(gt, est, matches, first, last, terr, rerr);
      t_sum += terr[0] / len;
      r_sum += (rerr[0] * M_PI / 180.0) / len;
      t_by_len[li] += terr[0] / len;
      n_by_len[li]++;
      r.segments++;
    }
  }
  if (r.segments) {
    r.translation_percent = 100.0 * t_sum / r.segments;
    r.rotation_deg_per_100m = 100.0 * (r_sum / r.segments) * 180.0 / M_PI;
  }
  for (int li = 0; li < 8; ++li)
    if (n_by_len[li]) r.per_length.emplace_back(kLengths[li], 100.0 * t_by_len[li] / n_by_len[li]);
  return r;
}

double pathLength(const io::Trajectory& gt, const Matches& matches) {
  const auto d = cumulativeDistance(gt, matches);
  return d.empty() ? 0.0 : d.back();
}

ApeResult computeJointApe(const std::vector<io::Trajectory>& gts, const std::vector<io::Trajectory>& ests, double max_dt,
                          const std::string& align) {
  if (gts.size() != ests.size()) throw core::Error("joint APE: " + std::to_string(gts.size()) + " ground truths for " + std::to_string(ests.size()) + " estimates");
  io::Trajectory gt, est;
  for (size_t k = 0; k < gts.size(); ++k) {
    // Agent k's times moved by k x 1e7 s: one sorted stream, and no pose associated across agents.
    const double offset = 1e7 * static_cast<double>(k);
    for (auto p : gts[k]) {
      p.time_s += offset;
      gt.push_back(p);
    }
    for (auto p : ests[k]) {
      p.time_s += offset;
      est.push_back(p);
    }
  }
  const auto matches = associate(gt, est, max_dt);
  ApeResult r = computeApe(gt, est, matches, align);
  // Which trajectory each matched estimate came from: estimates were appended in order.
  std::vector<size_t> owner;
  for (size_t k = 0; k < ests.size(); ++k) owner.insert(owner.end(), ests[k].size(), k);
  for (const auto& m : matches) r.part.push_back(owner[m.second]);
  return r;
}

}  // namespace orbis::eval
