// EuRoC ASL folder -> rawlog: stereo pairs (cam0/cam1, unrectified, with calibration from
// sensor.yaml), IMU (imu0), ground truth (state_groundtruth_estimate0) to TUM.
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <opencv2/core.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "ImportCommon.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/PoseConversions.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;

namespace orbis::io {
namespace {

using core::InputError;
using core::where;

struct EurocCamera {
  Eigen::Isometry3d T_BS = Eigen::Isometry3d::Identity();
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<double> distortion;
  std::string distortion_model;
  int width = 0, height = 0;
};

/** The numbers of a sequence node, `what` naming it in errors. */
std::vector<double> numbers(const cv::FileNode& node, const std::string& path, const std::string& what) {
  if (node.empty()) throw InputError(path + ": no '" + what + "' entry");
  if (!node.isSeq()) throw InputError(path + ": '" + what + "' is not a [..] list");
  std::vector<double> out;
  for (const auto& v : node) {
    if (!v.isReal() && !v.isInt()) throw InputError(path + ": '" + what + "' has an entry that is not a number");
    out.push_back(v.real());
  }
  return out;
}

/** An EuRoC sensor.yaml through OpenCV's YAML reader (the `%YAML:1.0` files EuRoC ships; a
 * file without that first line is read too); InputError naming the file when it is not YAML. */
cv::FileStorage openYaml(const std::string& yaml_path) {
  std::ifstream in(yaml_path);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const bool added = text.rfind("%YAML", 0) != 0;
  if (added) text = "%YAML:1.0\n" + text;  // OpenCV needs the directive
  cv::FileStorage fs;
  try {
    fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    // OpenCV 4.6's parse errors carry "(LINE): what" in the function field and its own function
    // name in the error field: make that "line N: what", in the file's own line numbers.
    std::string what = e.func.rfind('(', 0) == 0 ? e.func : e.err;
    if (const auto close = what.find("): "); what.rfind('(', 0) == 0 && close != std::string::npos) {
      const auto n = core::parseDouble(what.substr(1, close - 1));
      if (n) what = "line " + std::to_string(static_cast<long>(*n) - (added ? 1 : 0)) + ": " + what.substr(close + 3);
    }
    throw InputError(yaml_path + ": not a YAML file OpenCV can read: " + what.substr(0, 200));
  } catch (const std::exception& e) {
    // OpenCV's parser also fails outside its own exceptions (a std::length_error from a string
    // it sizes from the input, found by fuzz_import).
    throw InputError(yaml_path + ": not a YAML file OpenCV can read (" + std::string(e.what()).substr(0, 120) + ")");
  }
  if (!fs.isOpened()) throw InputError(yaml_path + ": cannot read as YAML");
  return fs;
}

/** The sensor's pose on the body, `T_BS: {cols: 4, rows: 4, data: [16 numbers]}`. */
Eigen::Isometry3d sensorPose(const cv::FileNode& root, const std::string& yaml_path) {
  const auto T = numbers(root["T_BS"]["data"], yaml_path, "T_BS: data");
  if (T.size() != 16) throw InputError(yaml_path + ": T_BS must have 16 values, has " + std::to_string(T.size()));
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = T[i];
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = nearestRotation(m.topLeftCorner<3, 3>());
  pose.translation() = m.topRightCorner<3, 1>();
  return pose;
}

EurocCamera readCameraNodes(const cv::FileNode& root, const std::string& yaml_path);

EurocCamera readCamera(const std::string& yaml_path) {
  detail::requireFile(yaml_path, "EuRoC camera calibration (sensor.yaml)");
  const cv::FileStorage fs = openYaml(yaml_path);
  try {
    return readCameraNodes(fs.root(), yaml_path);
  } catch (const core::Error&) {
    throw;
  } catch (const std::exception& e) {  // cv::Exception from a node of an unexpected type
    throw InputError(yaml_path + ": unexpected YAML structure (" + std::string(e.what()).substr(0, 160) + ")");
  }
}

EurocCamera readCameraNodes(const cv::FileNode& root, const std::string& yaml_path) {
  EurocCamera cam;
  cam.T_BS = sensorPose(root, yaml_path);
  const auto k = numbers(root["intrinsics"], yaml_path, "intrinsics");
  if (k.size() != 4) throw InputError(yaml_path + ": intrinsics must be [fu, fv, cu, cv]");
  cam.fx = k[0];
  cam.fy = k[1];
  cam.cx = k[2];
  cam.cy = k[3];
  const auto res = numbers(root["resolution"], yaml_path, "resolution");
  if (res.size() != 2) throw InputError(yaml_path + ": resolution must be [width, height]");
  cam.width = static_cast<int>(res[0]);
  cam.height = static_cast<int>(res[1]);
  cam.distortion = numbers(root["distortion_coefficients"], yaml_path, "distortion_coefficients");
  cam.distortion_model = root["distortion_model"].isString() ? root["distortion_model"].string() : std::string();
  if (cam.distortion_model != "radial-tangential" && cam.distortion_model != "equidistant")
    throw InputError(yaml_path + ": unsupported distortion_model '" + cam.distortion_model +
                     "' (radial-tangential or equidistant)");
  if (cam.distortion.size() != 4)
    throw InputError(yaml_path + ": distortion_coefficients must have 4 values");
  if (!(cam.fx > 0) || !(cam.fy > 0) || cam.width <= 0 || cam.height <= 0)
    throw InputError(yaml_path + ": non-positive focal length or resolution");
  return cam;
}

mrpt::img::TCamera toTCamera(const EurocCamera& c, const std::string& name) {
  mrpt::img::TCamera cam;
  cam.ncols = static_cast<uint32_t>(c.width);
  cam.nrows = static_cast<uint32_t>(c.height);
  cam.setIntrinsicParamsFromValues(c.fx, c.fy, c.cx, c.cy);
  if (c.distortion_model == "equidistant")
    cam.setDistortionKannalaBrandt(c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3]);
  else
    cam.setDistortionPlumbBob(c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3]);
  cam.cameraName = name;
  return cam;
}

