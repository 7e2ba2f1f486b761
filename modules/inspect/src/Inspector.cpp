#include "orbis/inspect/Inspector.h"

#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <mrpt/core/bits_math.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Calibration.h"
#include "orbis/io/Gps.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"

namespace fs = std::filesystem;

namespace orbis::inspect {

void InspectParams::describe(core::ParamTable& t) {
  t.add("gap_factor", gap_factor, "a gap is a period longer than this times the median period")
      .min(1.0, false);
  t.add("contact_sheet_images", contact_sheet_images, "images on the contact sheet").range(1, 400);
  t.add("contact_sheet_columns", contact_sheet_columns, "columns of the contact sheet").range(1, 40);
  t.add("thumbnail_width_px", thumbnail_width_px, "width of each contact-sheet thumbnail")
      .range(16, 2000);
  t.add("timeline_width_px", timeline_width_px, "width of the timeline PNG").range(200, 10000);
}

namespace {

std::string shortClass(const std::string& c) {
  const auto p = c.rfind("::");
  return p == std::string::npos ? c : c.substr(p + 2);
}

struct GpsState {
  std::optional<io::LocalEnuFrame> frame;
  Eigen::Vector3d last = Eigen::Vector3d::Zero();
  double hdop_sum = 0;
  size_t hdop_count = 0;
  double gravity_sum = 0;
};

void checkImage(const mrpt::img::CImage& img, LabelSummary& l) {
  if (!img.isExternallyStored()) return;
  if (!fs::exists(img.getExternalStorageFileAbsolutePath())) ++l.images_missing;
}

void firstCameraInfo(const mrpt::img::TCamera& cam, LabelSummary& l, const std::string& extra, const std::string& which) {
  l.camera = true;
  l.image_width = cam.ncols;
  l.image_height = cam.nrows;
  if (io::uncalibrated(cam)) {
    l.problems.push_back(which + ": no calibration in the log (as rawlog-grabber records cameras): give one in [sensors] calibration_file");
    // MRPT's empty calibration says 640x480 whatever the images are: say nothing rather than that.
    l.image_width = l.image_height = 0;
    l.calibration = "no calibration" + extra;
    return;
  }
  if (const std::string problem = io::calibrationProblem(cam, which); !problem.empty())
    l.problems.push_back(problem);
  char buf[256];
  std::snprintf(buf, sizeof(buf), "fx %.3f fy %.3f cx %.3f cy %.3f px, distortion %s%s", cam.fx(),
                cam.fy(), cam.cx(), cam.cy(),
                cam.distortion == mrpt::img::DistortionModel::none ? "none"
                : cam.distortion == mrpt::img::DistortionModel::kannala_brandt ? "kannala-brandt"
                                                                               : "plumb-bob",
                extra.c_str());
  l.calibration = buf;
}

}  // namespace

std::vector<std::string> LogSummary::problems() const {
  std::vector<std::string> out;
  if (objects == 0 && error.empty()) out.push_back("the log holds no objects (an empty file, or not a rawlog)");
  for (const auto& l : labels)
    for (const auto& p : l.problems) out.push_back("[" + l.label + "] " + p);
  return out;
}

LogSummary inspectRawlog(const std::string& path, const InspectParams& params,
                         const io::SensorParams& sensors) {
  LogSummary s;
  s.path = path;
  io::RawlogReader reader(path);
  s.compressed = reader.compressed();
  std::map<std::string, size_t> index_of;
  std::map<std::string, GpsState> gps_state;
  double last_global = -INFINITY;
  bool first = true;
  io::RawlogItem item;
  while (true) {
    try {
      if (!reader.next(item)) break;
    } catch (const io::RawlogError& e) {
      s.error = e.what();
      break;
    }
    std::string label, cls;
    mrpt::Clock::time_point stamp;
    if (item.observation) {
      label = item.observation->sensorLabel;
      cls = item.observation->GetRuntimeClass()->className;
      stamp = item.observation->timestamp;
      ++s.observations;
    } else {
      cls = item.action->GetRuntimeClass()->className;
      label = "action:" + shortClass(cls);
      stamp = item.action->timestamp;
      ++s.actions;
    }
    if (label.empty()) label = "(no label) " + shortClass(cls);
    auto [it, inserted] = index_of.emplace(label, s.labels.size());
    if (inserted) {
      LabelSummary l;
      l.label = label;
      l.class_name = cls;
      s.labels.push_back(l);
    }
    LabelSummary& l = s.labels[it->second];
    if (l.class_name != cls && l.class_name.find(" | ") == std::string::npos)
      l.class_name += " | " + cls;
    ++l.count;
    const bool has_time = stamp != INVALID_TIMESTAMP;
    const double t = has_time ? io::toUnixSeconds(stamp) : NAN;
    // Comments carry the time they were written, not sensor time: kept out of the log's span.
    const bool is_comment = cls == "mrpt::obs::CObservationComment";
    if (has_time && is_comment) {
      l.times_s.push_back(t);
    } else if (has_time) {
      if (!l.times_s.empty() && t <= l.times_s.back()) ++l.time_order_violations;
      if (t < last_global) ++s.global_time_order_violations;
      last_global = std::max(last_global, t);
      l.times_s.push_back(t);
      if (first) s.first_s = s.last_s = t;
      s.first_s = std::min(s.first_s, t);
      s.last_s = std::max(s.last_s, t);
      first = false;
    }

    if (!item.observation) continue;
    const auto& obs = item.observation;
    if (l.count == 1 && !is_comment) {
      // The role this label plays decides which [sensors] *_pose override applies.
      const std::string role = io::roleOfClass(cls);
      const std::string configured = sensors.configuredLabel(role);
      mrpt::poses::CPose3D pose;
      obs->getSensorPose(pose);
      if (!role.empty() && configured == label) {
        if (auto o = sensors.poseOverride(role)) {
          pose = *o;
          l.sensor_pose_overridden = true;
        }
      }
      char buf[160];
      std::snprintf(buf, sizeof(buf), "x %.3f y %.3f z %.3f m, yaw %.2f pitch %.2f roll %.2f deg",
                    pose.x(), pose.y(), pose.z(), mrpt::RAD2DEG(pose.yaw()), mrpt::RAD2DEG(pose.pitch()),
                    mrpt::RAD2DEG(pose.roll()));
      l.sensor_pose = buf;
    }
    // [sensors] calibration_file replaces the log's calibration of the camera it is for.
    const bool paired_label = sensors.pairedStereo() && (label == sensors.stereo_left || label == sensors.stereo_right);
    std::optional<mrpt::img::TStereoCamera> file_stereo;
    std::optional<mrpt::img::TCamera> file_mono;
    if (l.count == 1 && !sensors.calibration_file.empty()) {
      try {
        const bool stereo_obs = static_cast<bool>(std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(obs));
        if (stereo_obs || paired_label)
          file_stereo = io::loadStereoCalibration(sensors.calibration_file, sensors.calibration_prefix);
        else if (std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(obs) && (sensors.camera.empty() || sensors.camera == label))
          file_mono = io::loadCameraCalibration(sensors.calibration_file, sensors.calibration_prefix);
      } catch (const core::InputError& e) {
        l.problems.push_back(e.what());
      }
    }
    if (auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(obs)) {
      if (l.count == 1) {
        const auto& left = file_stereo ? file_stereo->leftCamera : st->leftCamera;
        const auto& right = file_stereo ? file_stereo->rightCamera : st->rightCamera;
        char extra[160];
        std::snprintf(extra, sizeof(extra), ", baseline %.4f m%s%s", file_stereo ? file_stereo->rightCameraPose.x : st->rightCameraPose.x(),
                      st->hasImageRight ? "" : " (no right image)", file_stereo ? " (from [sensors] calibration_file)" : "");
        firstCameraInfo(left, l, extra, "left camera");
        if (const std::string problem = io::calibrationProblem(right, "right camera"); !problem.empty()) l.problems.push_back(problem);
      }
      checkImage(st->imageLeft, l);
      if (st->hasImageRight) checkImage(st->imageRight, l);
    } else if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(obs)) {
      if (l.count == 1) {
        const bool right = paired_label && label == sensors.stereo_right;
        const mrpt::img::TCamera& cam = file_stereo ? (right ? file_stereo->rightCamera : file_stereo->leftCamera)
                                        : file_mono ? *file_mono
                                                    : im->cameraParams;
        firstCameraInfo(cam, l, file_stereo || file_mono ? " (from [sensors] calibration_file)" : "",
                        paired_label ? (right ? "right camera" : "left camera") : "camera");
      }
      checkImage(im->image, l);
    } else if (auto g = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(obs)) {
      const auto fix = io::extractGpsFix(*g);
      if (!fix) continue;
      l.fix_quality_histogram[fix->fix_quality]++;
      GpsState& gs = gps_state[label];
      if (std::isfinite(fix->hdop) && fix->fix_quality > 0) {  // HDOP of valid fixes only
        l.hdop_min = std::min(l.hdop_min.value_or(INFINITY), fix->hdop);
        l.hdop_max = std::max(l.hdop_max.value_or(-INFINITY), fix->hdop);
        gs.hdop_sum += fix->hdop;
        gs.hdop_count++;
        l.hdop_mean = gs.hdop_sum / gs.hdop_count;
      }
      const bool usable = fix->fix_quality > 0 && fix->hasPosition() &&
                          !(fix->latitude_deg == 0 && fix->longitude_deg == 0) &&
                          std::abs(fix->latitude_deg) <= 90 && std::abs(fix->longitude_deg) <= 180;
      if (!usable) continue;
      ++l.fixes_with_position;
      const double alt = std::isfinite(fix->altitude_m) ? fix->altitude_m : 0.0;
      if (!gs.frame) {
        gs.frame.emplace(fix->latitude_deg, fix->longitude_deg, alt);
        gs.last = Eigen::Vector3d::Zero();
      } else {
        const Eigen::Vector3d p = gs.frame->toEnu(fix->latitude_deg, fix->longitude_deg, alt);
        l.track_length_m += (p - gs.last).norm();
        gs.last = p;
      }
      l.track.push_back({has_time ? t : 0.0, fix->latitude_deg, fix->longitude_deg, alt,
                         fix->fix_quality, std::isfinite(fix->hdop) ? fix->hdop : -1});
    } else if (auto od = std::dynamic_pointer_cast<mrpt::obs::CObservationOdometry>(obs)) {
      const double x = od->odometry.x(), y = od->odometry.y(), yaw = od->odometry.phi();
      if (has_time && std::isfinite(x) && std::isfinite(y) && std::isfinite(yaw)) {
        if (!l.odometry.empty()) l.odometry_length_m += std::hypot(x - l.odometry.back()[1], y - l.odometry.back()[2]);
        l.odometry.push_back({t, x, y, yaw});
      }
    } else if (auto imu = std::dynamic_pointer_cast<mrpt::obs::CObservationIMU>(obs)) {
      using namespace mrpt::obs;
      if (imu->has(IMU_X_ACC) && imu->has(IMU_Y_ACC) && imu->has(IMU_Z_ACC)) {
        const double a = std::sqrt(std::pow(imu->get(IMU_X_ACC), 2) + std::pow(imu->get(IMU_Y_ACC), 2) +
                                   std::pow(imu->get(IMU_Z_ACC), 2));
        if (std::isfinite(a)) {
          GpsState& gs = gps_state[label];  // reuse the per-label accumulator
          gs.gravity_sum += a;
          ++l.imu_with_acceleration;
          l.mean_gravity_m_s2 = gs.gravity_sum / l.imu_with_acceleration;
        }
      }
    }
  }
  s.objects = reader.objectsRead();
  s.format = io::toString(reader.format());

