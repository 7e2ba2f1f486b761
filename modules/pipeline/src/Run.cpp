#include "orbis/pipeline/Run.h"

#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/obs/CObservationStereoImages.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <exception>
#include <map>
#include <optional>
#include <thread>
#include <tuple>
#include <utility>

#include "orbis/core/Log.h"
#include "GnssAssist.h"
#include "orbis/pipeline/FrameSource.h"
#include "orbis/pipeline/LogSession.h"
#include "orbis/pipeline/MapFile.h"
#include "orbis/pipeline/Outputs.h"
#include "orbis/pipeline/SlamSystem.h"
#include "orbis/core/BoundedQueue.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Gps.h"
#include "orbis/io/PoseConversions.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;

namespace orbis::pipeline {

void RunParams::describe(core::ParamTable& t) {
  t.add("max_frames", max_frames, "stop after this many stereo frames (0 = all)").min(0);
  t.add("skip_frames", skip_frames, "skip this many stereo frames at the start").min(0);
  t.add("vocabulary_file", vocabulary_file, "bag-of-words vocabulary (empty: the shipped one; none: brute-force matching, no triangulation)");
  t.add("missing_images", missing_images,
        "a stereo or camera frame whose image file is missing: skip (a warning, the frame is left out and counted in "
        "summary.json) or stop (the run ends there, with the results of the frames before it)")
      .oneOf({"skip", "stop"});
}

RunConfig RunConfig::load(const core::IniDocument& doc, const std::string& shipped_vocabulary) {
  RunConfig c;
  c.run.loadAndValidate(doc);
  c.sensors.loadAndValidate(doc);
  c.orb.loadAndValidate(doc);
  c.stereo.loadAndValidate(doc);
  c.tracking.loadAndValidate(doc);
  c.local_mapping.loadAndValidate(doc);
  c.backend.loadAndValidate(doc);
  c.loop_closing.loadAndValidate(doc);
  c.imu.loadAndValidate(doc);
  c.mapping.loadAndValidate(doc);
  c.cloud.loadAndValidate(doc);
  c.grid.loadAndValidate(doc);
  c.octomap.loadAndValidate(doc);
  c.gnss.loadAndValidate(doc);
  c.sync.loadAndValidate(doc);
  c.localization.loadAndValidate(doc);
  c.appearance.loadAndValidate(doc);
  c.vocabulary_path = c.run.vocabulary_file.empty() ? shipped_vocabulary
                      : c.run.vocabulary_file == "none" ? std::string()
                                                        : c.run.vocabulary_file;
  return c;
}

struct FrameItem {
  SyncedFrame frame;
  Rectification rect;  ///< with the first frame
  std::string error;   ///< the producer's InputError, reported after the frames before it
};

struct LogSession::Impl {
  const RunConfig& cfg;
  std::string rawlog, out_dir;
  int threads = 0;
  std::function<void(SlamSystem&)> attach;
  RunOptions options;
  const std::atomic<bool>* stop = nullptr;
  const MapFile* saved = nullptr;

  std::vector<io::LabelInfo> labels;
  io::SensorRoles roles;
  /** [tracking] pose_source = odometry: the vehicle's poses from the log's CObservationOdometry
   * of each label (planar x, y, yaw; z = 0), read by the label scan. */
  std::map<std::string, io::Trajectory> odometry_of_label;
  std::map<std::string, std::string> odometry_error_of_label;  ///< each label's first bad observation (non-finite, time backwards)
  SourceOptions so;
  size_t total = 0;
  bool gps_assisted = false;
  features::Vocabulary vocabulary;
  std::unique_ptr<features::OrbExtractor> orb;
  std::unique_ptr<features::StereoMatcher> stereo;
  std::unique_ptr<LiveOutputs> live;
  std::unique_ptr<SlamSystem> system;
  std::vector<FrameRecord> records;
  std::string error;
  std::chrono::steady_clock::time_point start;
  std::atomic<bool> cancel{false};
  SkippedFrames skipped;  // written by the producer, read after it ended
  bool outputs_written = false, slam_ended = false, ended = false;
  RunSummary summary;  ///< what finish() wrote

  // Interleaved reading.
  std::unique_ptr<core::BoundedQueue<FrameItem>> queue;
  std::thread producer;
  std::exception_ptr producer_error;
  std::optional<FrameItem> head;

