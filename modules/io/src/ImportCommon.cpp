#include "ImportCommon.h"
#include "orbis/io/PoseConversions.h"

#include <mrpt/core/bits_math.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Time.h"

namespace fs = std::filesystem;

namespace orbis::io {

void ImportParams::describe(core::ParamTable& t) {
  t.add("stereo_label", stereo_label, "sensor label given to imported stereo pairs");
  t.add("camera_label", camera_label, "sensor label given to imported mono images");
  t.add("imu_label", imu_label, "sensor label given to imported IMU samples");
  t.add("gps_label", gps_label, "sensor label given to imported GNSS fixes");
  t.add("imu_margin_s", imu_margin_s,
        "EuRoC: keep IMU and ground truth this long before/after the images (-1 = all)")
      .min(-1);
  t.add("kitti_rate_hz", kitti_rate_hz, "KITTI: frame rate when the folder has no times.txt")
      .min(0.1);
  t.add("oxts_imu_rate_hz", oxts_imu_rate_hz,
        "KITTI OXTS: take the IMU from oxts_100hz/ (100) or from oxts/ (10)")
      .range(10, 100);
  t.add("images_period_s", images_period_s,
        "photos: time between images that carry no EXIF time").min(0.001);
  t.add("camera_fx_px", camera_fx_px, "photos: focal length x in pixels (0 = from EXIF)").min(0);
  t.add("camera_fy_px", camera_fy_px, "photos: focal length y in pixels (0 = fx)").min(0);
  t.add("camera_cx_px", camera_cx_px, "photos: principal point x (0 = image centre)").min(0);
  t.add("camera_cy_px", camera_cy_px, "photos: principal point y (0 = image centre)").min(0);
  t.add("camera_sensor_width_mm", camera_sensor_width_mm,
        "photos: sensor width for EXIF focal length (0 = from EXIF focal-plane resolution)")
      .min(0);
  t.add("gps_sigma_default_m", gps_sigma_default_m,
        "photos: horizontal GNSS sigma to record with EXIF fixes (0 = unknown)").min(0);
  t.add("jpeg_quality", jpeg_quality, "quality of re-encoded JPEG images").range(1, 100);
}

size_t ImportResult::total() const {
  size_t n = 0;
  for (const auto& [label, count] : count_by_label) n += count;
  return n;
}

namespace detail {

void TimeOrderedWriter::add(const mrpt::obs::CObservation::Ptr& obs, int priority) {
  entries_.push_back({toUnixSeconds(obs->timestamp), priority, entries_.size(), obs});
}

void TimeOrderedWriter::writeTo(RawlogWriter& writer, ImportResult& result) {
  std::stable_sort(entries_.begin(), entries_.end(), [](const Entry& a, const Entry& b) {
    if (a.obs->timestamp != b.obs->timestamp) return a.obs->timestamp < b.obs->timestamp;
    if (a.priority != b.priority) return a.priority < b.priority;
    return a.order < b.order;
  });
  for (const auto& e : entries_) {
    writer.write(*e.obs);
    result.count_by_label[e.obs->sensorLabel]++;
  }
  if (!entries_.empty()) {
    result.first_time_s = entries_.front().time_s;
    result.last_time_s = entries_.back().time_s;
  }
  entries_.clear();
}

std::string copyImage(RawlogWriter& writer, const std::string& source, const std::string& name) {
  const fs::path target = fs::path(writer.imagesDir()) / name;
  std::error_code ec;
  fs::copy_file(source, target, fs::copy_options::overwrite_existing, ec);
  if (ec) throw core::InputError(source + ": cannot copy image to " + target.string() + ": " + ec.message());
  return name;
}

std::vector<std::pair<int, std::string>> readLines(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw core::InputError(path + ": cannot open");
  std::vector<std::pair<int, std::string>> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (core::trim(line).empty()) continue;
    out.emplace_back(n, line);
  }
  return out;
}

mrpt::poses::CPose3D forwardCameraPose() {
  // Camera axes (x right, y down, z forward) on a vehicle frame (x forward, y left, z up).
  return mrpt::poses::CPose3D(0, 0, 0, mrpt::DEG2RAD(-90.0), 0, mrpt::DEG2RAD(-90.0));
}

void requireFolder(const std::string& path, const std::string& what) {
  if (!fs::is_directory(path))
    throw core::InputError(path + ": " + what + " folder not found");
}

void requireFile(const std::string& path, const std::string& what) {
  if (!fs::is_regular_file(path)) throw core::InputError(path + ": " + what + " not found");
}

}  // namespace detail
}  // namespace orbis::io

namespace orbis::io {
mrpt::poses::CPose3D toMrptPose(const Eigen::Isometry3d& t) {
  mrpt::math::CMatrixDouble44 m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = t.matrix()(r, c);
  return mrpt::poses::CPose3D(m);
}

Eigen::Isometry3d toEigen(const mrpt::poses::CPose3D& pose) {
  const auto m = pose.getHomogeneousMatrixVal<mrpt::math::CMatrixDouble44>();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = m(r, c);
  return T;
}
}  // namespace orbis::io
