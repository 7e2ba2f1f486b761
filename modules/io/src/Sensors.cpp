#include "orbis/io/Sensors.h"

#include <mrpt/config/CConfigFile.h>
#include <mrpt/core/bits_math.h>

#include <filesystem>

#include "orbis/core/Error.h"
#include "orbis/core/Ini.h"
#include "orbis/io/Calibration.h"
#include "orbis/core/Strings.h"

namespace orbis::io {

void SensorParams::describe(core::ParamTable& t) {
  t.add("stereo", stereo, "label of the stereo camera (CObservationStereoImages)");
  t.add("camera", camera, "label of a monocular camera (CObservationImage)");
  t.add("imu", imu, "label of the IMU (CObservationIMU)");
  t.add("gps", gps, "label of the GNSS receiver (CObservationGPS)");
  t.add("lidar", lidar,
        "label of the LiDAR (point cloud, Velodyne scan, 3D or 2D range scan)");
  t.add("odometry", odometry, "label of wheel/external odometry (CObservationOdometry)");
  const char* pose_comment =
      "pose override on the vehicle: 'x_m y_m z_m yaw_deg pitch_deg roll_deg'; empty = "
      "as recorded in the observations";
  t.add("stereo_pose", stereo_pose, std::string("stereo ") + pose_comment);
  t.add("camera_pose", camera_pose, std::string("camera ") + pose_comment);
  t.add("imu_pose", imu_pose, std::string("IMU ") + pose_comment);
  t.add("gps_pose", gps_pose, std::string("GNSS antenna ") + pose_comment);
  t.add("lidar_pose", lidar_pose, std::string("LiDAR ") + pose_comment);
  t.add("stereo_left", stereo_left,
        "a stereo pair recorded as two cameras (two CObservationImage, as two rawlog-grabber CCameraSensor "
        "sections record it): label of the left one; set stereo_right too");
  t.add("stereo_right", stereo_right, "label of the right camera of such a pair");
  t.add("stereo_pair_tolerance_ms", stereo_pair_tolerance_ms,
        "a left and a right image at most this far apart in time form a frame (others are counted as unpaired)")
      .min(0, false)
      .max(1000);
  t.add("calibration_file", calibration_file,
        "the camera's calibration in MRPT's INI format, replacing the log's (rawlog-grabber records none): stereo as "
        "TStereoCamera (sections <prefix>_LEFT, <prefix>_RIGHT with resolution, fx, fy, cx, cy, dist, and "
        "<prefix>_LEFT2RIGHT_POSE with pose_quaternion), monocular as TCamera (section <prefix>); empty: the log's "
        "own calibration (for a pair of two images: theirs and the two cameras' recorded poses)");
  t.add("calibration_prefix", calibration_prefix, "section (prefix) of the calibration in calibration_file");
}

namespace {

/** Checks that `file` has the sections, then lets MRPT's loader read them; its errors (several
 * lines with a backtrace) become one line naming the file. */
template <class Camera>
Camera loadCalibration(const std::string& file, const std::string& prefix, const std::vector<std::string>& sections,
                       const std::string& kind) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) throw core::InputError(file + ": calibration file not found ([sensors] calibration_file)");
  const auto doc = core::IniDocument::loadFile(file);  // our parser first: its errors name the line
  for (const auto& s : sections)
    if (!doc.section(s))
      throw core::InputError(file + ": no section [" + s + "] (a " + kind + " calibration in MRPT's format; [sensors] calibration_prefix = " +
                             prefix + ")");
  Camera cam;
  try {
    mrpt::config::CConfigFile cfg(file);
    cam.loadFromConfigFile(prefix, cfg);
  } catch (const std::exception& e) {
    std::string what = e.what();
    const auto m = what.find("Message:");
    if (m != std::string::npos) what = what.substr(m + 8);
    what = core::trim(what.substr(0, what.find('\n')));
    throw core::InputError(file + ": cannot read the " + kind + " calibration [" + prefix + (sections.size() > 1 ? "_*" : "") + "]: " +
                           what.substr(0, 200));
  }
  return cam;
}

}  // namespace

mrpt::img::TStereoCamera loadStereoCalibration(const std::string& file, const std::string& prefix) {
  const auto cam = loadCalibration<mrpt::img::TStereoCamera>(file, prefix, {prefix + "_LEFT", prefix + "_RIGHT", prefix + "_LEFT2RIGHT_POSE"},
                                                             "stereo");
  for (const auto& [c, which] : {std::pair{&cam.leftCamera, "left camera"}, std::pair{&cam.rightCamera, "right camera"}})
    if (const std::string problem = calibrationProblem(*c, which); !problem.empty()) throw core::InputError(file + ": " + problem);
  return cam;
}

mrpt::img::TCamera loadCameraCalibration(const std::string& file, const std::string& section) {
  const auto cam = loadCalibration<mrpt::img::TCamera>(file, section, {section}, "camera");
  if (const std::string problem = calibrationProblem(cam, "camera"); !problem.empty()) throw core::InputError(file + ": " + problem);
  return cam;
}

