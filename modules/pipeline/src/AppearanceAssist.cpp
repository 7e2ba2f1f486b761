#include "AppearanceAssist.h"

#include <chrono>
#include <cstdio>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Stats.h"

namespace orbis::pipeline {

using core::msSince;

AppearanceAssist::AppearanceAssist(const appearance::AppearanceParams& params, map::Atlas& atlas, map::ConstraintSink& sink,
                                   bool metric, const backend::Backend* backend)
    : params_(params), atlas_(atlas), sink_(sink), metric_(metric), backend_(backend), map_(appearance::AppearanceMap::read(params.map_file)) {
  if (map_.size() == 0) throw core::InputError(params.map_file + ": the appearance map has no entries");
  if (map_.descriptor().type == "onnx") {
    // The run's model file when it names one (the map's own path may be another machine's);
    // loaded and checked against the map's fingerprint now, before any frame.
    if (!params.onnx_file.empty()) map_.setOnnxFile(params.onnx_file);
    try {
      appearance::resolveDescriptor(map_.descriptor());
    } catch (const core::Error& e) {
      throw core::ConfigError(params.map_file + ": " + e.what());
    }
  }
  if (!(map_.descriptor() == params.spec()))
    core::logInfo("[appearance] " + params.map_file + " was built with " + map_.descriptor().text() +
                  "; its descriptor is used (the [appearance] descriptor keys apply to new maps)");
  recognizer_ = std::make_unique<appearance::PlaceRecognizer>(map_, params.recognizer());
  frame_.emplace(map_.originLatitudeDeg(), map_.originLongitudeDeg(), map_.originAltitudeM());
  for (const auto& e : map_.entries()) enu_.push_back(e.enu);
  core::logInfo("appearance map " + params.map_file + ": " + std::to_string(map_.size()) + " places, " + map_.descriptor().text() +
                ", " + params.method + " place recognition");
}

void AppearanceAssist::offerGpsFrame(const io::LocalEnuFrame& frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (frame_fixed_) {
    core::logWarn("appearance: the GPS's first fix came after the appearance alignment; the appearance terms stay in the map's frame (set [gnss] origin to the map's origin to share one)");
    return;
  }
  gps_frame_ = frame;
}

void AppearanceAssist::chooseFrame() {  // (mutex_ held)
  if (frame_fixed_) return;
  frame_fixed_ = true;
  if (!gps_frame_) return;
  // The log's GPS has an origin: the appearance terms go into its ENU frame, beside the fixes.
  frame_ = gps_frame_;
  gps_frame_chosen_ = true;
  for (size_t i = 0; i < enu_.size(); ++i) {
    const auto& e = map_.entries()[i];
    enu_[i] = frame_->toEnu(e.latitude_deg, e.longitude_deg, e.altitude_m);
  }
}

bool AppearanceAssist::initialised(int map) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = runs_.find(map);
  return it != runs_.end() && it->second.initialised;
}

std::map<int, core::Sim3> AppearanceAssist::alignments() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::map<int, core::Sim3> out;
  for (const auto& [m, r] : runs_)
    if (r.initialised) out[m] = r.alignment;
  return out;
}

Eigen::Vector3d AppearanceAssist::placeEnu(const appearance::Recognition& r) const {
  const Eigen::Vector3d m = entryEnu(r.match);
  if (params_.blend_radius_m <= 0 || r.combination.size() < 2) return m;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double w = 0;
  for (const auto& [entry, x] : r.combination) {
    const Eigen::Vector3d p = entryEnu(entry);
    if ((p - m).norm() > params_.blend_radius_m) continue;
    sum += x * p;
    w += x;
  }
  return w > 0 ? Eigen::Vector3d(sum / w) : m;
}

map::EnuPrior AppearanceAssist::prior(const Place& p) const {
  map::EnuPrior q;
  q.keyframe = p.keyframe;
  q.enu = placeEnu(p.rec);
  q.score = p.rec.score;
  q.entry = p.rec.match;
  q.sigma_m = params_.prior_sigma_m / std::sqrt(std::max(1e-6, params_.lambda_1 * p.rec.score));
  return q;
}

