#include "orbis/tracking/Optimizer.h"

#include "orbis/core/Sim3.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <memory>
#include <set>

#include "orbis/tracking/Factors.h"

namespace orbis::tracking {

void poseToParams(const Eigen::Isometry3d& T, double* p) {
  const Eigen::AngleAxisd aa(T.linear());
  const Eigen::Vector3d r = aa.angle() * aa.axis();
  p[0] = r.x(), p[1] = r.y(), p[2] = r.z();
  p[3] = T.translation().x(), p[4] = T.translation().y(), p[5] = T.translation().z();
}

Eigen::Isometry3d paramsToPose(const double* p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d r(p[0], p[1], p[2]);
  const double angle = r.norm();
  T.linear() = angle > 1e-15 ? Eigen::AngleAxisd(angle, r / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}

void evaluateReprojection(const double* pose, const double* X, const Intrinsics& K, const double* obs, double w, double w_right,
                          int n, double* residuals, double* J_pose, double* J_point) {
  const Eigen::Map<const Eigen::Vector3d> r(pose), t(pose + 3), Xw(X);
  const double theta2 = r.squaredNorm();
  Eigen::Matrix3d R;
  if (theta2 > 1e-20) {
    const double theta = std::sqrt(theta2);
    R = Eigen::AngleAxisd(theta, r / theta).toRotationMatrix();
  } else {
    R = Eigen::Matrix3d::Identity();  // first order, as ceres::AngleAxisRotatePoint
    R(0, 1) = -r.z(), R(0, 2) = r.y(), R(1, 0) = r.z(), R(1, 2) = -r.x(), R(2, 0) = -r.y(), R(2, 1) = r.x();
  }
  const Eigen::Vector3d Xc = R * Xw + t;
  const double inv_z = 1.0 / Xc.z();
  const double u = K.fx * Xc.x() * inv_z + K.cx, v = K.fy * Xc.y() * inv_z + K.cy;
  residuals[0] = w * (u - obs[0]);
  residuals[1] = w * (v - obs[1]);
  if (n == 3) residuals[2] = w_right * (u - K.bf * inv_z - obs[2]);
  if (!J_pose && !J_point) return;
  // d residual / d Xc, whitened.
  Eigen::Matrix<double, 3, 3> D;
  const double inv_z2 = inv_z * inv_z;
  D << w * K.fx * inv_z, 0, -w * K.fx * Xc.x() * inv_z2,  //
      0, w * K.fy * inv_z, -w * K.fy * Xc.y() * inv_z2,   //
      w_right * K.fx * inv_z, 0, w_right * (-K.fx * Xc.x() * inv_z2 + K.bf * inv_z2);
  if (J_point) {
    const Eigen::Matrix3d JX = D * R;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < 3; ++j) J_point[3 * i + j] = JX(i, j);
  }
  if (J_pose) {
    // Right Jacobian of SO(3) at r.
    Eigen::Matrix3d S;
    S << 0, -r.z(), r.y(), r.z(), 0, -r.x(), -r.y(), r.x(), 0;
    Eigen::Matrix3d Jr = Eigen::Matrix3d::Identity();
    if (theta2 > 1e-12) {
      const double theta = std::sqrt(theta2);
      Jr += -(1 - std::cos(theta)) / theta2 * S + (theta - std::sin(theta)) / (theta2 * theta) * S * S;
    } else {
      Jr += -0.5 * S + S * S / 6.0;
    }
    Eigen::Matrix3d Xx;
    Xx << 0, -Xw.z(), Xw.y(), Xw.z(), 0, -Xw.x(), -Xw.y(), Xw.x(), 0;
    const Eigen::Matrix3d Jr_rot = D * (-R * Xx * Jr);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < 3; ++j) {
        J_pose[6 * i + j] = Jr_rot(i, j);
        J_pose[6 * i + 3 + j] = D(i, j);
      }
  }
}