  for (auto& l : s.labels) {
    if (l.times_s.empty()) continue;
    if (l.class_name == "mrpt::obs::CObservationComment") {
      l.first_s = l.times_s.front();
      l.last_s = l.times_s.back();
      continue;
    }
    l.first_s = l.times_s.front();
    l.last_s = l.times_s.back();
    std::vector<double> d;
    for (size_t i = 1; i < l.times_s.size(); ++i) d.push_back(l.times_s[i] - l.times_s[i - 1]);
    if (d.empty()) continue;
    std::vector<double> sorted = d;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    l.median_period_s = sorted[sorted.size() / 2];
    if (l.median_period_s > 0) l.rate_hz = 1.0 / l.median_period_s;
    for (size_t i = 0; i < d.size(); ++i)
      if (l.median_period_s > 0 && d[i] > params.gap_factor * l.median_period_s)
        l.gaps.push_back({l.times_s[i], d[i]});
  }

  std::vector<io::LabelInfo> infos;
  for (const auto& l : s.labels) infos.push_back({l.label, l.class_name, l.count});
  s.roles = io::resolveRoles(sensors, infos);
  std::vector<std::string> cameras;
  for (const auto& l : s.labels)
    if (io::roleOfClass(l.class_name) == "camera") cameras.push_back(l.label);
  if (sensors.pairedStereo()) {
    s.roles.label_of_role["stereo_left"] = sensors.stereo_left;
    s.roles.label_of_role["stereo_right"] = sensors.stereo_right;
    s.roles.notes.erase(std::remove_if(s.roles.notes.begin(), s.roles.notes.end(),
                                       [](const std::string& n) { return n.rfind("camera ambiguous", 0) == 0; }),
                        s.roles.notes.end());
    s.roles.notes.push_back("stereo pair = " + sensors.stereo_left + " + " + sensors.stereo_right + " (from config, paired within " +
                            core::formatDouble(sensors.stereo_pair_tolerance_ms) + " ms)");
  } else if (cameras.size() == 2 && s.roles.labelFor("stereo").empty()) {
    s.roles.notes.push_back("two cameras " + cameras[0] + " and " + cameras[1] +
                            ": if they are a stereo pair, set [sensors] stereo_left and stereo_right");
  }
  return s;
}

