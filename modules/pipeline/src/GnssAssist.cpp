#include "GnssAssist.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <Eigen/Eigenvalues>

#include "orbis/core/Log.h"
#include "orbis/io/GeoWriters.h"

namespace fs = std::filesystem;

namespace orbis::pipeline {

GnssAssist::GnssAssist(const gnss::GnssParams& p, bool stereo, bool has_receiver)
    : params_(p), stereo_(stereo), has_receiver_(has_receiver), filter_(p), track_(p.max_interpolation_gap_s) {}

void GnssAssist::addFix(const io::GpsFix& fix, const Eigen::Vector3d& antenna_in_vehicle) {
  if (antenna_in_vehicle != antenna_vehicle_) {
    antenna_vehicle_ = antenna_in_vehicle;
    if (camera_set_) setCamera(T_vehicle_left_, R_rect_left_);  // the lever arm follows the receiver's pose
  }
  if (auto e = filter_.add(fix)) track_.add(*e);
}

void GnssAssist::setCamera(const Eigen::Isometry3d& T_vehicle_left, const Eigen::Matrix3d& R_rect_left) {
  T_vehicle_left_ = T_vehicle_left;
  R_rect_left_ = R_rect_left;
  camera_set_ = true;
  antenna_cam_ = R_rect_left * (T_vehicle_left.inverse() * antenna_vehicle_);
  R_cam_vehicle_ = R_rect_left * T_vehicle_left.linear().transpose();
}

void GnssAssist::addImu(const inertial::ImuSample& sample) { gyro_.add(sample); }

gnss::AlignmentOptions GnssAssist::options() const {
  gnss::AlignmentOptions o;
  o.with_scale = params_.alignment == "similarity" || (params_.alignment == "auto" && !stereo_);
  o.min_pairs = static_cast<size_t>(params_.align_min_pairs);
  o.min_spread_m = params_.align_min_spread_m;
  o.min_lateral_m = params_.align_min_lateral_m;
  o.inlier_m = params_.align_inlier_m;
  o.iterations = params_.align_ransac_iterations;
  return o;
}

void GnssAssist::pairs(const tracking::Map& map, std::vector<Eigen::Vector3d>& slam, std::vector<Eigen::Vector3d>& enu,
                       std::vector<double>* sigmas) const {
  for (const auto& [id, kf] : map.keyframes()) {
    if (kf.bad) continue;
    const auto fix = track_.at(kf.time_s);
    if (!fix) continue;
    slam.push_back(kf.T_cw.inverse() * antenna_cam_);
    enu.push_back(fix->enu);
    if (sigmas) sigmas->push_back(fix->sigma_m);
  }
}

gnss::Alignment GnssAssist::alignMap(const tracking::Map& map) const {
  std::vector<Eigen::Vector3d> slam, enu;
  std::vector<double> sigmas;
  pairs(map, slam, enu, &sigmas);
  gnss::AlignmentOptions o = options();
  if (!sigmas.empty()) {
    // The rotation about a nearly straight path is known to about sigma / (lateral sqrt(n)) rad: a
    // bend within the fix noise does not fix it.
    std::nth_element(sigmas.begin(), sigmas.begin() + static_cast<long>(sigmas.size() / 2), sigmas.end());
    o.min_lateral_m = std::max(o.min_lateral_m, params_.align_min_lateral_sigmas * sigmas[sigmas.size() / 2] /
                                                    std::sqrt(static_cast<double>(sigmas.size())));
  }
  gnss::Alignment a = gnss::align(slam, enu, o);
  if (a.valid) {
    double sum = 0;
    for (size_t i = 0; i < slam.size(); ++i) sum += (a.toEnu(slam[i]) - enu[i]).squaredNorm();
    a.rmse_all_m = std::sqrt(sum / static_cast<double>(slam.size()));
  }
  return a;
}

std::optional<GnssAssist::LineFit> GnssAssist::lineFit(const tracking::Map& map) const {
  std::vector<Eigen::Vector3d> slam, enu;
  pairs(map, slam, enu);
  if (slam.size() < static_cast<size_t>(params_.align_min_pairs) || gnss::principalSpread(enu).x() < params_.align_min_spread_m)
    return std::nullopt;
  LineFit l;
  l.fit = gnss::umeyamaFit(slam, enu, options().with_scale);
  l.mean = Eigen::Vector3d::Zero();
  for (const auto& e : enu) l.mean += e;
  l.mean /= static_cast<double>(enu.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& e : enu) cov += (e - l.mean) * (e - l.mean).transpose();
  l.direction = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(2);
  return l;
}

bool GnssAssist::georeferenceMap(map::Atlas& atlas, int map_id, const gnss::Alignment& a) {
  if (stereo_ || !options().with_scale) return false;
  constexpr double kScaleTolerance = 0.01;
  auto move = [&](const core::Sim3& S) {
    // A whole-map correction; the tracker's last frame follows it on the next frame.
    const uint64_t generation = atlas.read(map_id)->generation();
    atlas.apply(map::PoseCorrection::wholeMap(map_id, generation, S, "gnss"));
    for (auto& l : last_) l.T_wc = S.applyToPose(l.T_wc);
    ++map_transforms_;
  };
  if (a.valid) {
    if (map_in_enu_ && std::abs(a.scale - 1.0) < kScaleTolerance) return false;
    // The whole similarity: the SLAM world becomes the ENU frame (GPS-SLAM's geo-referenced map).
    move(core::Sim3(a.scale, a.R, a.t));
    map_in_enu_ = true;
    return true;
  }
  if (map_in_enu_) return false;
  // A straight path leaves the rotation about it free, not the scale: fix the scale alone (about
  // the map's origin) from a least-squares similarity on all pairs, once the path is long enough.
  const auto line = lineFit(*atlas.read(map_id));
  if (!line) return false;
  const gnss::Alignment& fit = line->fit;
  if (!(fit.scale > 0) || std::abs(fit.scale - 1.0) < kScaleTolerance) return false;
  move(core::Sim3(fit.scale, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()));
  return true;
}

tracking::FramePrior GnssAssist::prior(double t) const {
  tracking::FramePrior p;
  if (!active()) return p;
  const auto now = track_.at(t);
  if (now) {
    p.position_sigma_m = now->sigma_m;
    if (params_.init_scale_from_gps) p.position_m = now->enu;  // the antenna; for the scale of a monocular map's first baseline
  }
  if (last_.empty() || !now) return p;
  const Tracked& last = last_.back();
  const auto then = track_.at(last.time_s);
  if (!then) return p;
  // The alignment, or while the path is still straight the provisional one, but only for a motion
  // along the line: the rotation about the line is unknown, which a displacement along it does not
  // feel.
  const gnss::Alignment* align = &alignment_;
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

std::optional<Eigen::Vector3d> GnssAssist::smoothedEnu(double t) const {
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

bool GnssAssist::bundleAdjustmentPriors() const {
  return params_.bundle_adjustment_prior == "on" || (params_.bundle_adjustment_prior == "auto" && !stereo_);
}

void GnssAssist::setPriors(map::Atlas& atlas, int map_id, bool all) {
  if (!alignment_.valid || !constraints_) return;
  std::vector<map::PositionPrior> priors;
  std::vector<long> without_fix;
  {
    auto map = atlas.read(map_id);
    for (auto it = map->keyframes().rbegin(); it != map->keyframes().rend(); ++it) {
      const tracking::KeyFrame& kf = it->second;
      if (kf.bad) continue;
      if (!all && kf.has_position_prior) break;  // the older ones have theirs
      const auto fix = track_.at(kf.time_s);
      if (!fix) {
        if (kf.has_position_prior) without_fix.push_back(kf.id);
        continue;
      }
      if (!kf.has_position_prior) ++keyframes_with_prior_;
      map::PositionPrior p;
      p.keyframe = kf.id;
      p.position = alignment_.toSlam(fix->enu);
      p.lever_camera = antenna_cam_ / alignment_.scale;
      p.sigma = fix->sigma_m / alignment_.scale;
      priors.push_back(p);
    }
  }
  constraints_->removePositionPriors(map_id, without_fix);
  constraints_->addPositionPriors(map_id, priors);
}

void GnssAssist::update(const tracking::TrackResult& r, double time_s, map::Atlas& atlas, int map_id) {
  if (!active()) return;
  if (r.map_index != map_index_) {  // a new map has a new world frame
    map_index_ = r.map_index;
    alignment_ = {};
    last_.clear();
    keyframes_since_align_ = 0;
    map_in_enu_ = false;
  }
  if (!r.has_pose) return;
  last_.push_back({time_s, r.T_wc});
  if (last_.size() > 2) last_.erase(last_.begin());
  gyro_.forgetBefore(last_.front().time_s);  // the prior integrates from the last tracked frame on
  if (r.keyframe && ++keyframes_since_align_ >= params_.align_every_keyframes) {
    keyframes_since_align_ = 0;
    auto a = alignMap(*atlas.read(map_id));
    core::logDebug("GPS alignment of map " + std::to_string(map_index_) + " at " + std::to_string(atlas.read(map_id)->keyframes().size()) +
                   " keyframes: " + a.status + " (" + std::to_string(a.inliers) + "/" + std::to_string(a.pairs) +
                   " inliers, rmse " + std::to_string(a.rmse_m) + " m, scale " + std::to_string(a.scale) + ")");
    if (georeferenceMap(atlas, map_id, a)) a = alignMap(*atlas.read(map_id));  // now close to the identity
    provisional_ = {};
    if (!a.valid) {
      // Straight so far: the least-squares similarity still maps the line (and its scale).
      if (const auto line = lineFit(*atlas.read(map_id))) {
        provisional_ = line->fit;
        line_direction_enu_ = line->direction;
        provisional_line_point_ = line->mean;
      }
    }
    if (a.valid) {
      alignment_ = a;
      ++alignments_;
      if (bundleAdjustmentPriors()) setPriors(atlas, map_id, true);  // all of them, through the new alignment
    } else if (!alignment_.valid) {
      alignment_.status = a.status;
    }
  } else if (r.keyframe && bundleAdjustmentPriors()) {
    setPriors(atlas, map_id, false);
  }
}

gnss::Alignment GnssAssist::writeGeo(const std::string& dir, const io::Trajectory& traj, const io::Trajectory& keyframes,
                                     const tracking::Map& map) const {
  const gnss::Alignment a = alignMap(map);
  if (!a.valid || !filter_.hasOrigin()) return a;
  auto convert = [&](const io::Trajectory& t) {
    std::vector<io::GeoPoint> out;
    for (const auto& s : t) {
      const Eigen::Vector3d llh = filter_.frame().toGeodetic(a.toEnu(s.pose.translation()));
      io::GeoPoint g;
      g.time_s = s.time_s;
      g.latitude_deg = llh.x();
      g.longitude_deg = llh.y();
      g.altitude_m = llh.z();
      out.push_back(g);
    }
    return out;
  };
  const auto frames = convert(traj), kfs = convert(keyframes);
  io::writeGeoCsv((fs::path(dir) / "trajectory_geo.csv").string(), frames);
  io::writeKml((fs::path(dir) / "trajectory.kml").string(), "orbis trajectory", frames);
  io::writeGeoJson((fs::path(dir) / "trajectory.geojson").string(), "orbis trajectory", frames);
  io::writeGeoCsv((fs::path(dir) / "keyframes_geo.csv").string(), kfs);
  return a;
}

nlohmann::json GnssAssist::json() const {
  nlohmann::json j = {{"enabled", params_.enabled},
                      {"fixes", filter_.total()},
                      {"accepted", filter_.accepted()},
                      {"rejected", filter_.rejected()},
                      {"reanchored", filter_.reanchored()},
                      {"frames_with_prior", frames_with_prior_},
                      {"frames_with_gyro_attitude", frames_with_gyro_},
                      {"gyro_samples", gyro_.added()},
                      {"alignments", alignments_},
                      {"bundle_adjustment_prior", bundleAdjustmentPriors()},
                      {"keyframes_with_prior", keyframes_with_prior_},
                      {"map_transforms", map_transforms_},
                      {"antenna_in_camera_m", {antenna_cam_.x(), antenna_cam_.y(), antenna_cam_.z()}}};
  if (filter_.hasOrigin())
    j["origin"] = {{"latitude_deg", filter_.frame().originLatitudeDeg()},
                   {"longitude_deg", filter_.frame().originLongitudeDeg()},
                   {"altitude_m", filter_.frame().originAltitudeM()}};
  return j;
}

nlohmann::json alignmentJson(const gnss::Alignment& a) {
  nlohmann::json j = {{"valid", a.valid}, {"status", a.status}, {"pairs", a.pairs}, {"inliers", a.inliers},
                      {"spread_m", a.spread_m}, {"lateral_m", a.lateral_m}};
  if (a.valid) {
    j["rmse_m"] = a.rmse_m;
    j["rmse_horizontal_m"] = a.rmse_horizontal_m;
    j["rmse_all_pairs_m"] = a.rmse_all_m;
    j["scale"] = a.scale;
    const Eigen::Vector3d fwd = a.R * Eigen::Vector3d::UnitZ();  // camera forward of the SLAM origin
    j["initial_heading_deg"] = std::atan2(fwd.x(), fwd.y()) * 180 / M_PI;
    j["translation_m"] = {a.t.x(), a.t.y(), a.t.z()};
  }
  return j;
}

}  // namespace orbis::pipeline
