#include "GnssAssist.h"

#include <cmath>
#include <cstdio>

#include "orbis/core/Log.h"

namespace orbis::pipeline {

gnss::KeyFrames keyframeSamples(const tracking::Map& map) {
  gnss::KeyFrames out;
  out.reserve(map.keyframes().size());
  for (const auto& [id, kf] : map.keyframes()) out.push_back({id, kf.time_s, kf.T_cw, kf.bad, kf.has_position_prior});
  return out;
}

tracking::FramePrior GnssAssist::prior(double time_s) const {
  const gnss::PosePrior p = policy_.prior(time_s);
  tracking::FramePrior f;
  f.T_cw = p.T_cw;
  f.centre = p.centre;
  f.radius_m = p.radius_m;
  f.position_m = p.position_m;
  f.position_sigma_m = p.position_sigma_m;
  return f;
}

void GnssAssist::sendPriors(int map_id, const gnss::KeyFrames& keyframes, bool all) {
  if (!constraints_) return;
  std::vector<long> without_fix;
  const auto priors = policy_.keyframePriors(keyframes, all, without_fix);
  std::vector<map::PositionPrior> out;
  out.reserve(priors.size());
  for (const auto& p : priors) {
    map::PositionPrior q;
    q.keyframe = p.keyframe;
    q.position = p.position;
    q.lever_camera = p.lever_camera;
    q.sigma = p.sigma;
    out.push_back(q);
  }
  constraints_->removePositionPriors(map_id, without_fix);
  constraints_->addPositionPriors(map_id, out);
}

void GnssAssist::update(const tracking::TrackResult& r, double time_s, map::Atlas& atlas, int map_id) {
  gnss::FrameOutcome outcome;
  outcome.has_pose = r.has_pose;
  outcome.keyframe = r.keyframe;
  outcome.map_index = r.map_index;
  outcome.T_wc = r.T_wc;
  const auto step = policy_.frame(outcome, time_s);
  if (step == gnss::GpsSlamAssist::Step::Nothing) return;
  auto snapshot = [&] { return keyframeSamples(*atlas.read(map_id)); };
  gnss::KeyFrames keyframes = snapshot();
  if (step == gnss::GpsSlamAssist::Step::NewKeyFramePriors) {
    sendPriors(map_id, keyframes, false);
    return;
  }
  auto a = policy_.alignment(keyframes);
  core::logDebug("GPS alignment of map " + std::to_string(policy_.currentMap()) + " at " + std::to_string(keyframes.size()) +
                 " keyframes: " + a.status + " (" + std::to_string(a.inliers) + "/" + std::to_string(a.pairs) +
                 " inliers, rmse " + std::to_string(a.rmse_m) + " m, scale " + std::to_string(a.scale) + ")");
  if (const auto S = policy_.georeference(a, keyframes)) {
    // A whole-map correction; the tracker's last frame follows it on the next frame.
    const uint64_t generation = atlas.read(map_id)->generation();  // (the read lock ends here: apply() writes)
    atlas.apply(map::PoseCorrection::wholeMap(map_id, generation, *S, "gnss"));
    keyframes = snapshot();
    a = policy_.alignment(keyframes);  // now close to the identity
  }
  if (a.valid != last_valid_ || (a.valid && map_id != last_valid_map_)) {
    char line[256];
    std::snprintf(line, sizeof(line), "GPS alignment of map %d %s at %zu keyframes (%zu/%zu inliers, rmse %.2f m, scale %.4f)%s%s", map_id,
                  a.valid ? "valid" : "not valid", keyframes.size(), a.inliers, a.pairs, a.rmse_m, a.scale, a.valid ? "" : ": ",
                  a.valid ? "" : a.status.c_str());
    core::logInfo(line);
    last_valid_ = a.valid;
    last_valid_map_ = map_id;
  }
  policy_.adopt(a, keyframes);
  if (a.valid && policy_.bundleAdjustmentPriors()) sendPriors(map_id, keyframes, true);  // all of them, through the new alignment
}

nlohmann::json GnssAssist::json() const {
  const auto st = policy_.stats();
  const auto& params_ = policy_.params();
  const auto& filter_ = policy_.filter();
  const Eigen::Vector3d antenna_cam_ = policy_.antennaInCamera();
  nlohmann::json j = {{"enabled", params_.enabled},
                      {"fixes", filter_.total()},
                      {"accepted", filter_.accepted()},
                      {"rejected", filter_.rejected()},
                      {"reanchored", filter_.reanchored()},
                      {"frames_with_prior", st.frames_with_prior},
                      {"frames_with_gyro_attitude", st.frames_with_gyro_attitude},
                      {"gyro_samples", st.gyro_samples},
                      {"alignments", st.alignments},
                      {"bundle_adjustment_prior", policy_.bundleAdjustmentPriors()},
                      {"keyframes_with_prior", st.keyframes_with_prior},
                      {"map_transforms", st.map_transforms},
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
