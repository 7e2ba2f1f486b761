/** \file Inspector.h
 * What RawlogViewer shows about a log, computed in one streaming pass and exportable: per-label
 * class, count, rate, gaps and time-order violations; image size and calibration; GNSS fix
 * quality, HDOP and track length; IMU rate and mean gravity. A corrupt or truncated log yields
 * the summary of everything before the bad object, plus the error.
 */
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "orbis/core/Params.h"
#include "orbis/io/GeoWriters.h"
#include "orbis/io/Sensors.h"

namespace orbis::inspect {

struct InspectParams : core::ParamsBase<InspectParams> {
  double gap_factor = 3.0;
  int contact_sheet_images = 24;
  int contact_sheet_columns = 6;
  int thumbnail_width_px = 240;
  int timeline_width_px = 1200;
  std::string section() const override { return "inspect"; }
  std::string description() const override { return "Log inspection (orbis inspect)"; }
  void describe(core::ParamTable& t) override;
};

struct Gap {
  double start_s = 0, length_s = 0;
};

struct LabelSummary {
  std::string label;
  std::string class_name;
  size_t count = 0;
  double first_s = 0, last_s = 0;
  double median_period_s = 0;
  double rate_hz = 0;
  std::vector<Gap> gaps;         ///< periods longer than gap_factor x median
  size_t time_order_violations = 0;  ///< time stamps not after the previous of this label
  std::vector<double> times_s;   ///< every stamp (for the timeline); doubles only, no data
  std::string sensor_pose;       ///< first observation's pose on the vehicle (after INI override)
  bool sensor_pose_overridden = false;
  // Cameras
  bool camera = false;           ///< a camera (stereo or monocular images)
  unsigned image_width = 0, image_height = 0;  ///< as the calibration states them
  std::string calibration;       ///< one-line description of intrinsics / baseline
  std::vector<std::string> problems;  ///< what `run` would refuse (an implausible calibration)
  size_t images_missing = 0;     ///< external image files that do not exist
  // GNSS
  std::map<int, size_t> fix_quality_histogram;
  size_t fixes_with_position = 0;
  std::optional<double> hdop_min, hdop_mean, hdop_max;
  double track_length_m = 0;
  std::vector<io::GeoPoint> track;
  // Odometry (CObservationOdometry): every pose as the log has it (time, x, y, yaw)
  std::vector<std::array<double, 4>> odometry;
  double odometry_length_m = 0;
  // IMU
  std::optional<double> mean_gravity_m_s2;
  size_t imu_with_acceleration = 0;
};

struct LogSummary {
  std::string path;
  std::string format;
  bool compressed = false;
  size_t objects = 0, observations = 0, actions = 0;
  double first_s = 0, last_s = 0;
  size_t global_time_order_violations = 0;
  std::vector<LabelSummary> labels;  ///< in order of first appearance
  io::SensorRoles roles;
  std::string error;                 ///< non-empty when the log is corrupt/truncated
  /** What makes the log unusable or suspect besides a corrupt body (an empty file, a camera
   * calibration that `run` refuses), "[label] ..." for a sensor's. */
  std::vector<std::string> problems() const;
  double duration() const { return last_s - first_s; }
};

/** Streams the log once. Never throws for a corrupt log body (see LogSummary::error); throws
 * InputError when the file cannot be opened. */
LogSummary inspectRawlog(const std::string& path, const InspectParams& params,
                         const io::SensorParams& sensors);

nlohmann::json toJson(const LogSummary& s);
std::string toText(const LogSummary& s);

/** Files written by exportAll, for the user. */
struct ExportedFiles {
  std::vector<std::string> paths;
};

/** GPS tracks (KML, GeoJSON, CSV per GPS label), odometry as TUM per odometry label
 * (`odometry_<label>.tum`, the planar pose at z = 0: for evo or `orbis eval` against ground
 * truth), timeline PNG, GPS track PNG and (when the log has images) a contact sheet into
 * `out_dir`. */
ExportedFiles exportAll(const LogSummary& s, const InspectParams& params, const std::string& out_dir);

void writeTimelinePng(const LogSummary& s, const InspectParams& params, const std::string& path);
void writeGpsTrackPng(const LogSummary& s, const std::string& path);
/** Second streaming pass picking evenly spaced images; false when the log has no images. */
bool writeContactSheet(const LogSummary& s, const InspectParams& params, const std::string& path);

}  // namespace orbis::inspect