nlohmann::json toJson(const LogSummary& s) {
  nlohmann::json j;
  j["path"] = s.path;
  j["format"] = s.format;
  j["compressed"] = s.compressed;
  j["objects"] = s.objects;
  j["observations"] = s.observations;
  j["actions"] = s.actions;
  j["start_time_s"] = s.first_s;
  j["end_time_s"] = s.last_s;
  j["duration_s"] = s.duration();
  j["time_order_violations"] = s.global_time_order_violations;
  j["error"] = s.error.empty() ? nlohmann::json() : nlohmann::json(s.error);
  j["problems"] = s.problems();
  nlohmann::json roles = nlohmann::json::object();
  for (const auto& [role, label] : s.roles.label_of_role) roles[role] = label;
  j["roles"] = roles;
  j["role_notes"] = s.roles.notes;
  nlohmann::json labels = nlohmann::json::array();
  for (const auto& l : s.labels) {
    nlohmann::json o;
    o["label"] = l.label;
    o["class"] = l.class_name;
    o["count"] = l.count;
    o["first_time_s"] = l.first_s;
    o["last_time_s"] = l.last_s;
    o["rate_hz"] = l.rate_hz;
    o["median_period_s"] = l.median_period_s;
    o["time_order_violations"] = l.time_order_violations;
    nlohmann::json gaps = nlohmann::json::array();
    for (const auto& g : l.gaps) gaps.push_back({{"start_time_s", g.start_s}, {"length_s", g.length_s}});
    o["gaps"] = gaps;
    if (!l.sensor_pose.empty()) {
      o["sensor_pose"] = l.sensor_pose;
      o["sensor_pose_from_config"] = l.sensor_pose_overridden;
    }
    if (!l.problems.empty()) o["problems"] = l.problems;
    if (l.camera) {
      o["image_width"] = l.image_width;
      o["image_height"] = l.image_height;
      o["calibration"] = l.calibration;
      o["images_missing"] = l.images_missing;
    }
    if (!l.fix_quality_histogram.empty()) {
      nlohmann::json h = nlohmann::json::object();
      for (const auto& [q, n] : l.fix_quality_histogram) h[io::fixQualityName(q)] = n;
      o["fix_quality"] = h;
      o["fixes_with_position"] = l.fixes_with_position;
      o["hdop"] = l.hdop_mean ? nlohmann::json{{"min", *l.hdop_min}, {"mean", *l.hdop_mean}, {"max", *l.hdop_max}}
                              : nlohmann::json();
      o["track_length_m"] = l.track_length_m;
    }
    if (l.mean_gravity_m_s2) o["mean_gravity_m_s2"] = *l.mean_gravity_m_s2;
    if (!l.odometry.empty()) {
      const auto& a = l.odometry.front();
      const auto& b = l.odometry.back();
      o["odometry"] = {{"poses", l.odometry.size()},
                       {"path_length_m", l.odometry_length_m},
                       {"net_displacement_m", std::hypot(b[1] - a[1], b[2] - a[2])}};
    }
    labels.push_back(o);
  }
  j["labels"] = labels;
  return j;
}

