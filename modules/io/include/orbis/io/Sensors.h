/** \file Sensors.h
 * Which sensor label plays which role (`[sensors]` in the INI), auto-detection when a role is
 * left empty and the log has exactly one candidate, and sensor-pose overrides.
 */
#pragma once

#include <mrpt/img/TStereoCamera.h>
#include <mrpt/poses/CPose3D.h>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::io {

struct SensorParams : core::ParamsBase<SensorParams> {
  std::string stereo;  ///< label of the stereo camera (CObservationStereoImages)
  std::string camera;  ///< label of a monocular camera (CObservationImage)
  std::string imu;
  std::string gps;
  std::string lidar;
  std::string odometry;
  std::string stereo_pose, camera_pose, imu_pose, gps_pose, lidar_pose;
  /** A stereo pair recorded as two monocular cameras (two CObservationImage, e.g. two
   * rawlog-grabber CCameraSensor sections): their labels, both or neither. */
  std::string stereo_left, stereo_right;
  double stereo_pair_tolerance_ms = 5;  ///< a left and a right image further apart in time are not a pair
  /** The camera's calibration in MRPT's INI format, replacing the log's (rawlog-grabber records
   * none): a stereo camera's as TStereoCamera::saveToConfigFile writes it (sections
   * <prefix>_LEFT, <prefix>_RIGHT, <prefix>_LEFT2RIGHT_POSE; for a pair of two images it also
   * replaces their recorded poses), a monocular one's as TCamera's (section <prefix>). A
   * relative path is taken from the working folder, as [run] vocabulary_file. Empty: the log's. */
  std::string calibration_file;
  std::string calibration_prefix = "CAMERA_PARAMS";  ///< rawlog-edit --camera-params's sections

  std::string section() const override { return "sensors"; }
  std::string description() const override {
    return "Sensor roles by rawlog label (empty: auto-detect when unambiguous) and pose overrides";
  }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;

  bool pairedStereo() const { return !stereo_left.empty() || !stereo_right.empty(); }
  /** The roles, in the order they are resolved and reported. */
  static const std::vector<std::string>& roles();
  /** The label configured for `role` ("" when left to auto-detection or unknown role). */
  std::string configuredLabel(const std::string& role) const;
  /** Parsed pose override for a role, nullopt when empty (keep the observation's pose). */
  std::optional<mrpt::poses::CPose3D> poseOverride(const std::string& role) const;
};

/** Reads an MRPT stereo calibration INI; throws InputError naming the file and what is missing. */
mrpt::img::TStereoCamera loadStereoCalibration(const std::string& file, const std::string& prefix);
/** Reads an MRPT camera calibration INI (one TCamera section); throws InputError likewise. */
mrpt::img::TCamera loadCameraCalibration(const std::string& file, const std::string& section);

/** Parses "x_m y_m z_m yaw_deg pitch_deg roll_deg"; throws ConfigError naming `key`. */
mrpt::poses::CPose3D parsePose6(const std::string& text, const std::string& key);

/** What a log holds per label, as needed to pick roles. */
struct LabelInfo {
  std::string label;
  std::string class_name;
  size_t count = 0;
};

/** Roles resolved against a log: role -> label ("" when the log has none). */
struct SensorRoles {
  std::map<std::string, std::string> label_of_role;
  std::vector<std::string> notes;  ///< how each role was chosen, for the user
  std::string labelFor(const std::string& role) const;
};

/** The role a class of observation can fill ("stereo", "camera", "imu", "gps", "lidar",
 * "odometry", or "" for none). */
std::string roleOfClass(const std::string& class_name);

/** Resolves roles: an INI label must exist in the log (InputError otherwise, with a suggestion);
 * an empty role is auto-detected when exactly one label can fill it. */
SensorRoles resolveRoles(const SensorParams& params, const std::vector<LabelInfo>& labels);

}  // namespace orbis::io