// camN/data.csv: ns -> file name, checking order.
std::vector<std::pair<int64_t, std::string>> readImageList(const std::string& csv,
                                                           std::vector<std::string>& notes) {
  detail::requireFile(csv, "EuRoC image list");
  std::vector<std::pair<int64_t, std::string>> out;
  for (const auto& [line, text] : detail::readLines(csv)) {
    const std::string t = core::trim(text);
    if (t[0] == '#') continue;
    const auto f = core::split(t, ",");
    if (f.size() < 2) throw InputError(where(csv, line) + ": expected 'timestamp_ns,filename'");
    auto ns = core::parseInt(f[0]);
    if (!ns) throw InputError(where(csv, line) + ": '" + f[0] + "' is not a ns time stamp");
    if (!out.empty() && *ns <= out.back().first) {
      notes.push_back(where(csv, line) + ": time stamp not after the previous one; frame skipped");
      continue;
    }
    out.emplace_back(*ns, core::trim(f[1]));
  }
  return out;
}

}  // namespace

ImportResult importEuroc(const std::string& folder_in, const std::string& out_rawlog,
                         const std::string& gt_path, const std::string& gt_frame,
                         const ImportParams& params) {
  if (gt_frame != "camera" && gt_frame != "body")
    throw core::ConfigError("--gt-frame must be 'camera' or 'body', not '" + gt_frame + "'");
  detail::requireFolder(folder_in, "EuRoC");
  fs::path mav = folder_in;
  if (fs::is_directory(mav / "mav0")) mav /= "mav0";
  for (const char* sub : {"cam0", "cam1"})
    if (!fs::is_directory(mav / sub))
      throw InputError((mav / sub).string() +
                       ": missing; an EuRoC ASL folder holds mav0/cam0, mav0/cam1, mav0/imu0");

  ImportResult result;
  result.rawlog_path = out_rawlog;
  const EurocCamera cam0 = readCamera((mav / "cam0" / "sensor.yaml").string());
  const EurocCamera cam1 = readCamera((mav / "cam1" / "sensor.yaml").string());
  const auto left = readImageList((mav / "cam0" / "data.csv").string(), result.notes);
  const auto right = readImageList((mav / "cam1" / "data.csv").string(), result.notes);
  std::map<int64_t, std::string> right_by_time(right.begin(), right.end());

  const Eigen::Isometry3d T_B_C0 = cam0.T_BS;
  const Eigen::Isometry3d T_C0_C1 = cam0.T_BS.inverse() * cam1.T_BS;

  RawlogWriter writer(out_rawlog);
  detail::TimeOrderedWriter ordered;
  size_t unmatched = 0;
  int64_t first_ns = 0, last_ns = 0;
  bool any = false;
  for (const auto& [ns, name] : left) {
    auto it = right_by_time.find(ns);
    if (it == right_by_time.end()) {
      ++unmatched;
      continue;
    }
    const fs::path lp = mav / "cam0" / "data" / name, rp = mav / "cam1" / "data" / it->second;
    detail::requireFile(lp.string(), "left image");
    detail::requireFile(rp.string(), "right image");
    auto obs = mrpt::obs::CObservationStereoImages::Create();
    obs->sensorLabel = params.stereo_label;
    obs->timestamp = fromUnixNanoseconds(ns);
    const std::string base = std::to_string(ns);
    obs->imageLeft.setExternalStorage(detail::copyImage(writer, lp.string(), base + "_left.png"));
    obs->imageRight.setExternalStorage(detail::copyImage(writer, rp.string(), base + "_right.png"));
    obs->hasImageRight = true;
    obs->leftCamera = toTCamera(cam0, "cam0");
    obs->rightCamera = toTCamera(cam1, "cam1");
    obs->cameraPose = mrpt::poses::CPose3DQuat(toMrptPose(T_B_C0));
    obs->rightCameraPose = mrpt::poses::CPose3DQuat(toMrptPose(T_C0_C1));
    ordered.add(obs, 1);
    if (!any) first_ns = ns;
    last_ns = ns;
    any = true;
  }
  if (!any) throw InputError((mav / "cam0" / "data.csv").string() + ": no stereo pair with matching time stamps in cam1");
  if (unmatched)
    result.notes.push_back(std::to_string(unmatched) + " cam0 frames without a cam1 frame at the same time stamp were skipped");
  if (right.size() > left.size() - unmatched)
    result.notes.push_back(std::to_string(right.size() - (left.size() - unmatched)) +
                           " cam1 frames without a cam0 partner were skipped");

  const bool all = params.imu_margin_s < 0;
  const int64_t margin_ns = static_cast<int64_t>(std::max(0.0, params.imu_margin_s) * 1e9);
  auto inWindow = [&](int64_t ns) { return all || (ns >= first_ns - margin_ns && ns <= last_ns + margin_ns); };

  // IMU (optional: a folder without imu0 imports as stereo only).
  const fs::path imu_csv = mav / "imu0" / "data.csv";
  if (fs::exists(imu_csv)) {
    mrpt::poses::CPose3D imu_pose;
    const fs::path imu_yaml = mav / "imu0" / "sensor.yaml";
    if (fs::exists(imu_yaml)) {
      const cv::FileStorage fs = openYaml(imu_yaml.string());
      try {
        imu_pose = toMrptPose(sensorPose(fs.root(), imu_yaml.string()));
      } catch (const core::Error&) {
        throw;
      } catch (const std::exception& e) {
        throw InputError(imu_yaml.string() + ": unexpected YAML structure (" + std::string(e.what()).substr(0, 160) + ")");
      }
    }
    int64_t prev = 0;
    const auto imu_lines = detail::readLines(imu_csv.string());
    for (const auto& [line, text] : imu_lines) {
      const std::string t = core::trim(text);
      if (t[0] == '#') continue;
      const auto f = core::split(t, ",");
      if (f.size() != 7 && line == imu_lines.back().first) {
        result.notes.push_back(where(imu_csv.string(), line) +
                               ": truncated last line (" + std::to_string(f.size()) +
                               " of 7 columns) skipped");
        continue;
      }
      if (f.size() != 7)
        throw InputError(where(imu_csv.string(), line) + ": expected 7 columns, found " + std::to_string(f.size()));
      auto ns = core::parseInt(f[0]);
      if (!ns) throw InputError(where(imu_csv.string(), line) + ": '" + f[0] + "' is not a ns time stamp");
      if (*ns <= prev) {
        result.notes.push_back(where(imu_csv.string(), line) + ": IMU time stamp not increasing; sample skipped");
        continue;
      }
      prev = *ns;
      if (!inWindow(*ns)) continue;
      double v[6];
      for (int i = 0; i < 6; ++i) {
        auto d = core::parseDouble(f[i + 1]);
        if (!d) throw InputError(where(imu_csv.string(), line) + ": '" + f[i + 1] + "' is not a number");
        v[i] = *d;
      }
      auto imu = mrpt::obs::CObservationIMU::Create();
      imu->sensorLabel = params.imu_label;
      imu->timestamp = fromUnixNanoseconds(*ns);
      imu->sensorPose = imu_pose;
      imu->set(mrpt::obs::IMU_WX, v[0]);
      imu->set(mrpt::obs::IMU_WY, v[1]);
      imu->set(mrpt::obs::IMU_WZ, v[2]);
      imu->set(mrpt::obs::IMU_X_ACC, v[3]);
      imu->set(mrpt::obs::IMU_Y_ACC, v[4]);
      imu->set(mrpt::obs::IMU_Z_ACC, v[5]);
      ordered.add(imu, 0);
    }
  } else {
    result.notes.push_back(imu_csv.string() + " not found: imported without IMU");
  }
  ordered.writeTo(writer, result);
  writer.close();

  if (!gt_path.empty()) {
    const fs::path gt_csv = mav / "state_groundtruth_estimate0" / "data.csv";
    detail::requireFile(gt_csv.string(), "EuRoC ground truth");
    Trajectory gt;
    for (const auto& p : readEurocGroundTruth(gt_csv.string())) {
      const int64_t ns = static_cast<int64_t>(std::llround(p.time_s * 1e9));
      if (!inWindow(ns)) continue;
      StampedPose q = p;
      if (gt_frame == "camera") q.pose = p.pose * T_B_C0;
      gt.push_back(q);
    }
    writeTum(gt_path, gt);
    result.gt_path = gt_path;
    result.gt_poses = gt.size();
  }
  return result;
}

}  // namespace orbis::io