mrpt::poses::CPose3D parsePose6(const std::string& text, const std::string& key) {
  const auto fields = core::split(text, " \t,", true);
  if (fields.size() != 6)
    throw core::ConfigError("[sensors] " + key + " = '" + text +
                            "': expected 6 numbers 'x_m y_m z_m yaw_deg pitch_deg roll_deg'");
  double v[6];
  for (int i = 0; i < 6; ++i) {
    auto d = core::parseDouble(fields[i]);
    if (!d || !std::isfinite(*d))
      throw core::ConfigError("[sensors] " + key + " = '" + text + "': '" + fields[i] +
                              "' is not a number");
    v[i] = *d;
  }
  return mrpt::poses::CPose3D(v[0], v[1], v[2], mrpt::DEG2RAD(v[3]), mrpt::DEG2RAD(v[4]),
                              mrpt::DEG2RAD(v[5]));
}

void SensorParams::checkConsistency(std::vector<std::string>& problems) const {
  if (stereo_left.empty() != stereo_right.empty())
    problems.push_back("stereo_left and stereo_right: set both (the labels of the pair's two cameras) or neither");
  if (pairedStereo() && stereo_left == stereo_right)
    problems.push_back("stereo_left = stereo_right = " + stereo_left + ": the pair needs two cameras");
  if (pairedStereo() && !stereo.empty())
    problems.push_back("stereo = " + stereo + " and stereo_left/stereo_right: choose one stereo camera");

  const std::pair<const char*, const std::string*> poses[] = {{"stereo_pose", &stereo_pose},
                                                              {"camera_pose", &camera_pose},
                                                              {"imu_pose", &imu_pose},
                                                              {"gps_pose", &gps_pose},
                                                              {"lidar_pose", &lidar_pose}};
  for (const auto& [key, value] : poses) {
    if (value->empty()) continue;
    try {
      parsePose6(*value, key);
    } catch (const core::ConfigError& e) {
      std::string m = e.what();
      problems.push_back(m.substr(m.find(']') + 2));
    }
  }
}

const std::vector<std::string>& SensorParams::roles() {
  static const std::vector<std::string> kRoles{"stereo", "camera", "imu", "gps", "lidar", "odometry"};
  return kRoles;
}

std::string SensorParams::configuredLabel(const std::string& role) const {
  if (role == "stereo") return stereo;
  if (role == "camera") return camera;
  if (role == "imu") return imu;
  if (role == "gps") return gps;
  if (role == "lidar") return lidar;
  if (role == "odometry") return odometry;
  return "";
}

std::optional<mrpt::poses::CPose3D> SensorParams::poseOverride(const std::string& role) const {
  const std::string* v = nullptr;
  if (role == "stereo") v = &stereo_pose;
  if (role == "camera") v = &camera_pose;
  if (role == "imu") v = &imu_pose;
  if (role == "gps") v = &gps_pose;
  if (role == "lidar") v = &lidar_pose;
  if (!v || v->empty()) return std::nullopt;
  return parsePose6(*v, role + "_pose");
}

std::string SensorRoles::labelFor(const std::string& role) const {
  auto it = label_of_role.find(role);
  return it == label_of_role.end() ? std::string() : it->second;
}

std::string roleOfClass(const std::string& c) {
  if (c == "mrpt::obs::CObservationStereoImages") return "stereo";
  if (c == "mrpt::obs::CObservationImage") return "camera";
  if (c == "mrpt::obs::CObservationIMU") return "imu";
  if (c == "mrpt::obs::CObservationGPS") return "gps";
  if (c == "mrpt::obs::CObservationPointCloud" || c == "mrpt::obs::CObservationVelodyneScan" ||
      c == "mrpt::obs::CObservation3DRangeScan" || c == "mrpt::obs::CObservation2DRangeScan")
    return "lidar";
  if (c == "mrpt::obs::CObservationOdometry") return "odometry";
  return "";
}

SensorRoles resolveRoles(const SensorParams& p, const std::vector<LabelInfo>& labels) {
  SensorRoles roles;
  std::vector<std::string> all_labels;
  for (const auto& l : labels) all_labels.push_back(l.label);
  for (const auto& role : SensorParams::roles()) {
    const std::string configured = p.configuredLabel(role);
    std::vector<std::string> candidates;
    for (const auto& l : labels)
      if (roleOfClass(l.class_name) == role) candidates.push_back(l.label);
    if (!configured.empty()) {
      bool exists = false;
      for (const auto& l : labels)
        if (l.label == configured) {
          exists = true;
          if (roleOfClass(l.class_name) != role)
            throw core::InputError("[sensors] " + role + " = " + configured + ": that label is a " +
                                   l.class_name + ", which cannot serve as " + role);
        }
      if (!exists)
        throw core::InputError("[sensors] " + role + " = " + configured +
                               ": no such sensor label in the log" +
                               core::didYouMean(configured, all_labels));
      roles.label_of_role[role] = configured;
      roles.notes.push_back(role + " = " + configured + " (from config)");
    } else if (candidates.size() == 1) {
      roles.label_of_role[role] = candidates[0];
      roles.notes.push_back(role + " = " + candidates[0] + " (auto-detected)");
    } else if (candidates.size() > 1) {
      std::string list;
      for (const auto& c : candidates) list += (list.empty() ? "" : ", ") + c;
      roles.notes.push_back(role + " ambiguous: " + list + " (set [sensors] " + role + ")");
    }
  }
  return roles;
}

}  // namespace orbis::io
