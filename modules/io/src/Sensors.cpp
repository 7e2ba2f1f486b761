#include "orbis/io/Sensors.h"

#include <mrpt/core/bits_math.h>

#include "orbis/core/Error.h"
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