void AppearanceAssist::onEvent(const map::Event& e) {
  if (e.kind != map::EventKind::KeyFrameInserted || e.keyframes.empty() || e.left.empty()) return;
  Place p;
  p.keyframe = e.keyframes.front().id;
  p.map = e.map;
  p.time_s = e.keyframes.front().time_s;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<Eigen::VectorXf> y = map_.describeTurned(e.left, params_.query_rotations);
  p.ms_descriptor = msSince(t0);
  p.rec = recognizer_->query(y);
  std::lock_guard<std::mutex> lock(mutex_);
  MapRun& run = runs_[e.map];
  if (p.rec.match < 0 || p.rec.score < params_.min_score) {
    p.use = "low score";
    places_.push_back(p);
    return;
  }
  if (!run.initialised) {
    p.use = "waiting";
    places_.push_back(p);
    run.candidates.push_back(places_.size() - 1);
    // An attempt at tau_k recognitions, then after every 5 more.
    if (static_cast<int>(run.candidates.size()) >= params_.init_min_matches && run.candidates.size() >= run.last_attempt + 5)
      tryInitialise(e.map, run);
    return;
  }
  // Initialised: a term where the recognised image lies near the keyframe's aligned position,
  // through the alignment of the last terms (it follows the drift; the graph's is only as recent
  // as its last solve).
  core::Sim3 A = run.alignment;
  if (run.recent.size() >= 10) {
    std::vector<Eigen::Vector3d> src, dst;
    for (const auto& [s, d] : run.recent) src.push_back(s), dst.push_back(d);
    const core::Sim3 local = core::umeyama(src, dst, !metric_ || params_.estimate_scale);
    if (local.R.allFinite() && local.t.allFinite() && std::isfinite(local.scale) && local.scale > 0) A = local;
  }
  const Eigen::Vector3d centre = e.keyframes.front().T_cw.inverse().translation();
  p.residual_m = (A.apply(centre) - placeEnu(p.rec)).norm();
  if (p.residual_m > params_.gate_m) {
    p.use = "gated";
    places_.push_back(p);
    return;
  }
  p.use = "prior";
  places_.push_back(p);
  run.recent.push_back({centre, placeEnu(p.rec)});
  while (run.recent.size() > 50) run.recent.pop_front();
  map::EnuPriorBatch batch;
  batch.priors.push_back(prior(p));
  batch.odometry_weight = params_.lambda_2;
  batch.alignment_scale = params_.estimate_scale;
  if (params_.optimise_every_keyframes > 0 && ++run.pending >= params_.optimise_every_keyframes) {
    batch.solve = true;
    run.pending = 0;
  }
  sink_.addEnuPriors(e.map, batch);
}

void AppearanceAssist::tryInitialise(int map_id, MapRun& run) {
  run.last_attempt = run.candidates.size();
  chooseFrame();
  std::vector<appearance::PlaceCorrespondence> pairs;
  std::vector<size_t> used;
  {
    // The keyframes' poses now (local BA and corrections moved them since their query).
    auto reader = atlas_.read(map_id);
    for (size_t i : run.candidates) {
      const Place& p = places_[i];
      if (!reader->hasKeyFrame(p.keyframe) || reader->keyframe(p.keyframe).bad) continue;
      appearance::PlaceCorrespondence c;
      c.keyframe = p.keyframe;
      c.slam = reader->keyFramePose(p.keyframe).inverse().translation();
      c.enu = placeEnu(p.rec);
      c.score = p.rec.score;
      pairs.push_back(c);
      used.push_back(i);
    }
  }
  const appearance::AlignmentResult r = appearance::initialiseAlignment(pairs, params_.alignment());
  nlohmann::json attempt = {{"at_keyframe", places_[run.candidates.back()].keyframe},
                            {"pairs", r.pairs},
                            {"inliers", r.inliers},
                            {"singular_ratio", r.singular_ratio},
                            {"rival_weight", r.rival_weight},
                            {"inlier_weight", r.inlier_weight},
                            {"accepted", r.accepted},
                            {"reason", r.reason}};
  core::logInfo("appearance alignment of map " + std::to_string(map_id) + ": " + r.reason);
  if (!r.accepted) {
    run.attempts.push_back(attempt);
    return;
  }
  core::Sim3 S = r.world_to_enu;
  if (metric_ && !params_.estimate_scale) {
    // A stereo map taken as metric: the alignment is rigid (the graph holds its scale).
    std::vector<Eigen::Vector3d> src, dst;
    for (size_t k = 0; k < pairs.size(); ++k)
      if (r.inlier[k]) src.push_back(pairs[k].slam), dst.push_back(pairs[k].enu);
    S = core::umeyama(src, dst, false);
  }
  attempt["scale"] = r.world_to_enu.scale;
  attempt["rmse_m"] = r.rmse_m;
  run.attempts.push_back(attempt);
  run.initialised = true;
  run.alignment = S;
  map::EnuPriorBatch batch;
  batch.alignment_guess = S;
  batch.alignment_scale = params_.estimate_scale;
  batch.solve = params_.optimise_every_keyframes > 0;
  batch.odometry_weight = params_.lambda_2;
  for (size_t k = 0; k < pairs.size(); ++k) {
    Place& p = places_[used[k]];
    p.residual_m = (S.apply(pairs[k].slam) - pairs[k].enu).norm();
    if (!r.inlier[k]) {
      p.use = "init outlier";
      continue;
    }
    p.use = "prior";
    batch.priors.push_back(prior(p));
    run.recent.push_back({pairs[k].slam, pairs[k].enu});
  }
  while (run.recent.size() > 50) run.recent.pop_front();
  sink_.addEnuPriors(map_id, batch);
}

