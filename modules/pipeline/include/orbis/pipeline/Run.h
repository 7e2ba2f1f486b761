/** \file Run.h
 * `orbis run` on a stereo or monocular log, as a small composition of stages:
 * FrameSource (read, decode, rectify, features) -> SensorSync (GPS and IMU paired with frames as
 * the log streams) -> SlamSystem (tracker, local mapper, GPS assistance; the back-end and mapper
 * plug in as Atlas subscribers) -> Outputs (trajectories, frames.csv, map points, geo files,
 * summary.json). Frame poses are written relative to their reference keyframe's final pose, so
 * corrections by bundle adjustment reach every frame (as ORB-SLAM saves trajectories).
 */
#pragma once

#include <atomic>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "orbis/appearance/AppearanceParams.h"
#include "orbis/backend/Backend.h"
#include "orbis/mapping/MapBuilder.h"
#include "orbis/core/Params.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/features/StereoMatcher.h"
#include "orbis/gnss/Alignment.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/io/Sensors.h"
#include "orbis/pipeline/Localization.h"
#include "orbis/pipeline/SensorSync.h"
#include "orbis/tracking/Tracker.h"

namespace orbis::pipeline {

class SlamSystem;
class MapFile;

struct RunParams : core::ParamsBase<RunParams> {
  int max_frames = 0;        ///< 0 = all
  int skip_frames = 0;
  std::string vocabulary_file;  ///< "" = the shipped vocabulary, "none" = brute-force matching
  std::string missing_images = "skip";  ///< skip: a frame whose image file is missing is skipped; stop: the run ends there
  std::string section() const override { return "run"; }
  std::string description() const override { return "orbis run: which frames to process"; }
  void describe(core::ParamTable& t) override;
};

struct RunConfig {
  RunParams run;
  io::SensorParams sensors;
  features::OrbParams orb;
  features::StereoParams stereo;
  tracking::TrackingParams tracking;
  tracking::LocalMappingParams local_mapping;
  backend::BackendParams backend;
  backend::LoopClosingParams loop_closing;
  inertial::ImuParams imu;
  mapping::MappingParams mapping;
  mapping::CloudParams cloud;
  mapping::GridParams grid;
  mapping::OctomapParams octomap;
  gnss::GnssParams gnss;
  SyncParams sync;
  LocalizationParams localization;
  appearance::AppearanceParams appearance;
  std::string vocabulary_path;  ///< resolved from run.vocabulary_file; empty = none

  /** Every section run() reads; `shipped_vocabulary` replaces an empty vocabulary_file. */
  static RunConfig load(const core::IniDocument& doc, const std::string& shipped_vocabulary);
};

struct RunSummary {
  size_t frames = 0, tracked = 0, keyframes = 0, map_points = 0, losses = 0, maps = 1;
  size_t lost_frames = 0;                   ///< without a pose after the first tracked frame
  size_t frames_before_initialisation = 0;  ///< without a pose before it
  double median_ms = 0, p95_ms = 0, mean_ms = 0;
  nlohmann::json json;
  std::map<int, gnss::Alignment> alignments;  ///< each map's final SLAM-to-ENU alignment (GPS runs)
};

/** What a run does besides its outputs. */
struct RunOptions {
  /** `--save-map`: the map file (MapFile.h) written after the other outputs ("" = none). */
  std::string save_map;
  /** `orbis localize -m`: localise on this file's map instead of building one (null = map). */
  const MapFile* localize_on = nullptr;
  /** The first map id of the run's Atlas (agents of a multi-agent run get disjoint ranges). */
  int first_map_id = 0;
};

/** Runs the log; `stop` is polled between frames (Ctrl-C); outputs are written either way.
 * `progress(done, total)` is called after every frame. `threads` >= 1: reading, decoding and
 * feature extraction run on their own thread ahead of tracking, through a bounded queue of
 * 2 x threads frames (same results as sequential). `threads` >= 2: also local mapping on its own
 * thread (real-time mode: keyframes are skipped while the mapper is busy; not deterministic).
 * `attach(system)` runs once the SLAM system exists, before its first frame: where a back-end, a
 * mapper or a test subscribes to the Atlas's events or adds a constraint sink.
 *
 * `options.save_map` writes the map file after the outputs (also after an input error ends the
 * log early: the map of the frames before it). `options.localize_on` localises the log on a
 * saved map (Tracker's localisation mode; the vocabulary and the camera must be the map's, else
 * core::InputError before the first frame is tracked) and adds localization.csv and the
 * summary's "localization" (per-frame localised flag, success rate per segment). */
RunSummary run(const RunConfig& config, const std::string& rawlog, const std::string& out_dir,
               const std::atomic<bool>* stop = nullptr, const std::function<void(size_t, size_t)>& progress = {},
               int threads = 0, const std::function<void(SlamSystem&)>& attach = {}, const RunOptions& options = {});

}  // namespace orbis::pipeline