namespace {
constexpr double kChi2Mono = core::kChi2Mono95, kChi2Stereo = core::kChi2Stereo95;

Intrinsics intrinsics(const Camera& c) { return {c.fx, c.fy, c.cx, c.cy, c.bf()}; }

/** Chi-square of an observation; `right_weight` is its right-image residual's weight (0: a
 * monocular observation). */
double chi2(const Eigen::Isometry3d& T_cw, const Eigen::Vector3d& X, const Intrinsics& K, const Eigen::Vector3d& obs,
            double right_weight, double inv_sigma2) {
  double pose[6], point[3] = {X.x(), X.y(), X.z()}, p[3];
  poseToParams(T_cw, pose);
  projectStereo(pose, point, K, p);
  const Eigen::Vector3d Xc = T_cw * X;
  if (Xc.z() <= 0) return 1e9;
  const double du = p[0] - obs[0], dv = p[1] - obs[1], dr = p[2] - obs[2];
  return inv_sigma2 * (du * du + dv * dv + right_weight * dr * dr);
}

/** The weight of an observation's right-image residual: 1 for a close stereo match, the far
 * weight for a far one, 0 (monocular) without a match. */
bool isClose(const std::vector<bool>& close, int i) { return static_cast<size_t>(i) < close.size() && close[static_cast<size_t>(i)]; }

double rightWeight(bool stereo, bool close, double far_disparity_weight) {
  if (!stereo) return 0;
  return close ? 1.0 : far_disparity_weight;
}
}  // namespace

std::vector<double> inverseLevelSigma2(const features::OrbExtractor& orb) {
  std::vector<double> out;
  for (double s2 : orb.sigma2()) out.push_back(1.0 / s2);
  return out;
}

void dropOutliers(Frame& f) {
  for (size_t i = 0; i < f.size(); ++i)
    if (f.outlier[i]) f.map_points[i] = -1, f.outlier[i] = false;
}

int optimizePose(Frame& f, const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2, double far_disparity_weight) {
  const Intrinsics K = intrinsics(cam);
  struct Edge {
    int index;
    Eigen::Vector3d obs, X;
    double right_w;  ///< 0: monocular
    double info;
  };
  std::vector<Edge> edges;
  for (int i = 0; i < static_cast<int>(f.size()); ++i) {
    const long pid = f.map_points[static_cast<size_t>(i)];
    if (pid < 0 || !map.pointIsGood(pid)) continue;
    const auto& k = f.features.keypoints[static_cast<size_t>(i)];
    const double right_w = rightWeight(f.u_right[static_cast<size_t>(i)] >= 0, isClose(f.close, i), far_disparity_weight);
    edges.push_back({i, Eigen::Vector3d(k.pt.x, k.pt.y, f.u_right[static_cast<size_t>(i)]), map.point(pid).position, right_w,
                     inv_sigma2[static_cast<size_t>(k.octave)]});
    f.outlier[static_cast<size_t>(i)] = false;
  }
  if (edges.size() < 3) return 0;
  double pose[6];
  poseToParams(f.T_cw, pose);
  std::vector<bool> out(edges.size(), false);
  int inliers = 0;
  ceres::HuberLoss huber_mono(std::sqrt(kChi2Mono)), huber_stereo(std::sqrt(kChi2Stereo));  // shared, not owned
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  for (int round = 0; round < 4; ++round) {
    ceres::Problem problem(problem_options);
    problem.AddParameterBlock(pose, 6);
    for (size_t e = 0; e < edges.size(); ++e) {
      if (out[e]) continue;
      const auto& E = edges[e];
      const double w = std::sqrt(E.info);
      // Huber on whitened residuals, delta from the chi-square threshold; dropped in the last rounds.
      const bool stereo = E.right_w > 0;
      ceres::LossFunction* loss = round >= 2 ? nullptr : stereo ? static_cast<ceres::LossFunction*>(&huber_stereo) : &huber_mono;
      if (stereo)
        problem.AddResidualBlock(StereoPoseFactor::create(E.obs, E.X, K, w, std::sqrt(E.right_w)), loss, pose);
      else
        problem.AddResidualBlock(MonoPoseFactor::create(E.obs.head<2>(), E.X, K, w), loss, pose);
    }
    ceres::Solver::Options opt;
    opt.max_num_iterations = 10;
    opt.linear_solver_type = ceres::DENSE_QR;
    opt.num_threads = 1;
    opt.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(opt, &problem, &summary);
    const Eigen::Isometry3d T = paramsToPose(pose);
    inliers = 0;
    for (size_t e = 0; e < edges.size(); ++e) {
      const auto& E = edges[e];
      const double c = chi2(T, E.X, K, E.obs, E.right_w, E.info);
      out[e] = c > (E.right_w > 0 ? kChi2Stereo : kChi2Mono);
      if (!out[e]) ++inliers;
    }
    if (inliers < 10) break;
  }
  f.T_cw = paramsToPose(pose);
  for (size_t e = 0; e < edges.size(); ++e) f.outlier[static_cast<size_t>(edges[e].index)] = out[e];
  return inliers;
}