  Impl(const RunConfig& c, const std::string& log, const std::string& out, int t, const std::function<void(SlamSystem&)>& a,
       const RunOptions& o, const std::atomic<bool>* s)
      : cfg(c), rawlog(log), out_dir(out), threads(t), attach(a), options(o), stop(s), saved(o.localize_on) {
    open();
  }
  ~Impl() { stopReading(); }

  void open();
  void produce(const std::function<bool(FrameItem&&)>& emit);
  void collectOdometry(const mrpt::obs::CObservationOdometry& odo, size_t object_index);
  bool consume(FrameItem&& it);
  void startReading(size_t capacity) {
    queue = std::make_unique<core::BoundedQueue<FrameItem>>(capacity);
    producer = std::thread([this] {
      try {
        produce([this](FrameItem&& p) { return queue->push(std::move(p)); });
      } catch (...) {  // not an InputError: rethrown by stopReading(), after the thread has ended
        producer_error = std::current_exception();
      }
      queue->close();
    });
  }
  void stopReading() {
    if (!queue) return;
    cancel = true;
    queue->close();
    if (producer.joinable()) producer.join();
  }
  void endSlam() {
    if (slam_ended) return;
    slam_ended = true;
    stopReading();
    if (producer_error) std::rethrow_exception(std::exchange(producer_error, nullptr));
    if (system) system->finish();
  }
  RunSummary finish();
};

void LogSession::Impl::collectOdometry(const mrpt::obs::CObservationOdometry& odo, size_t object_index) {
  io::Trajectory& t = odometry_of_label[odo.sensorLabel];
  const double time_s = io::toUnixSeconds(odo.timestamp);
  const double x = odo.odometry.x(), y = odo.odometry.y(), yaw = odo.odometry.phi();
  const std::string where = rawlog + ": object " + std::to_string(object_index) + " (CObservationOdometry '" + odo.sensorLabel + "')";
  std::string& error = odometry_error_of_label[odo.sensorLabel];
  if (!std::isfinite(time_s) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(yaw)) {
    if (error.empty()) error = where + ": a non-finite time or pose";
    return;
  }
  if (!t.empty() && time_s <= t.back().time_s) {
    if (error.empty())
      error = where + ": its time " + std::to_string(time_s) + " is not after the previous one's (" + std::to_string(t.back().time_s) + ")";
    return;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0);
  t.push_back({time_s, T});
}

void LogSession::Impl::open() {
  if (saved && !options.save_map.empty()) throw core::ConfigError("--save-map: a localisation run adds nothing to the map it localises on");
  // The label scan: sensor roles and the frame count for progress (no data is kept).
  {
    io::RawlogReader scan(rawlog);
    io::RawlogItem item;
    std::map<std::string, size_t> index;
    try {
      while (scan.next(item)) {
        if (!item.observation) continue;
        auto [it, inserted] = index.emplace(item.observation->sensorLabel, labels.size());
        if (inserted) labels.push_back({item.observation->sensorLabel, item.observation->GetRuntimeClass()->className, 0});
        labels[it->second].count++;
        if (cfg.tracking.pose_source == "odometry")
          if (auto odo = std::dynamic_pointer_cast<mrpt::obs::CObservationOdometry>(item.observation)) collectOdometry(*odo, item.object_index);
      }
    } catch (const io::RawlogError&) {
      // Reported again by the main pass, after the frames before it are processed; when not one
      // observation could be read there is nothing to process, and the read error is the news.
      if (labels.empty()) throw;
    }
  }
  roles = [&] {
    try {
      return io::resolveRoles(cfg.sensors, labels);
    } catch (const core::InputError& e) {
      throw core::InputError(rawlog + ": " + e.what());
    }
  }();
  // A stereo camera when the log has one (or [sensors] stereo names it); else a monocular one.
  if (cfg.sensors.pairedStereo()) {
    // A stereo pair recorded as two cameras: both labels must be CObservationImage of the log.
    std::vector<std::string> all;
    for (const auto& l : labels) all.push_back(l.label);
    for (const auto& pair : {std::pair{"stereo_left", &cfg.sensors.stereo_left}, std::pair{"stereo_right", &cfg.sensors.stereo_right}}) {
      const char* key = pair.first;
      const std::string* want = pair.second;  // (not a structured binding: a lambda captures it)
      const auto it = std::find_if(labels.begin(), labels.end(), [want](const io::LabelInfo& l) { return l.label == *want; });
      if (it == labels.end())
        throw core::InputError(rawlog + ": [sensors] " + key + " = " + *want + ": no such sensor label in the log" + core::didYouMean(*want, all));
      if (io::roleOfClass(it->class_name) != "camera")
        throw core::InputError(rawlog + ": [sensors] " + key + " = " + *want + ": that label is a " + it->class_name +
                               ", not a camera image (CObservationImage)");
    }
    so.camera_label = cfg.sensors.stereo_left;
    so.right_label = cfg.sensors.stereo_right;
    so.pair_tolerance_s = 1e-3 * cfg.sensors.stereo_pair_tolerance_ms;
  } else {
    so.camera_label = roles.labelFor("stereo");
    so.monocular = so.camera_label.empty() && !roles.labelFor("camera").empty();
    if (so.monocular) so.camera_label = roles.labelFor("camera");
  }
  if (const auto& file = cfg.sensors.calibration_file; !file.empty()) {
    if (so.monocular)
      so.mono_calibration = io::loadCameraCalibration(file, cfg.sensors.calibration_prefix);
    else
      so.stereo_calibration = io::loadStereoCalibration(file, cfg.sensors.calibration_prefix);
  }
  if (so.camera_label.empty())
    throw core::InputError(rawlog + ": no camera found: no stereo camera (CObservationStereoImages) or monocular camera "
                           "(CObservationImage), or several of one kind: set [sensors] stereo or camera");
  if (so.monocular && cfg.vocabulary_path.empty())
    throw core::ConfigError("[run] vocabulary_file = none: monocular tracking needs the vocabulary (its only new points come "
                            "from triangulation, which matches by bag of words)");
  if (cfg.tracking.pose_source == "odometry") {
    const std::string label = roles.labelFor("odometry");
    if (label.empty()) {
      std::string found;
      for (const auto& [l, t] : odometry_of_label) found += (found.empty() ? "" : ", ") + l;
      throw core::InputError(rawlog + ": [tracking] pose_source = odometry: " +
                             (found.empty() ? std::string("the log has no CObservationOdometry") : "several odometry labels (" + found + "): set [sensors] odometry"));
    }
    if (const std::string& e = odometry_error_of_label[label]; !e.empty()) throw core::InputError(e + " ([tracking] pose_source = odometry)");
    if (odometry_of_label[label].size() < 2) throw core::InputError(rawlog + ": [tracking] pose_source = odometry: fewer than two odometry poses of " + label);
    core::logInfo(rawlog + ": pose source: " + std::to_string(odometry_of_label[label].size()) + " odometry poses of " + label);
  }
  so.gps_label = roles.labelFor("gps");
  so.imu_label = roles.labelFor("imu");
  so.skip_frames = cfg.run.skip_frames;
  so.max_frames = cfg.run.max_frames;
  so.skip_missing_images = cfg.run.missing_images == "skip";
  for (const auto& l : labels)
    if (l.label == so.camera_label) total = l.count;
  core::logInfo(rawlog + ": " + std::to_string(total) + " " + (so.monocular ? "monocular" : "stereo") + " frames of " + so.camera_label +
                (so.right_label.empty() ? "" : " + " + so.right_label + " (paired by time)") +
                (so.gps_label.empty() ? ", no GPS" : ", GPS " + so.gps_label) + (so.imu_label.empty() ? ", no IMU" : ", IMU " + so.imu_label));
  for (const auto& n : roles.notes) core::logDebug("sensors: " + n);
  if (!cfg.sensors.calibration_file.empty()) core::logInfo("calibration from " + cfg.sensors.calibration_file);
  gps_assisted = !so.gps_label.empty() && cfg.gnss.enabled;
  const double gps_window_s = 0.5 * cfg.gnss.prior_smoothing_s + cfg.gnss.max_interpolation_gap_s;
  if (gps_assisted && cfg.sync.lookahead_s < gps_window_s)
    core::logWarn("[sync] lookahead_s = " + std::to_string(cfg.sync.lookahead_s) + " s is shorter than the GPS window of " +
                     std::to_string(gps_window_s) + " s ([gnss] prior_smoothing_s / 2 + max_interpolation_gap_s): GPS priors "
                     "will see fewer fixes than an offline pass");

  if (!cfg.vocabulary_path.empty()) vocabulary = features::Vocabulary::load(cfg.vocabulary_path);
  if (saved) {
    saved->checkVocabulary(vocabulary.empty() ? nullptr : &vocabulary, cfg.vocabulary_path);
    if (saved->monocular() != so.monocular)
      throw core::InputError(saved->path() + ": a " + std::string(saved->monocular() ? "monocular" : "stereo") + " map cannot localise the " +
                             (so.monocular ? "monocular" : "stereo") + " camera of " + rawlog);
  }
  orb = std::make_unique<features::OrbExtractor>(cfg.orb);
  stereo = std::make_unique<features::StereoMatcher>(cfg.stereo, *orb);
  live = std::make_unique<LiveOutputs>(out_dir);
  start = std::chrono::steady_clock::now();
}

// Producer: the frame source and the synchroniser (reading, decoding, rectifying, features, GPS
// and IMU pairing). Consumer: the SLAM system. Sequential mode runs them alternately on this
// thread; threaded mode runs the producer on its own thread with a bounded queue between them.
// Frames do not depend on tracking, so both modes give identical inputs to the tracker.
void LogSession::Impl::produce(const std::function<bool(FrameItem&&)>& emit) {
  FrameSource source(rawlog, so, *orb, *stereo);
  struct KeepSkipped {  // on every way out of the producer
    const FrameSource& source;
    SkippedFrames& out;
    ~KeepSkipped() { out = source.skipped(); }
  } keep{source, skipped};
  // Without GPS assistance nothing needs the fixes after a frame: hold frames only for the
  // log's disorder (IMU samples up to the frame), not for the GPS lookahead (memory: frames
  // carry their images).
  SyncParams sync_params = cfg.sync;
  if (!gps_assisted) sync_params.lookahead_s = 0;
  SensorSync sync(sync_params, cfg.gnss);
  bool go_on = true;
  auto flush = [&](bool end) {
    for (auto& f : sync.release(end)) {
      if (!go_on) return;
      FrameItem it;
      if (f.frame.first) it.rect = source.rectification();
      it.frame = std::move(f);
      go_on = emit(std::move(it));
    }
  };
  FrameSource::Handlers h;
  h.time = [&](double t) { sync.addTime(t); };
  h.gps = [&](const io::GpsFix& fix, const Eigen::Vector3d& antenna) { sync.addGps(fix, antenna); };
  h.imu = [&](const inertial::ImuSample& s) { sync.addImu(s); };
  h.frame = [&](PreparedFrame&& p) {
    sync.addFrame(std::move(p));
    flush(false);
    return go_on && !cancel.load();
  };
  try {
    source.stream(h, stop);
    flush(true);
  } catch (const core::InputError& e) {
    // A corrupt log, a missing image or a calibration problem mid-log: track the frames read
    // so far, then report the error after writing the outputs.
    flush(true);
    FrameItem it;
    it.error = e.what();
    if (go_on) emit(std::move(it));
  }
}

bool LogSession::Impl::consume(FrameItem&& it) {
  if (!it.error.empty()) {
    error = it.error;
    return false;
  }
  if (it.frame.frame.first) {
    if (saved) {
      try {
        saved->checkCamera(it.rect.camera, rawlog);
      } catch (const core::InputError& e) {  // ends the run before its first frame
        error = e.what();
        return false;
      }
    }
    system = std::make_unique<SlamSystem>(cfg, it.rect, *orb, vocabulary.empty() ? nullptr : &vocabulary, !so.gps_label.empty(), threads,
                                          attach, !so.imu_label.empty(), saved,
                                          saved ? (cfg.localization.map >= 0 ? cfg.localization.map : saved->currentMap()) : -1,
                                          options.first_map_id);
    if (cfg.tracking.pose_source == "odometry")
      system->setPoseSource(odometry_of_label[roles.labelFor("odometry")], cfg.tracking.pose_file_max_dt_s, "odometry " + roles.labelFor("odometry"));
  }
  records.push_back(system->process(std::move(it.frame)));
  {
    Eigen::Isometry3d T_rect_left = Eigen::Isometry3d::Identity();
    T_rect_left.linear() = system->rectification().R_rect_left;
    live->add(records.back(), T_rect_left);
  }
  return !(stop && stop->load());
}

RunSummary LogSession::Impl::finish() {
  endSlam();
  OutputContext ctx;
  ctx.rawlog = rawlog;
  ctx.out_dir = out_dir;
  ctx.monocular = so.monocular;
  ctx.camera_label = so.camera_label;
  ctx.right_label = so.right_label;
  ctx.vocabulary = cfg.vocabulary_path;
  ctx.gps_label = so.gps_label;
  ctx.imu_label = so.imu_label;
  ctx.lidar_label = roles.labelFor("lidar");
  if (const auto pose = cfg.sensors.poseOverride("lidar")) ctx.lidar_pose = io::toEigen(*pose);
  ctx.gnss = cfg.gnss;
  ctx.localization = cfg.localization;
  ctx.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ctx.threads = threads;
  ctx.interrupted = stop && stop->load();
  ctx.error = error;
  ctx.skipped = skipped;
  for (const auto& [list, why] : {std::pair{&skipped.time_order, "frames skipped for time stamps out of order"},
                                  std::pair{&skipped.missing_image, "frames skipped for missing image files"},
                                  std::pair{&skipped.unpaired, "stereo images left out without a partner"}})
    if (!list->empty())
      core::logWarn(rawlog + ": " + std::to_string(list->size()) + " " + why + " (first: " + list->front() + ")");
  live->close();
  summary = writeOutputs(ctx, records, system.get());
  const RunSummary& s = summary;
  outputs_written = true;
  if (!options.save_map.empty()) {
    if (!system) throw core::InputError(rawlog + ": no frame was read: no map to save in " + options.save_map);
    MapFileSource src;
    src.atlas = &system->atlas();
    src.current_map = system->tracker().currentMapId();
    src.camera = system->rectification().camera;
    src.monocular = so.monocular;
    src.vocabulary = vocabulary.empty() ? nullptr : &vocabulary;
    src.vocabulary_path = cfg.vocabulary_path;
    const auto& filter = system->gnss().policy().filter();
    if (filter.hasOrigin())
      src.enu_origin = Eigen::Vector3d(filter.frame().originLatitudeDeg(), filter.frame().originLongitudeDeg(), filter.frame().originAltitudeM());
    src.alignments = s.alignments;
    src.dense = system->mapBuilder();
    src.rawlog = rawlog;
    saveMapFile(options.save_map, src);
  }
  if (!error.empty())
    throw core::InputError(error + (records.empty() ? std::string(" (no frame before it; summary.json says so)")
                                                    : " (results for the " + std::to_string(records.size()) + " frames before it were written)"));
  return s;
}

LogSession::LogSession(const RunConfig& config, const std::string& rawlog, const std::string& out_dir, int threads,
                       const std::function<void(SlamSystem&)>& attach, const RunOptions& options, const std::atomic<bool>* stop)
    : impl_(std::make_unique<Impl>(config, rawlog, out_dir, threads, attach, options, stop)) {}

LogSession::~LogSession() = default;

size_t LogSession::totalFrames() const { return impl_->total; }
size_t LogSession::framesDone() const { return impl_->records.size(); }
const std::string& LogSession::rawlog() const { return impl_->rawlog; }
SlamSystem* LogSession::system() { return impl_->system.get(); }
bool LogSession::outputsWritten() const { return impl_->outputs_written; }
const RunSummary& LogSession::summary() const { return impl_->summary; }

void LogSession::runAll(const std::function<void(size_t, size_t)>& progress) {
  Impl& s = *impl_;
  auto consume = [&](FrameItem&& it) {
    const size_t before = s.records.size();
    const bool go_on = s.consume(std::move(it));
    if (progress && s.records.size() > before) progress(s.records.size(), s.total);
    return go_on;
  };
  if (s.threads <= 0) {
    s.produce(consume);
    return;
  }
  s.startReading(static_cast<size_t>(2 * s.threads));
  try {
    while (auto p = s.queue->pop())
      if (!consume(std::move(*p))) break;
  } catch (...) {
    s.stopReading();
    throw;
  }
  s.stopReading();
  if (s.producer_error) std::rethrow_exception(std::exchange(s.producer_error, nullptr));
}

std::optional<double> LogSession::nextTime() {
  Impl& s = *impl_;
  if (s.ended) return std::nullopt;
  if (!s.queue) s.startReading(static_cast<size_t>(2 * std::max(1, s.threads)));
  if (!s.head) {
    auto p = s.queue->pop();
    if (!p) {
      s.ended = true;
      return std::nullopt;
    }
    s.head = std::move(*p);
  }
  if (!s.head->error.empty()) {  // the log's input error: it ends here, after the frames before it
    s.error = s.head->error;
    s.head.reset();
    s.ended = true;
    return std::nullopt;
  }
  return s.head->frame.frame.time_s;
}

bool LogSession::step() {
  Impl& s = *impl_;
  if (!s.head && !nextTime()) return false;
  FrameItem it = std::move(*s.head);
  s.head.reset();
  const bool go_on = s.consume(std::move(it));
  if (!go_on) s.ended = true;
  return go_on;
}

void LogSession::endSlam() { impl_->endSlam(); }

std::vector<AnchoredScan> LogSession::anchoredLidarScans(double voxel_m, double min_travel_m) {
  Impl& s = *impl_;
  std::vector<AnchoredScan> out;
  const std::string label = s.roles.labelFor("lidar");
  if (label.empty() || !s.system) return out;
  tracking::Tracker& tracker = s.system->tracker();
  const Eigen::Isometry3d T_c_vehicle = s.system->rectification().T_vehicle_rect().inverse();
  // Each tracked frame's final pose, with its map and reference keyframe (the scan's anchor,
  // which must still be a good keyframe).
  std::vector<std::pair<double, Eigen::Isometry3d>> poses;
  std::vector<std::pair<int, long>> anchor;
  for (const auto& r : s.records) {
    const auto T_wc = finalFramePose(tracker.atlas(), r);
    if (!T_wc || tracker.atlas().read(r.result.map_index)->keyframe(r.result.reference_keyframe).bad) continue;
    poses.emplace_back(r.time_s, *T_wc);
    anchor.emplace_back(r.result.map_index, r.result.reference_keyframe);
  }
  std::optional<Eigen::Vector3d> last;
  std::optional<Eigen::Isometry3d> pose_override;
  if (const auto pose = s.cfg.sensors.poseOverride("lidar")) pose_override = io::toEigen(*pose);
  forEachLidarScan(s.rawlog, label, pose_override, [&](double t, const Eigen::Isometry3d& T_vehicle_sensor, const std::vector<Eigen::Vector3f>& pts) {
    const auto p = interpolatePose(poses, t, 0.5);
    if (!p || anchor[p->lo].first != anchor[p->hi].first) return;  // between two maps
    const Eigen::Isometry3d T_w_sensor = p->T * T_c_vehicle * T_vehicle_sensor;
    if (last && (T_w_sensor.translation() - *last).norm() < min_travel_m) return;
    last = T_w_sensor.translation();
    AnchoredScan sc;
    sc.time_s = t;
    std::tie(sc.map, sc.keyframe) = anchor[p->lo];
    sc.T_keyframe_sensor = tracker.atlas().read(sc.map)->keyFramePose(sc.keyframe) * T_w_sensor;
    mapping::PointCloud cloud;
    cloud.xyz = pts;
    sc.points = mapping::voxelDownsample(cloud, voxel_m).xyz;
    out.push_back(std::move(sc));
  });
  return out;
}

RunSummary LogSession::finish() { return impl_->finish(); }

namespace {

RunSummary runLog(const RunConfig& cfg, const std::string& rawlog, const std::string& out_dir, const std::atomic<bool>* stop,
                  const std::function<void(size_t, size_t)>& progress, int threads, const std::function<void(SlamSystem&)>& attach,
                  const RunOptions& options, bool& outputs_written) {
  LogSession session(cfg, rawlog, out_dir, threads, attach, options, stop);
  session.runAll(progress);
  struct Written {  // also when finish() throws the log's input error after writing
    LogSession& s;
    bool& out;
    ~Written() { out = s.outputsWritten(); }
  } written{session, outputs_written};
  return session.finish();
}

}  // namespace

RunSummary run(const RunConfig& cfg, const std::string& rawlog, const std::string& out_dir, const std::atomic<bool>* stop,
               const std::function<void(size_t, size_t)>& progress, int threads, const std::function<void(SlamSystem&)>& attach,
               const RunOptions& options) {
  fs::create_directories(out_dir);
  const auto removed = removeEarlierOutputs(out_dir);
  if (!removed.empty())
    core::logWarn(out_dir + ": removed " + std::to_string(removed.size()) + " outputs of an earlier run (" + removed.front() +
                  (removed.size() > 1 ? ", ..." : "") + ")");
  writeStatusSummary(out_dir, "running", rawlog);
  bool outputs_written = false;
  try {
    return runLog(cfg, rawlog, out_dir, stop, progress, threads, attach, options, outputs_written);
  } catch (const std::exception& e) {
    // An error before the outputs (an unreadable log, no camera, a bad vocabulary): the folder
    // says so rather than holding only the effective config.
    if (!outputs_written) {
      try {
        writeStatusSummary(out_dir, "failed", rawlog, e.what());
      } catch (const std::exception&) {  // the first error is the one to report
      }
    }
    throw;
  }
}

}  // namespace orbis::pipeline