void AppearanceAssist::writePlaces(const std::string& path) const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::ofstream f(path);
  f << "keyframe,map,time_s,entry,image,score,similarity,cosine,coefficient,cosine_top1,l1_iterations,ms_descriptor,ms_query,use,"
       "residual_m,place_east_m,place_north_m,place_up_m,combined_images\n";
  char line[512];
  for (const auto& p : places_) {
    const bool m = p.rec.match >= 0;
    const Eigen::Vector3d q = m ? placeEnu(p.rec) : Eigen::Vector3d::Constant(std::nan(""));
    std::snprintf(line, sizeof(line), "%ld,%d,%.6f,%d,%s,%.4f,%.4f,%.4f,%.4f,%d,%d,%.3f,%.3f,%s,%.3f,%.3f,%.3f,%.3f,%zu\n", p.keyframe, p.map,
                  p.time_s, p.rec.match, m ? map_.entries()[static_cast<size_t>(p.rec.match)].image.c_str() : "", p.rec.score,
                  p.rec.similarity, p.rec.cosine, p.rec.coefficient, p.rec.cosine_top1, p.rec.iterations, p.ms_descriptor, p.rec.ms,
                  p.use.c_str(), p.residual_m, q.x(), q.y(), q.z(), p.rec.combination.size());
    f << line;
  }
}

nlohmann::json AppearanceAssist::json(const backend::Backend* backend) const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<double> desc, query;
  size_t recognised = 0, priors = 0, gated = 0;
  for (const auto& p : places_) {
    desc.push_back(p.ms_descriptor);
    query.push_back(p.rec.ms);
    recognised += p.use != "low score";
    priors += p.use == "prior";
    gated += p.use == "gated";
  }
  auto stats = [](const std::vector<double>& v) {
    double total = 0;
    for (double x : v) total += x;
    return nlohmann::json{{"total", total}, {"mean", v.empty() ? 0.0 : total / static_cast<double>(v.size())},
                          {"median", core::percentile(v, 0.5)}, {"p95", core::percentile(v, 0.95)}};
  };
  nlohmann::json maps = nlohmann::json::object();
  for (const auto& [m, r] : runs_) {
    nlohmann::json j = {{"initialised", r.initialised}, {"attempts", r.attempts}};
    if (r.initialised) {
      const Eigen::Quaterniond q(r.alignment.R);
      j["alignment"] = {{"scale", r.alignment.scale},
                        {"t", {r.alignment.t.x(), r.alignment.t.y(), r.alignment.t.z()}},
                        {"q_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
    }
    maps[std::to_string(m)] = j;
  }
  return {{"map_file", params_.map_file},
          {"entries", map_.size()},
          {"descriptor", map_.descriptor().text()},
          {"descriptor_dims", map_.dims()},
          {"method", params_.method},
          {"geo_frame", gps_frame_chosen_ ? "gps" : "appearance map"},
          {"queries", places_.size()},
          {"recognised", recognised},
          {"priors", priors},
          {"gated", gated},
          {"maps", maps},
          {"timing_ms", {{"descriptor", stats(desc)}, {"l1", stats(query)}, {"position_graph", backend ? backend->msEnuSolves() : 0.0}}}};
}

}  // namespace orbis::pipeline