namespace {
/** A stereo observation whose measured disparity is corrected by a free offset (px): u_right
 * measured - offset. */
class StereoOffsetCost : public ceres::SizedCostFunction<3, 6, 3, 1> {
 public:
  StereoOffsetCost(const Eigen::Vector3d& obs, const Intrinsics& K, double w, double w_right) : obs_(obs), K_(K), w_(w), wr_(w_right) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const double obs[3] = {obs_[0], obs_[1], obs_[2] - params[2][0]};
    evaluateReprojection(params[0], params[1], K_, obs, w_, wr_, 3, residuals, jacobians ? jacobians[0] : nullptr,
                         jacobians ? jacobians[1] : nullptr);
    if (jacobians && jacobians[2]) jacobians[2][0] = 0, jacobians[2][1] = 0, jacobians[2][2] = wr_;
    return true;
  }

 private:
  Eigen::Vector3d obs_;
  Intrinsics K_;
  double w_, wr_;
};

/** offset / sigma: the offset's step from the map's current value. */
class OffsetPriorCost : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit OffsetPriorCost(double sigma) : inv_(1.0 / sigma) {}
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    residuals[0] = inv_ * params[0][0];
    if (jacobians && jacobians[0]) jacobians[0][0] = inv_;
    return true;
  }

 private:
  double inv_;
};
}  // namespace

struct LocalBAProblem::Impl {
  long first = -1;
  bool global = false;
  uint64_t generation = 0;  ///< Map::generation() at build: poses changed since make the solution stale
  Intrinsics K{};
  std::set<long> local, fixed, points;
  std::map<long, std::array<double, 6>> poses;
  std::map<long, std::array<double, 3>> xyz;
  struct Obs {
    long point, kf;
    int index;
    double right_w;  ///< 0: monocular
    Eigen::Vector3d measurement;
    double inv_sigma2;
  };
  std::vector<Obs> observations;
  size_t priors = 0, gravity_priors = 0;
  bool estimate_offset = false;
  double offset[1] = {0};  ///< the step from the map's offset at build
  double offset_at_build = 0, offset_max = 1.0;
  int offset_averaging = 200;
  // One robust kernel per threshold for every residual (the problem does not own them; declared
  // before it, so they outlive it): no allocation per observation.
  ceres::HuberLoss huber_mono{std::sqrt(kChi2Mono)}, huber_stereo{std::sqrt(kChi2Stereo)};
  ceres::Problem problem{[] {
    ceres::Problem::Options o;
    o.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    return o;
  }()};
};

LocalBAProblem::LocalBAProblem() : impl_(std::make_unique<Impl>()) {}
LocalBAProblem::~LocalBAProblem() = default;
LocalBAProblem::LocalBAProblem(LocalBAProblem&&) noexcept = default;
LocalBAProblem& LocalBAProblem::operator=(LocalBAProblem&&) noexcept = default;

LocalBAProblem LocalBAProblem::build(long keyframe, const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                                     double far_disparity_weight, const DisparityOffsetEstimate& offset) {
  std::set<long> local{keyframe};
  for (long k : map.bestCovisible(keyframe, 20)) local.insert(k);
  return buildOver(local, map, cam, inv_sigma2, false, far_disparity_weight, offset);
}

LocalBAProblem LocalBAProblem::buildGlobal(const Map& map, const Camera& cam, const std::vector<double>& inv_sigma2,
                                           double far_disparity_weight) {
  std::set<long> local;
  for (const auto& [id, kf] : map.keyframes())
    if (!kf.bad) local.insert(id);
  return buildOver(local, map, cam, inv_sigma2, true, far_disparity_weight);
}

