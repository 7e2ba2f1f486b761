#include "orbis/pipeline/SlamSystem.h"

#include <chrono>
#include <cstdio>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Process.h"
#include "orbis/pipeline/MapFile.h"

#include "AppearanceAssist.h"
#include "GnssAssist.h"
#include "ImuAssist.h"

namespace orbis::pipeline {

SlamSystem::SlamSystem(const RunConfig& cfg, const Rectification& rect, const features::OrbExtractor& orb,
                       const features::Vocabulary* vocabulary, bool has_gps, int threads,
                       const std::function<void(SlamSystem&)>& attach, bool has_imu, const MapFile* localise_on,
                       int localisation_map, int first_map_id)
    : rect_(rect), atlas_(localise_on ? localise_on->firstMapId() : first_map_id), local_ba_priors_(atlas_), localise_on_(localise_on) {
  gnss::GnssParams gnss = cfg.gnss;
  bool geo_map = false;
  if (localise_on) {
    localise_on->loadInto(atlas_);
    if (!atlas_.hasMap(localisation_map))
      throw core::ConfigError("[localization] map = " + std::to_string(localisation_map) + ": " + localise_on->path() +
                              " has maps " + std::to_string(localise_on->firstMapId()) + " to " + std::to_string(atlas_.nextMapId() - 1));
    // GPS positions in the map's own ENU frame, through its saved alignment; without them the
    // log's GPS cannot say where the map is.
    auto a = localise_on->alignments().find(localisation_map);
    geo_map = localise_on->enuOrigin() && a != localise_on->alignments().end() && a->second.valid;
    if (geo_map) {
      char origin[96];
      std::snprintf(origin, sizeof origin, "%.10f %.10f %.4f", localise_on->enuOrigin()->x(), localise_on->enuOrigin()->y(),
                    localise_on->enuOrigin()->z());
      if (!gnss.origin.empty() && gnss.origin != origin)
        core::logWarn("[gnss] origin replaced by the map's ENU origin (" + std::string(origin) + ") for localisation");
      gnss.origin = origin;
    } else if (gnss.enabled) {
      if (has_gps)
        core::logInfo("localisation: map " + std::to_string(localisation_map) + " of " + localise_on->path() +
                      " is not geo-referenced: the log's GPS is not used");
      gnss.enabled = false;
    }
  }
  assist_ = std::make_unique<GnssAssist>(gnss, !rect.camera.monocular(), has_gps);
  assist_->setCamera(rect.T_vehicle_left, rect.R_rect_left);
  if (geo_map && gnss.enabled) assist_->adoptSaved(localise_on->alignments().at(localisation_map), localisation_map);
  hub_.add(&local_ba_priors_);
  assist_->setConstraintSink(&hub_);
  threaded_ = threads >= 2;
  // The IMU's gravity priors reach the sinks before the back-end handles the same keyframe.
  imu_ = std::make_unique<ImuAssist>(cfg.imu, rect, has_imu);
  if (imu_->active()) atlas_.subscribe([this](const map::Event& e) { imu_->onEvent(e, hub_); });
  if (cfg.backend.enabled && !localise_on) {
    backend::LoopClosingParams loops = cfg.loop_closing;
    if (!vocabulary) loops.enabled = false;  // loop candidates come from the bag-of-words database
    backend_ = std::make_unique<backend::Backend>(cfg.backend, loops, atlas_, rect.camera, orb, threaded_, has_gps && cfg.gnss.enabled,
                                                  cfg.tracking.far_disparity_weight);
    atlas_.subscribe([b = backend_.get()](const map::Event& e) { b->onEvent(e); });
    hub_.add(backend_.get());
  }
  // Dense maps: each stereo keyframe's cloud once it is announced (the dispatcher's thread in
  // real-time mode, off the tracker's).
  if (cfg.mapping.enabled && !rect.camera.monocular() && !localise_on) {
    mapper_ = std::make_unique<mapping::MapBuilder>(cfg.mapping, cfg.cloud, cfg.grid, cfg.octomap, rect.camera);
    atlas_.subscribe([m = mapper_.get()](const map::Event& e) { m->onEvent(e); });
  }
  // Appearance maps: recognised places become ENU priors of the back-end's graph (after it has
  // handled the same keyframe: a solve they ask for happens at the next keyframe).
  if (!cfg.appearance.map_file.empty()) {
    if (localise_on) throw core::ConfigError("[appearance] map_file: not used in localisation (orbis localize); clear it");
    if (!backend_) core::logWarn("[appearance] map_file with [backend] enabled = false: places are recognised and the run geo-tagged by the first alignment, but nothing corrects the trajectory");
    appearance_ = std::make_unique<AppearanceAssist>(cfg.appearance, atlas_, hub_, !rect.camera.monocular(), backend_.get());
    atlas_.subscribe([a = appearance_.get()](const map::Event& e) { a->onEvent(e); });
  }
  if (cfg.tracking.pose_source != "tracker" && localise_on)
    throw core::ConfigError("[tracking] pose_source = " + cfg.tracking.pose_source + ": not in localisation (orbis localize)");
  if (cfg.tracking.pose_source == "file") {
    auto poses = io::readTum(cfg.tracking.pose_file);
    if (poses.empty()) throw core::InputError(cfg.tracking.pose_file + ": no poses ([tracking] pose_file)");
    setPoseSource(std::move(poses), cfg.tracking.pose_file_max_dt_s, cfg.tracking.pose_file);
  }
  if (attach) attach(*this);
  tracker_ = std::make_unique<tracking::Tracker>(cfg.tracking, rect.camera, orb, vocabulary, cfg.local_mapping, &atlas_,
                                                 localise_on ? localisation_map : -1);
  if (threaded_) {
    atlas_.startDispatcher(64);
    tracker_->startConcurrentMapping(3);
  }
}

void SlamSystem::setPoseSource(io::Trajectory vehicle_poses, double max_dt_s, const std::string& what) {
  // External odometry: the vehicle's poses; the tracker gets the rectified left camera's.
  pose_source_ = std::move(vehicle_poses);
  pose_source_max_dt_s_ = max_dt_s;
  core::logInfo("pose source: " + what + " (" + std::to_string(pose_source_.size()) + " poses) instead of visual tracking");
}

SlamSystem::~SlamSystem() {
  try {
    finish();
  } catch (...) {  // reported by the caller's own finish(); a destructor must not throw
  }
}

FrameRecord SlamSystem::process(SyncedFrame&& s) {
  for (const auto& g : s.gps) assist_->addFix(g.fix, g.antenna_in_vehicle);
  if (appearance_ && !gps_frame_offered_ && assist_->policy().filter().hasOrigin()) {
    appearance_->offerGpsFrame(assist_->policy().filter().frame());
    gps_frame_offered_ = true;
  }
  if (backend_ && assist_->policy().antennaInCamera() != antenna_camera_) {
    antenna_camera_ = assist_->policy().antennaInCamera();
    backend_->setAntennaInCamera(antenna_camera_);
  }
  for (const auto& m : s.imu) {
    assist_->addImu(m);
    imu_->addImu(m);
  }
  const auto t0 = std::chrono::steady_clock::now();
  FrameRecord rec;
  rec.index = s.frame.index;
  rec.time_s = s.frame.time_s;
  rec.features = s.frame.features;
  rec.stereo = s.frame.stereo;
  rec.close_stereo = s.frame.close_stereo;
  rec.ms_extract = s.frame.ms_extract;
  rec.ms_stereo = s.frame.ms_stereo;
  if (imu_->waiting()) {  // [imu] wait_for_imu: no tracking before the first IMU sample
    rec.ms_total = rec.ms_extract + rec.ms_stereo;
    return rec;
  }
  // Sequential without [mapping] background: the keyframe's dense cloud is made while its events
  // are delivered (inside track() or the flush below); that time is the maps', not tracking's.
  const bool dense_inline = mapper_ && !threaded_ && !mapper_->background();
  const double dense_before = dense_inline ? mapper_->msTotal() : 0;
  tracking::FramePrior prior = assist_->prior(rec.time_s);
  imu_->fillPrior(rec.time_s, prior);
  if (!pose_source_.empty())
    if (const auto* p = io::nearestInTime(pose_source_, rec.time_s, pose_source_max_dt_s_)) prior.external_T_wc = p->pose * rect_.T_vehicle_rect();
  rec.result = tracker_->track(std::move(s.frame.frame), prior);
  reportTransitions(rec);
  imu_->frameDone(rec.time_s);
  assist_->update(rec.result, rec.time_s, atlas_, tracker_->currentMapId());
  // Sequential: every event of the frame has been delivered; a subscriber's error ends the run
  // here, at its frame (real-time: when the dispatcher stops).
  if (!threaded_) atlas_.flush();
  if (dense_inline) rec.ms_dense_maps = mapper_->msTotal() - dense_before;
  // Per-frame time: feature stages (measured by the producer) plus tracking and mapping.
  rec.ms_total = rec.ms_extract + rec.ms_stereo + std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  rec.rss_mb = core::residentMegabytes();
  return rec;
}

void SlamSystem::reportTransitions(const FrameRecord& rec) {
  // -v: one line per change of the tracker's state, not per frame.
  const auto& r = rec.result;
  char at[96];
  std::snprintf(at, sizeof(at), "frame %ld (t %.3f s)", rec.index, rec.time_s);
  if (r.map_index != last_map_ && r.has_pose) {
    const auto m = atlas_.read(r.map_index);
    core::logInfo(std::string(at) + ": map " + std::to_string(r.map_index) + (last_map_ < 0 ? " initialised" : " started after the loss") +
                  " with " + std::to_string(m->points().size()) + " points");
    last_map_ = r.map_index;
  } else if (r.relocalised) {
    core::logInfo(std::string(at) + ": relocalised" + (r.prior_relocalisation ? " near the GPS position" : "") + " (" +
                  std::to_string(r.inliers) + " inliers)");
  } else if (r.state != last_state_ && (r.state == tracking::TrackingState::Lost || r.state == tracking::TrackingState::RecentlyLost) &&
             last_state_ == tracking::TrackingState::Ok) {
    core::logInfo(std::string(at) + ": tracking lost (" + std::to_string(r.inliers) + " inliers)");
  }
  last_state_ = r.state;
}

void SlamSystem::finish() {
  if (finished_) return;
  finished_ = true;
  tracker_->finishMapping();
  if (threaded_) atlas_.stopDispatcher();
  atlas_.flush();
  if (backend_) {
    backend_->finish();  // its last corrections' events are delivered on this thread
    atlas_.flush();
  }
  if (mapper_) mapper_->finish();  // the last keyframe clouds; a worker's error is reported here
}

}  // namespace orbis::pipeline
