/** \file LogSession.h
 * One log's run in pieces: what run() does for a single log, opened, stepped frame by frame and
 * finished, so that a server can interleave several logs in time order (the multi-agent run:
 * each log an agent with its own SLAM system). Opening scans the log's labels and resolves its
 * sensors; reading runs ahead on its own thread (decoding, rectification, features, GPS/IMU
 * pairing; the frames do not depend on tracking, so the tracker sees the same inputs as in a
 * sequential run); each step tracks one frame; finishing ends the SLAM system, writes every
 * output of the log's folder and saves the map file when asked, then reports the input error
 * that ended the log early, if any.
 */
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "orbis/pipeline/Run.h"

namespace orbis::pipeline {

class SlamSystem;

/** A LiDAR scan tied to a keyframe: its pose relative to that keyframe follows the keyframe
 * through every later correction (the multi-agent server's LiDAR links). */
struct AnchoredScan {
  double time_s = 0;
  int map = -1;
  long keyframe = -1;  ///< the reference keyframe of the tracked frame at or before the scan
  Eigen::Isometry3d T_keyframe_sensor = Eigen::Isometry3d::Identity();  ///< the sensor in that keyframe's (rectified) camera frame
  std::vector<Eigen::Vector3f> points;  ///< sensor frame, voxelised
};

class LogSession {
 public:
  /** Scans the log and prepares its sensors (core::InputError for a log without a camera, an
   * unknown label, a bad calibration file; nothing is written before). `options.first_map_id`
   * gives the SLAM system's Atlas its first map id (agents of one run use disjoint ranges). */
  LogSession(const RunConfig& config, const std::string& rawlog, const std::string& out_dir, int threads,
             const std::function<void(SlamSystem&)>& attach = {}, const RunOptions& options = {},
             const std::atomic<bool>* stop = nullptr);
  ~LogSession();
  LogSession(const LogSession&) = delete;
  LogSession& operator=(const LogSession&) = delete;

  /** Camera frames in the log (from the label scan; for progress). */
  size_t totalFrames() const;
  /** Frames tracked so far. */
  size_t framesDone() const;
  const std::string& rawlog() const;

  /** Processes the whole log on this thread and its reader (what run() does). */
  void runAll(const std::function<void(size_t, size_t)>& progress = {});

  /** Interleaved use: the time of the next frame (waits for the reader), or nullopt when the log
   * has no more (its end, its input error or a stop). */
  std::optional<double> nextTime();
  /** Tracks the frame nextTime() announced; false when the log ended with it. */
  bool step();

  /** Ends the SLAM system (local mapping, back-end), writes the outputs into the log's folder and
   * the map file; then throws the input error that ended the log early, if there was one. */
  RunSummary finish();
  /** Ends the SLAM system without writing outputs (the caller corrects the maps first, then
   * calls finish()). */
  void endSlam();

  /** After endSlam(): the log's LiDAR scans (its "lidar" label; none without one), each at the
   * vehicle's interpolated pose between two tracked frames of one map at most 0.5 s apart, tied
   * to the earlier frame's reference keyframe; voxelised to `voxel_m`, and only once the vehicle
   * has moved `min_travel_m` since the last kept one. Reads the log again (the scans are not kept
   * during the run). */
  std::vector<AnchoredScan> anchoredLidarScans(double voxel_m, double min_travel_m);
  /** Null before the first frame. */
  SlamSystem* system();
  /** What finish() wrote (also when it threw the log's input error afterwards). */
  const RunSummary& summary() const;
  /** Whether the outputs have been written (an error after them is not the folder's news). */
  bool outputsWritten() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace orbis::pipeline