LocalBAProblem LocalBAProblem::buildOver(const std::set<long>& local, const Map& map, const Camera& cam,
                                         const std::vector<double>& inv_sigma2, bool global, double far_disparity_weight,
                                         const DisparityOffsetEstimate& offset) {
  LocalBAProblem out;
  Impl& b = *out.impl_;
  b.estimate_offset = offset.sigma_px > 0 && !cam.monocular() && !global;
  b.offset_at_build = map.disparityOffset();
  b.offset_max = offset.max_px;
  b.offset_averaging = std::max(1, offset.averaging);
  if (b.estimate_offset) {
    b.problem.AddParameterBlock(b.offset, 1);
    b.problem.AddResidualBlock(new OffsetPriorCost(offset.sigma_px), nullptr, b.offset);
  }
  b.K = intrinsics(cam);
  b.generation = map.generation();
  b.global = global;
  b.local = local;
  for (long k : b.local)
    for (long pid : map.keyframe(k).map_points)
      if (pid >= 0 && map.pointIsGood(pid)) b.points.insert(pid);
  for (long pid : b.points)
    for (const auto& [k, idx] : map.point(pid).observations)
      if (!b.local.count(k)) b.fixed.insert(k);
  // The first keyframe anchors the map.
  b.first = map.keyframes().begin()->first;
  for (long k : b.local) poseToParams(map.keyframe(k).T_cw, b.poses[k].data());
  for (long k : b.fixed) poseToParams(map.keyframe(k).T_cw, b.poses[k].data());
  for (long pid : b.points) {
    const auto& p = map.point(pid).position;
    b.xyz[pid] = {p.x(), p.y(), p.z()};
  }
  for (long pid : b.points)
    for (const auto& [k, idx] : map.point(pid).observations) {
      const auto& kf = map.keyframe(k);
      const auto& kp = kf.features.keypoints[static_cast<size_t>(idx)];
      const double info = inv_sigma2[static_cast<size_t>(kp.octave)];
      const double w = std::sqrt(info);
      const double right_w =
          rightWeight(kf.u_right[static_cast<size_t>(idx)] >= 0, isClose(kf.close, idx), far_disparity_weight);
      const Eigen::Vector3d m(kp.pt.x, kp.pt.y, kf.u_right[static_cast<size_t>(idx)]);
      ceres::LossFunction* loss = right_w > 0 ? static_cast<ceres::LossFunction*>(&b.huber_stereo) : &b.huber_mono;
      if (right_w > 0 && b.estimate_offset)
        b.problem.AddResidualBlock(new StereoOffsetCost(m, b.K, w, w * std::sqrt(right_w)), loss, b.poses[k].data(), b.xyz[pid].data(),
                                   b.offset);
      else if (right_w > 0)
        b.problem.AddResidualBlock(StereoFactor::create(m, b.K, w, std::sqrt(right_w)), loss, b.poses[k].data(), b.xyz[pid].data());
      else
        b.problem.AddResidualBlock(MonoFactor::create(m.head<2>(), b.K, w), loss, b.poses[k].data(), b.xyz[pid].data());
      b.observations.push_back({pid, k, idx, right_w, m, info});
    }
  // Position priors (GPS) on the free keyframes; robust, since a fix can still be an outlier.
  for (long k : b.local) {
    const auto& kf = map.keyframe(k);
    if (k == b.first || !kf.has_position_prior || !(kf.prior_sigma > 0)) continue;
    b.problem.AddResidualBlock(PositionPriorFactor::create(kf.prior_lever, kf.prior_position, 1.0 / kf.prior_sigma),
                               &b.huber_stereo, b.poses[k].data());
    ++b.priors;
  }
  // Gravity priors (IMU) on the free keyframes, against the map's consensus down direction: the
  // mean of R_wc d_c over every keyframe with a prior (the world frame is the first camera's, so
  // its down direction is not known otherwise). Robust, as an accelerometer mean can still hold
  // an acceleration.
  Eigen::Vector3d down_world = Eigen::Vector3d::Zero();
  size_t with_gravity = 0;
  for (const auto& [id, kf] : map.keyframes())
    if (!kf.bad && kf.has_gravity_prior) down_world += kf.T_cw.linear().transpose() * kf.prior_down_camera, ++with_gravity;
  if (with_gravity >= 3 && down_world.norm() > 1e-9)
    for (long k : b.local) {
      const auto& kf = map.keyframe(k);
      if (k == b.first || !kf.has_gravity_prior || !(kf.prior_gravity_sigma_rad > 0)) continue;
      b.problem.AddResidualBlock(GravityPoseFactor::create(down_world, kf.prior_down_camera, 1.0 / kf.prior_gravity_sigma_rad),
                                 &b.huber_stereo, b.poses[k].data());
      ++b.gravity_priors;
    }
  for (auto& [k, p] : b.poses)
    if (b.fixed.count(k) || k == b.first) b.problem.SetParameterBlockConstant(p.data());
  return out;
}

