// KITTI odometry sequence folder -> rawlog of rectified stereo pairs; poses.txt -> TUM.
#include <mrpt/obs/CObservationStereoImages.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "ImportCommon.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;

namespace orbis::io {
namespace {
using core::InputError;
using core::where;

/** Reads projection rows from calib.txt, labelled ("P0: ...") or not (first rows in order). */
std::vector<std::array<double, 12>> readProjections(const std::string& path) {
  detail::requireFile(path, "KITTI calib.txt");
  std::vector<std::array<double, 12>> labelled(4), unlabelled;
  std::vector<bool> have(4, false);
  bool any_label = false;
  for (const auto& [line, text] : detail::readLines(path)) {
    std::string t = core::trim(text);
    int index = -1;
    const size_t colon = t.find(':');
    if (colon != std::string::npos) {
      const std::string label = core::trim(t.substr(0, colon));
      t = t.substr(colon + 1);
      if (label.size() == 2 && label[0] == 'P' && label[1] >= '0' && label[1] <= '3')
        index = label[1] - '0';
      else
        continue;  // Tr:, R0_rect: and others are not needed here
      any_label = true;
    }
    const auto f = core::split(t, " \t", true);
    if (f.size() != 12)
      throw InputError(where(path, line) + ": expected 12 numbers per projection row, found " +
                       std::to_string(f.size()));
    std::array<double, 12> p{};
    for (int i = 0; i < 12; ++i) {
      auto v = core::parseDouble(f[i]);
      if (!v) throw InputError(where(path, line) + ": '" + f[i] + "' is not a number");
      p[i] = *v;
    }
    if (index >= 0) {
      labelled[index] = p;
      have[index] = true;
    } else {
      unlabelled.push_back(p);
    }
  }
  if (any_label) {
    if (!have[0] || !have[1]) throw InputError(path + ": needs P0 and P1 rows");
    return {labelled[0], labelled[1]};
  }
  if (unlabelled.size() < 2) throw InputError(path + ": needs two projection rows (P0, P1)");
  return {unlabelled[0], unlabelled[1]};
}

std::vector<std::string> listImages(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string ext = core::toLower(e.path().extension().string());
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg"))
      names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}
}  // namespace

ImportResult importKitti(const std::string& folder, const std::string& out_rawlog,
                         const std::string& gt_path, const ImportParams& params) {
  detail::requireFolder(folder, "KITTI sequence");
  const fs::path root(folder);
  fs::path left_dir, right_dir;
  for (auto [l, r] : {std::pair{"image_0", "image_1"}, std::pair{"image_l", "image_r"},
                      std::pair{"image_2", "image_3"}}) {
    if (fs::is_directory(root / l) && fs::is_directory(root / r)) {
      left_dir = root / l;
      right_dir = root / r;
      break;
    }
  }
  if (left_dir.empty())
    throw InputError(folder + ": no image_0/image_1 (or image_l/image_r) folders");

  const auto P = readProjections((root / "calib.txt").string());
  const double fx = P[0][0], cx = P[0][2], fy = P[0][5], cy = P[0][6];
  if (!(fx > 0 && fy > 0)) throw InputError((root / "calib.txt").string() + ": non-positive focal length");
  const double baseline_m = -(P[1][3] - P[0][3]) / P[1][0];
  if (!(baseline_m > 0))
    throw InputError((root / "calib.txt").string() + ": P1 gives a non-positive baseline (" +
                     core::formatDouble(baseline_m) + " m)");

  const auto left = listImages(left_dir), right = listImages(right_dir);
  if (left.empty()) throw InputError(left_dir.string() + ": no images");
  if (left.size() != right.size())
    throw InputError(folder + ": " + std::to_string(left.size()) + " left but " +
                     std::to_string(right.size()) + " right images");

  ImportResult result;
  result.rawlog_path = out_rawlog;
  std::vector<double> times;
  const fs::path times_path = root / "times.txt";
  if (fs::exists(times_path)) {
    for (const auto& [line, text] : detail::readLines(times_path.string())) {
      auto v = core::parseDouble(text);
      if (!v) throw InputError(where(times_path.string(), line) + ": '" + core::trim(text) + "' is not a time");
      if (!times.empty() && *v <= times.back())
        throw InputError(where(times_path.string(), line) + ": time " + core::formatDouble(*v) +
                         " is not after the previous one");
      times.push_back(*v);
    }
    if (times.size() != left.size())
      throw InputError(times_path.string() + ": " + std::to_string(times.size()) +
                       " time stamps for " + std::to_string(left.size()) + " image pairs");
  } else {
    for (size_t i = 0; i < left.size(); ++i) times.push_back(i / params.kitti_rate_hz);
    result.notes.push_back("no times.txt: frames timed at " + core::formatDouble(params.kitti_rate_hz) + " Hz");
  }

  // Image size from the first image (PNG header via OpenCV would load it whole; MRPT does too).
  mrpt::img::CImage first;
  if (!first.loadFromFile((left_dir / left[0]).string()))
    throw InputError((left_dir / left[0]).string() + ": cannot read image");

  mrpt::img::TCamera cam;
  cam.ncols = static_cast<uint32_t>(first.getWidth());
  cam.nrows = static_cast<uint32_t>(first.getHeight());
  cam.setIntrinsicParamsFromValues(fx, fy, cx, cy);
  cam.distortion = mrpt::img::DistortionModel::none;
  cam.cameraName = "left";
  mrpt::img::TCamera cam_r = cam;
  cam_r.cameraName = "right";

  RawlogWriter writer(out_rawlog);
  detail::TimeOrderedWriter ordered;
  for (size_t i = 0; i < left.size(); ++i) {
    auto obs = mrpt::obs::CObservationStereoImages::Create();
    obs->sensorLabel = params.stereo_label;
    obs->timestamp = fromUnixSeconds(times[i]);
    char name[64];
    std::snprintf(name, sizeof(name), "%06zu", i);
    const std::string ext = fs::path(left[i]).extension().string();
    obs->imageLeft.setExternalStorage(
        detail::copyImage(writer, (left_dir / left[i]).string(), std::string(name) + "_left" + ext));
    obs->imageRight.setExternalStorage(detail::copyImage(
        writer, (right_dir / right[i]).string(), std::string(name) + "_right" + ext));
    obs->hasImageRight = true;
    obs->leftCamera = cam;
    obs->rightCamera = cam_r;
    obs->cameraPose = mrpt::poses::CPose3DQuat(detail::forwardCameraPose());
    obs->rightCameraPose = mrpt::poses::CPose3DQuat(mrpt::poses::CPose3D(baseline_m, 0, 0, 0, 0, 0));
    ordered.add(obs, 0);
  }
  ordered.writeTo(writer, result);
  writer.close();

  if (!gt_path.empty()) {
    const fs::path poses = root / "poses.txt";
    if (!fs::exists(poses)) {
      result.notes.push_back(poses.string() + " not found: no ground truth written");
    } else {
      Trajectory gt = readKitti(poses.string());
      if (gt.size() != times.size())
        throw InputError(poses.string() + ": " + std::to_string(gt.size()) + " poses for " +
                         std::to_string(times.size()) + " frames");
      for (size_t i = 0; i < gt.size(); ++i) gt[i].time_s = toUnixSeconds(fromUnixSeconds(times[i]));
      writeTum(gt_path, gt);
      result.gt_path = gt_path;
      result.gt_poses = gt.size();
    }
  }
  return result;
}

}  // namespace orbis::io