std::string toText(const LogSummary& s) {
  std::ostringstream out;
  char buf[512];
  std::snprintf(buf, sizeof(buf), "%s\n  format %s%s, %zu objects, %zu observations, %zu actions\n",
                s.path.c_str(), s.format.c_str(), s.compressed ? " (gzip)" : "", s.objects,
                s.observations, s.actions);
  out << buf;
  std::snprintf(buf, sizeof(buf), "  time %.6f .. %.6f (%.3f s)%s\n", s.first_s, s.last_s, s.duration(),
                s.global_time_order_violations
                    ? (", " + std::to_string(s.global_time_order_violations) + " out-of-order observations").c_str()
                    : "");
  out << buf;
  for (const auto& l : s.labels) {
    std::snprintf(buf, sizeof(buf), "  [%s] %s: %zu, %.3f Hz (median period %.4f s)\n", l.label.c_str(),
                  l.class_name.c_str(), l.count, l.rate_hz, l.median_period_s);
    out << buf;
    if (!l.sensor_pose.empty())
      out << "      pose on vehicle: " << l.sensor_pose << (l.sensor_pose_overridden ? " (from config)" : "")
          << "\n";
    if (!l.gaps.empty()) {
      double longest = 0;
      for (const auto& g : l.gaps) longest = std::max(longest, g.length_s);
      std::snprintf(buf, sizeof(buf), "      %zu gaps longer than the median period x factor, longest %.3f s at %.3f\n",
                    l.gaps.size(), longest,
                    std::max_element(l.gaps.begin(), l.gaps.end(), [](const Gap& a, const Gap& b) {
                      return a.length_s < b.length_s;
                    })->start_s);
      out << buf;
    }
    if (l.time_order_violations)
      out << "      " << l.time_order_violations << " time stamps not after the previous one\n";
    if (l.camera) {
      if (l.image_width > 0)
        std::snprintf(buf, sizeof(buf), "      images %ux%u, %s\n", l.image_width, l.image_height, l.calibration.c_str());
      else
        std::snprintf(buf, sizeof(buf), "      images of unknown size, %s\n", l.calibration.c_str());
      out << buf;
      if (l.images_missing) out << "      " << l.images_missing << " external image files missing\n";
    }
    if (!l.fix_quality_histogram.empty()) {
      out << "      fix quality:";
      for (const auto& [q, n] : l.fix_quality_histogram) out << " " << io::fixQualityName(q) << "=" << n;
      out << "\n";
      if (l.hdop_mean) {
        std::snprintf(buf, sizeof(buf), "      HDOP min %.2f mean %.2f max %.2f\n", *l.hdop_min, *l.hdop_mean,
                      *l.hdop_max);
        out << buf;
      } else {
        out << "      HDOP not reported\n";
      }
      std::snprintf(buf, sizeof(buf), "      track %.2f m over %zu fixes with position\n", l.track_length_m,
                    l.fixes_with_position);
      out << buf;
    }
    if (l.mean_gravity_m_s2) {
      std::snprintf(buf, sizeof(buf), "      mean |acceleration| %.4f m/s^2 over %zu samples\n",
                    *l.mean_gravity_m_s2, l.imu_with_acceleration);
      out << buf;
    }
    if (!l.odometry.empty()) {
      const auto& a = l.odometry.front();
      const auto& b = l.odometry.back();
      std::snprintf(buf, sizeof(buf), "      odometry: %zu poses, path %.2f m, from (%.2f, %.2f) to (%.2f, %.2f) m\n",
                    l.odometry.size(), l.odometry_length_m, a[1], a[2], b[1], b[2]);
      out << buf;
    }
  }
  out << "  roles:";
  if (s.roles.notes.empty()) out << " none";
  out << "\n";
  for (const auto& n : s.roles.notes) out << "    " << n << "\n";
  if (!s.error.empty()) out << "  ERROR: " << s.error << "\n";
  for (const auto& p : s.problems()) out << "  PROBLEM: " << p << "\n";
  return out.str();
}

}  // namespace orbis::inspect