namespace {
/** Ends a solve early (keeping the current iterate) when `stop()` says so. */
class StopCallback : public ceres::IterationCallback {
 public:
  explicit StopCallback(std::function<bool()> stop) : stop_(std::move(stop)) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return stop_ && stop_() ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  std::function<bool()> stop_;
};
}  // namespace

void LocalBAProblem::solve(int iterations, const std::function<bool()>& stop) {
  if (impl_->observations.empty()) return;
  StopCallback callback(stop);
  ceres::Solver::Options opt;
  if (stop) opt.callbacks.push_back(&callback);
  opt.max_num_iterations = iterations;
  // Local BA: a few dozen keyframes, dense Schur. Global BA: hundreds, sparse.
  opt.linear_solver_type = impl_->global && ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE) ? ceres::SPARSE_SCHUR
                                                                                                                   : ceres::DENSE_SCHUR;
  opt.num_threads = 1;
  opt.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(opt, &impl_->problem, &summary);
}

LocalBAStats LocalBAProblem::apply(Map& map, const features::OrbExtractor& orb) {
  Impl& b = *impl_;
  LocalBAStats stats;
  stats.keyframes = b.local.size();
  stats.fixed_keyframes = b.fixed.size();
  stats.points = b.points.size();
  stats.observations = b.observations.size();
  stats.position_priors = b.priors;
  stats.gravity_priors = b.gravity_priors;
  // A correction moved the map meanwhile (concurrent mapper): the solution is for the old poses
  // and is dropped rather than applied over the correction.
  if (map.generation() != b.generation) {
    stats.dropped_stale = true;
    return stats;
  }
  // Write back what still exists (a concurrent tracker may have changed the map meanwhile),
  // then drop observations that are outliers at the solution.
  std::vector<long> moved;
  for (long k : b.local)
    if (k != b.first && map.keyframes().count(k) && !map.keyframe(k).bad) {
      map.setKeyFramePose(k, paramsToPose(b.poses[k].data()));
      moved.push_back(k);
    }
  map.bumpGeneration();
  for (long pid : b.points)
    if (map.pointIsGood(pid)) map.point(pid).position = Eigen::Vector3d(b.xyz[pid][0], b.xyz[pid][1], b.xyz[pid][2]);
  // The disparity offset's step, onto every keyframe of the map (also those added since build:
  // they came in at the map's offset then), within the allowed total.
  double step = 0;
  if (b.estimate_offset && std::isfinite(b.offset[0]) && map.disparityOffset() == b.offset_at_build) {
    const int n = std::min(map.disparityOffsetEstimates() + 1, b.offset_averaging);
    step = std::clamp(b.offset_at_build + b.offset[0] / n, -b.offset_max, b.offset_max) - b.offset_at_build;
    map.shiftDisparities(step);
    map.countDisparityOffsetEstimate();
    stats.disparity_offset_estimated = true;
    stats.disparity_offset_step_px = step;
    stats.disparity_offset_window_px = b.offset_at_build + b.offset[0];
  }
  for (const auto& o : b.observations) {
    if (!map.pointIsGood(o.point) || map.keyframe(o.kf).bad) continue;
    const auto obs = map.point(o.point).observations.find(o.kf);
    if (obs == map.point(o.point).observations.end() || obs->second != o.index) continue;
    const Eigen::Vector3d measured(o.measurement.x(), o.measurement.y(), o.measurement.z() - step);
    const double c = chi2(map.keyframe(o.kf).T_cw, map.point(o.point).position, b.K, measured, o.right_w, o.inv_sigma2);
    if (c > (o.right_w > 0 ? kChi2Stereo : kChi2Mono)) {
      map.eraseObservation(o.point, o.kf);
      ++stats.outliers_removed;
    }
  }
  for (long pid : b.points)
    if (map.pointIsGood(pid)) map.updatePoint(pid, orb);
  map.announceRefined(moved);
  return stats;
}

}  // namespace orbis::tracking
