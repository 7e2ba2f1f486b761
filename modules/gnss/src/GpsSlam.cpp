#include "orbis/gnss/GpsSlam.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

#include "orbis/core/Log.h"


namespace orbis::gnss {

GpsSlamAssist::GpsSlamAssist(const GnssParams& p, bool stereo, bool has_receiver)
    : params_(p), stereo_(stereo), has_receiver_(has_receiver), filter_(p), track_(p.max_interpolation_gap_s) {}

void GpsSlamAssist::addFix(const io::GpsFix& fix, const Eigen::Vector3d& antenna_in_vehicle) {
  if (antenna_in_vehicle != antenna_vehicle_) {
    antenna_vehicle_ = antenna_in_vehicle;
    if (camera_set_) setCamera(T_vehicle_left_, R_rect_left_);  // the lever arm follows the receiver's pose
  }
  if (auto e = filter_.add(fix)) track_.add(*e);
}

void GpsSlamAssist::setCamera(const Eigen::Isometry3d& T_vehicle_left, const Eigen::Matrix3d& R_rect_left) {
  T_vehicle_left_ = T_vehicle_left;
  R_rect_left_ = R_rect_left;
  camera_set_ = true;
  antenna_cam_ = R_rect_left * (T_vehicle_left.inverse() * antenna_vehicle_);
  R_cam_vehicle_ = R_rect_left * T_vehicle_left.linear().transpose();
}

void GpsSlamAssist::addImu(const inertial::ImuSample& sample) { gyro_.add(sample); }

AlignmentOptions GpsSlamAssist::options() const {
  AlignmentOptions o;
  o.with_scale = params_.alignment == "similarity" || (params_.alignment == "auto" && !stereo_);
  o.min_pairs = static_cast<size_t>(params_.align_min_pairs);
  o.min_spread_m = params_.align_min_spread_m;
  o.min_lateral_m = params_.align_min_lateral_m;
  o.inlier_m = params_.align_inlier_m;
  o.iterations = params_.align_ransac_iterations;
  return o;
}

void GpsSlamAssist::pairs(const KeyFrames& keyframes, std::vector<Eigen::Vector3d>& slam, std::vector<Eigen::Vector3d>& enu,
                          std::vector<double>* sigmas) const {
  for (const auto& kf : keyframes) {
    if (kf.bad) continue;
    const auto fix = track_.at(kf.time_s);
    if (!fix) continue;
    slam.push_back(kf.T_cw.inverse() * antenna_cam_);
    enu.push_back(fix->enu);
    if (sigmas) sigmas->push_back(fix->sigma_m);
  }
}

Alignment GpsSlamAssist::alignment(const KeyFrames& keyframes) const {
  std::vector<Eigen::Vector3d> slam, enu;
  std::vector<double> sigmas;
  pairs(keyframes, slam, enu, &sigmas);
  AlignmentOptions o = options();
  if (!sigmas.empty()) {
    // The rotation about a nearly straight path is known to about sigma / (lateral sqrt(n)) rad: a
    // bend within the fix noise does not fix it.
    std::nth_element(sigmas.begin(), sigmas.begin() + static_cast<long>(sigmas.size() / 2), sigmas.end());
    o.min_lateral_m = std::max(o.min_lateral_m, params_.align_min_lateral_sigmas * sigmas[sigmas.size() / 2] /
                                                    std::sqrt(static_cast<double>(sigmas.size())));
  }
  Alignment a = align(slam, enu, o);
  if (a.valid) {
    double sum = 0;
    for (size_t i = 0; i < slam.size(); ++i) sum += (a.toEnu(slam[i]) - enu[i]).squaredNorm();
    a.rmse_all_m = std::sqrt(sum / static_cast<double>(slam.size()));
  }
  return a;
}

std::optional<GpsSlamAssist::LineFit> GpsSlamAssist::lineFit(const KeyFrames& keyframes) const {
  std::vector<Eigen::Vector3d> slam, enu;
  pairs(keyframes, slam, enu);
  if (slam.size() < static_cast<size_t>(params_.align_min_pairs) || principalSpread(enu).x() < params_.align_min_spread_m)
    return std::nullopt;
  LineFit l;
  l.fit = umeyamaFit(slam, enu, options().with_scale);
  l.mean = Eigen::Vector3d::Zero();
  for (const auto& e : enu) l.mean += e;
  l.mean /= static_cast<double>(enu.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& e : enu) cov += (e - l.mean) * (e - l.mean).transpose();
  l.direction = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(2);
  return l;
}

std::optional<core::Sim3> GpsSlamAssist::georeference(const Alignment& a, const KeyFrames& keyframes) {
  if (stereo_ || !options().with_scale) return std::nullopt;
  constexpr double kScaleTolerance = 0.01;
  auto move = [&](const core::Sim3& S) {
    // The caller applies it to the map as a whole-map correction; the tracked frames kept here
    // move with it (as the tracker's last frame does on its next frame).
    for (auto& l : last_) l.T_wc = S.applyToPose(l.T_wc);
    ++map_transforms_;
    return S;
  };
  if (a.valid) {
    if (map_in_enu_ && std::abs(a.scale - 1.0) < kScaleTolerance) return std::nullopt;
    // The whole similarity: the SLAM world becomes the ENU frame (GPS-SLAM's geo-referenced map).
    map_in_enu_ = true;
    return move(core::Sim3(a.scale, a.R, a.t));
  }
  if (map_in_enu_) return std::nullopt;
  // A straight path leaves the rotation about it free, not the scale: fix the scale alone (about
  // the map's origin) from a least-squares similarity on all pairs, once the path is long enough.
  const auto line = lineFit(keyframes);
  if (!line) return std::nullopt;
  const Alignment& fit = line->fit;
  if (!(fit.scale > 0) || std::abs(fit.scale - 1.0) < kScaleTolerance) return std::nullopt;
  return move(core::Sim3(fit.scale, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()));
}

PosePrior GpsSlamAssist::prior(double t) const {
  PosePrior p;
  if (!active()) return p;
  const auto now = track_.at(t);
  if (now) {
    p.position_sigma_m = now->sigma_m;
    if (params_.init_scale_from_gps) p.position_m = now->enu;  // the antenna; for the scale of a monocular map's first baseline
  }
  if (saved_alignment_ && last_.empty() && now && alignment_.valid && params_.relocalisation_candidates) {
    // A saved map, nothing tracked yet: the fix's position only (the camera's attitude, and so
    // the lever arm's direction, is unknown: the radius covers the lever).
    p.centre = alignment_.toSlam(now->enu);
    p.radius_m = std::max(params_.relocalisation_min_radius_m,
                          (params_.relocalisation_radius_sigmas * now->sigma_m + std::max(alignment_.rmse_m, alignment_.rmse_all_m)) /
                                  alignment_.scale +
                              antenna_cam_.norm());
    ++frames_with_prior_;
    return p;
  }
  if (last_.empty() || !now) return p;
  const Tracked& last = last_.back();
  const auto then = track_.at(last.time_s);
  if (!then) return p;
  // The alignment, or while the path is still straight the provisional one, but only for a motion
  // along the line: the rotation about the line is unknown, which a displacement along it does not
  // feel.
  const Alignment* align = &alignment_;
  double extra_radius = 0;
  const bool trusted = alignment_.valid && alignment_.pairs > 0 &&
                       static_cast<double>(alignment_.inliers) >= params_.assist_min_inlier_ratio * static_cast<double>(alignment_.pairs);
  if (alignment_.valid && !trusted) return p;  // the map disagrees with GPS: no assistance
  if (!alignment_.valid) {
    if (!provisional_.valid) return p;
    const Eigen::Vector3d d = now->enu - then->enu, off_line = d - d.dot(line_direction_enu_) * line_direction_enu_;
    const Eigen::Vector3d from_path = now->enu - provisional_line_point_;
    const double lateral = std::max(off_line.norm(), (from_path - from_path.dot(line_direction_enu_) * line_direction_enu_).norm());
    if (lateral > std::max(3.0, 2.0 * now->sigma_m) + params_.align_min_lateral_m) return p;
    align = &provisional_;
    extra_radius = lateral;
  }
  // Attitude: from the gyro when the log has an IMU, else the last tracked rotation rate
  // carried forward (the motion model's).
  Eigen::Matrix3d R_wc = last.T_wc.linear();
  if (const auto dR = gyro_.rotation(last.time_s, t)) {
    R_wc = R_wc * R_cam_vehicle_ * *dR * R_cam_vehicle_.transpose();
    ++frames_with_gyro_;
  } else if (last_.size() == 2 && last.time_s > last_[0].time_s) {
    const Eigen::AngleAxisd step(last_[0].T_wc.linear().transpose() * last.T_wc.linear());
    const double rate = step.angle() / (last.time_s - last_[0].time_s);
    R_wc = R_wc * Eigen::AngleAxisd(rate * (t - last.time_s), step.axis()).toRotationMatrix();
  }
  // Position: the antenna moves by the GPS displacement, rotated into the SLAM frame.
  const Eigen::Vector3d antenna_then = last.T_wc * antenna_cam_;
  // The displacement from smoothed positions: white fix noise shrinks with the fixes averaged.
  const Eigen::Vector3d displacement = *smoothedEnu(t) - *smoothedEnu(last.time_s);
  const Eigen::Vector3d antenna_now = antenna_then + align->enuToSlamVector(displacement);
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.linear() = R_wc;
  T_wc.translation() = antenna_now - R_wc * antenna_cam_;
  if (params_.reference_keyframe_prior) p.T_cw = T_wc.inverse();
  if (params_.relocalisation_candidates) {
    // The absolute position (not the displacement) for candidates: valid after long losses too.
    const Eigen::Vector3d antenna_abs = align->toSlam(now->enu);
    p.centre = antenna_abs - R_wc * antenna_cam_;
    p.radius_m = std::max(params_.relocalisation_min_radius_m,
                          (params_.relocalisation_radius_sigmas * now->sigma_m + std::max(align->rmse_m, align->rmse_all_m) +
                           extra_radius) / align->scale);
  }
  ++frames_with_prior_;
  return p;
}

std::optional<Eigen::Vector3d> GpsSlamAssist::smoothedEnu(double t) const {
  const auto centre = track_.at(t);
  if (!centre) return std::nullopt;
  const double w = params_.prior_smoothing_s;
  if (w <= 0) return centre->enu;
  constexpr int kSamples = 11;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (int k = 0; k < kSamples; ++k) {
    // Symmetric pairs only, so that a window cut by an outage stays unbiased for steady motion.
    const double dt = w * (static_cast<double>(k) / (kSamples - 1) - 0.5);
    const auto a = track_.at(t + dt), b = track_.at(t - dt);
    if (!a || !b) continue;
    sum += a->enu + b->enu;
    n += 2;
  }
  return n ? sum / n : centre->enu;
}

bool GpsSlamAssist::bundleAdjustmentPriors() const {
  return params_.bundle_adjustment_prior == "on" || (params_.bundle_adjustment_prior == "auto" && !stereo_);
}

std::vector<KeyFramePrior> GpsSlamAssist::keyframePriors(const KeyFrames& keyframes, bool all, std::vector<long>& without_fix) {
  std::vector<KeyFramePrior> priors;
  if (!alignment_.valid) return priors;
  for (auto it = keyframes.rbegin(); it != keyframes.rend(); ++it) {
    const KeyFrameSample& kf = *it;
    if (kf.bad) continue;
    if (!all && kf.has_position_prior) break;  // the older ones have theirs
    const auto fix = track_.at(kf.time_s);
    if (!fix) {
      if (kf.has_position_prior) without_fix.push_back(kf.id);
      continue;
    }
    if (!kf.has_position_prior) ++keyframes_with_prior_;
    KeyFramePrior p;
    p.keyframe = kf.id;
    p.position = alignment_.toSlam(fix->enu);
    p.lever_camera = antenna_cam_ / alignment_.scale;
    p.sigma = fix->sigma_m / alignment_.scale;
    priors.push_back(p);
  }
  return priors;
}

GpsSlamAssist::Step GpsSlamAssist::frame(const FrameOutcome& r, double time_s) {
  if (!active()) return Step::Nothing;
  if (r.map_index != map_index_) {  // a new map has a new world frame
    map_index_ = r.map_index;
    alignment_ = {};
    last_.clear();
    keyframes_since_align_ = 0;
    map_in_enu_ = false;
  }
  if (!r.has_pose) return Step::Nothing;
  last_.push_back({time_s, r.T_wc});
  if (last_.size() > 2) last_.erase(last_.begin());
  gyro_.forgetBefore(last_.front().time_s);  // the prior integrates from the last tracked frame on
  if (r.keyframe && ++keyframes_since_align_ >= params_.align_every_keyframes) {
    keyframes_since_align_ = 0;
    return Step::Realign;
  }
  if (r.keyframe && bundleAdjustmentPriors()) return Step::NewKeyFramePriors;
  return Step::Nothing;
}

void GpsSlamAssist::adopt(const Alignment& a, const KeyFrames& keyframes) {
  provisional_ = {};
  if (!a.valid) {
    // Straight so far: the least-squares similarity still maps the line (and its scale).
    if (const auto line = lineFit(keyframes)) {
      provisional_ = line->fit;
      line_direction_enu_ = line->direction;
      provisional_line_point_ = line->mean;
    }
  }
  if (a.valid) {
    alignment_ = a;
    ++alignments_;
  } else if (!alignment_.valid) {
    alignment_.status = a.status;
  }
}

void GpsSlamAssist::adoptSaved(const Alignment& a, int map_index) {
  map_index_ = map_index;
  alignment_ = a;
  saved_alignment_ = a.valid;
  map_in_enu_ = true;
  last_.clear();
  keyframes_since_align_ = 0;
}

GpsSlamAssist::Stats GpsSlamAssist::stats() const {
  Stats s;
  s.frames_with_prior = frames_with_prior_;
  s.frames_with_gyro_attitude = frames_with_gyro_;
  s.gyro_samples = gyro_.added();
  s.alignments = alignments_;
  s.keyframes_with_prior = keyframes_with_prior_;
  s.map_transforms = map_transforms_;
  return s;
}

}  // namespace orbis::gnss
