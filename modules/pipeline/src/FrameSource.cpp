#include "orbis/pipeline/FrameSource.h"

#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/io/Calibration.h"
#include "orbis/io/PoseConversions.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"

namespace orbis::pipeline {

namespace {

cv::Mat distortionOf(const mrpt::img::TCamera& c) {
  cv::Mat d(1, 5, CV_64F);
  d.at<double>(0) = c.k1();
  d.at<double>(1) = c.k2();
  d.at<double>(2) = c.p1();
  d.at<double>(3) = c.p2();
  d.at<double>(4) = c.k3();
  return d;
}

Rectification calibrate(const mrpt::obs::CObservationStereoImages& obs, const std::string& where) {
  Rectification r;
  const auto& L = obs.leftCamera;
  const auto& R = obs.rightCamera;
  const mrpt::poses::CPose3D T_lr(obs.rightCameraPose);
  const bool distorted = L.distortion != mrpt::img::DistortionModel::none &&
                         (L.k1() != 0 || L.k2() != 0 || L.p1() != 0 || L.p2() != 0 || R.k1() != 0 || R.k2() != 0);
  const bool rotated = std::abs(T_lr.yaw()) > 1e-9 || std::abs(T_lr.pitch()) > 1e-9 || std::abs(T_lr.roll()) > 1e-9 ||
                       std::abs(T_lr.y()) > 1e-6 || std::abs(T_lr.z()) > 1e-6;
  if (!obs.hasImageRight) throw core::InputError(where + ": stereo observation without a right image");
  for (const auto& [cam, which] : {std::pair{&L, "left camera"}, std::pair{&R, "right camera"}})
    if (const std::string problem = io::calibrationProblem(*cam, which); !problem.empty()) throw core::InputError(where + ": " + problem);
  if (L.ncols != R.ncols || L.nrows != R.nrows)
    throw core::InputError(where + ": left and right calibrations have different image sizes (" + std::to_string(L.ncols) + "x" +
                           std::to_string(L.nrows) + ", " + std::to_string(R.ncols) + "x" + std::to_string(R.nrows) + ")");
  if (L.distortion == mrpt::img::DistortionModel::kannala_brandt)
    throw core::InputError(where + ": fisheye (Kannala-Brandt) stereo is not supported yet");
  r.camera.width = static_cast<int>(L.ncols);
  r.camera.height = static_cast<int>(L.nrows);
  if (!distorted && !rotated) {
    r.camera.fx = L.fx();
    r.camera.fy = L.fy();
    r.camera.cx = L.cx();
    r.camera.cy = L.cy();
    r.camera.baseline_m = T_lr.x();
    if (!(r.camera.baseline_m > 0)) throw core::InputError(where + ": right camera is not to the right of the left one");
    return r;
  }
  // Unrectified pair: rectify (OpenCV convention: X_right = R X_left + T).
  r.needed = true;
  const cv::Matx33d K1(L.fx(), 0, L.cx(), 0, L.fy(), L.cy(), 0, 0, 1), K2(R.fx(), 0, R.cx(), 0, R.fy(), R.cy(), 0, 0, 1);
  const mrpt::poses::CPose3D T_rl = -T_lr;
  mrpt::math::CMatrixDouble33 rot = T_rl.getRotationMatrix();
  cv::Matx33d Rm;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) Rm(i, j) = rot(i, j);
  const cv::Vec3d T(T_rl.x(), T_rl.y(), T_rl.z());
  cv::Mat R1, R2, P1, P2, Q;
  const cv::Size size(static_cast<int>(L.ncols), static_cast<int>(L.nrows));
  cv::stereoRectify(K1, distortionOf(L), K2, distortionOf(R), size, Rm, T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0);
  cv::initUndistortRectifyMap(K1, distortionOf(L), R1, P1, size, CV_32FC1, r.map_lx, r.map_ly);
  cv::initUndistortRectifyMap(K2, distortionOf(R), R2, P2, size, CV_32FC1, r.map_rx, r.map_ry);
  r.camera.fx = P1.at<double>(0, 0);
  r.camera.fy = P1.at<double>(1, 1);
  r.camera.cx = P1.at<double>(0, 2);
  r.camera.cy = P1.at<double>(1, 2);
  r.camera.baseline_m = -P2.at<double>(0, 3) / P2.at<double>(0, 0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.R_rect_left(i, j) = R1.at<double>(i, j);
  return r;
}

/** A monocular camera: the pinhole model, with undistortion maps when the log has distortion. */
Rectification calibrateMono(const mrpt::obs::CObservationImage& obs, const std::string& where) {
  Rectification r;
  const auto& C = obs.cameraParams;
  if (C.distortion == mrpt::img::DistortionModel::kannala_brandt)
    throw core::InputError(where + ": fisheye (Kannala-Brandt) cameras are not supported yet");
  if (const std::string problem = io::calibrationProblem(C, "camera"); !problem.empty()) throw core::InputError(where + ": " + problem);
  r.camera.width = static_cast<int>(C.ncols);
  r.camera.height = static_cast<int>(C.nrows);
  r.camera.fx = C.fx();
  r.camera.fy = C.fy();
  r.camera.cx = C.cx();
  r.camera.cy = C.cy();
  r.camera.baseline_m = 0;
  const bool distorted = C.distortion != mrpt::img::DistortionModel::none &&
                         (C.k1() != 0 || C.k2() != 0 || C.p1() != 0 || C.p2() != 0 || C.k3() != 0);
  if (distorted) {
    r.needed = true;
    const cv::Matx33d K(C.fx(), 0, C.cx(), 0, C.fy(), C.cy(), 0, 0, 1);
    cv::initUndistortRectifyMap(K, distortionOf(C), cv::Matx33d::eye(), K, cv::Size(r.camera.width, r.camera.height), CV_32FC1,
                                r.map_lx, r.map_ly);
  }
  return r;
}

/** A camera whose images carry MRPT's empty calibration (io::uncalibrated). */
core::InputError noCalibration(const std::string& where, const std::string& label) {
  return core::InputError(where + ": camera " + label + " has no calibration in the log (as rawlog-grabber records a "
                          "CCameraSensor): give one in [sensors] calibration_file");
}

/** An image file of the log that is not there; `folder`: not even its folder. */
struct MissingImage : core::InputError {
  MissingImage(const std::string& what, bool whole_folder) : core::InputError(what), folder(whole_folder) {}
  bool folder;
};

/** Before MRPT tries to load an external image: its file must exist, and the error starts with
 * the path. `images_dir`: the log's `<stem>_Images` folder; `loaded_before`: an external image of
 * the log was found before (then a missing file is that file's problem, not the folder's). */
void checkExternalImage(const mrpt::img::CImage& img, const std::string& where, const std::string& images_dir, bool loaded_before) {
  if (!img.isExternallyStored()) return;
  const std::filesystem::path file = img.getExternalStorageFileAbsolutePath();
  std::error_code ec;
  if (std::filesystem::exists(file, ec)) return;
  const std::filesystem::path dir = file.parent_path();
  if (!loaded_before && (!std::filesystem::is_directory(images_dir, ec) || !std::filesystem::is_directory(dir, ec)))
    throw MissingImage((std::filesystem::is_directory(images_dir, ec) ? dir.string() : images_dir) +
                           ": the folder of the log's external images does not exist (" + where + " refers to " +
                           img.getExternalStorageFile() + "; Orbis looks in <log name>_Images/ beside the log, else in the log's own folder)",
                       true);
  throw MissingImage(file.string() + ": image file missing (" + where + ")", false);
}

cv::Mat grey(const mrpt::img::CImage& img, const std::string& where, const std::string& images_dir, bool& loaded_before) {
  checkExternalImage(img, where, images_dir, loaded_before);
  if (img.isExternallyStored()) loaded_before = true;
  cv::Mat m;
  try {
    m = img.asCvMat<cv::Mat>(mrpt::img::SHALLOW_COPY);
  } catch (const std::exception& e) {
    throw core::InputError(where + ": cannot load image: " + std::string(e.what()).substr(0, 200));
  }
  if (m.empty()) throw core::InputError(where + ": empty image (missing external image file?)");
  cv::Mat g;
  if (m.channels() == 3)
    cv::cvtColor(m, g, cv::COLOR_BGR2GRAY);
  else
    g = m.clone();
  return g;
}
}  // namespace

FrameSource::FrameSource(std::string rawlog, SourceOptions options, const features::OrbExtractor& orb,
                         const features::StereoMatcher& stereo)
    : rawlog_(std::move(rawlog)), options_(std::move(options)), orb_(orb), stereo_(stereo) {}

PreparedFrame FrameSource::prepare(const mrpt::obs::CObservation::Ptr& observation, long index, const std::string& where) {
  const bool mono = options_.monocular;
  auto obs = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(observation);
  auto mono_obs = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(observation);
  PreparedFrame p;
  // The images first: a frame skipped for a missing image does not count as the first one.
  const std::string images_dir = io::defaultImagesDir(rawlog_);
  cv::Mat left = grey(mono ? mono_obs->image : obs->imageLeft, where, images_dir, external_found_), right;
  if (mono) {
    mono_obs->image.unload();
  } else {
    right = grey(obs->imageRight, where, images_dir, external_found_);
    obs->imageLeft.unload();
    obs->imageRight.unload();
  }
  if (!mono && options_.stereo_calibration) {
    obs->leftCamera = options_.stereo_calibration->leftCamera;
    obs->rightCamera = options_.stereo_calibration->rightCamera;
    obs->rightCameraPose = mrpt::poses::CPose3DQuat(mrpt::poses::CPose3D(options_.stereo_calibration->rightCameraPose));
  }
  if (mono && options_.mono_calibration) mono_obs->cameraParams = *options_.mono_calibration;
  if (!calibrated_) {
    if (io::uncalibrated(mono ? mono_obs->cameraParams : obs->leftCamera)) throw noCalibration(where, observation->sensorLabel);
    rect_ = mono ? calibrateMono(*mono_obs, where) : calibrate(*obs, where);
    rect_.T_vehicle_left = mono ? io::toEigen(mono_obs->cameraPose) : io::toEigen(mrpt::poses::CPose3D(obs->cameraPose));
    calibrated_ = true;
    char line[256];
    std::snprintf(line, sizeof(line), "camera %dx%d px, fx %.2f fy %.2f cx %.2f cy %.2f px%s%s", rect_.camera.width, rect_.camera.height,
                  rect_.camera.fx, rect_.camera.fy, rect_.camera.cx, rect_.camera.cy,
                  mono ? "" : (", baseline " + std::to_string(rect_.camera.baseline_m) + " m").c_str(),
                  rect_.needed ? (mono ? ", undistorted" : ", rectified") : "");
    core::logInfo(line);
    p.first = true;
  }
  const Rectification& r = rect_;
  if (left.cols != r.camera.width || left.rows != r.camera.height)
    throw core::InputError(where + ": image size " + std::to_string(left.cols) + "x" + std::to_string(left.rows) +
                           " differs from the calibration's " + std::to_string(r.camera.width) + "x" +
                           std::to_string(r.camera.height));
  if (r.needed) {  // rectify a stereo pair, undistort a monocular image
    cv::Mat l2, r2;
    cv::remap(left, l2, r.map_lx, r.map_ly, cv::INTER_LINEAR);
    left = l2;
    if (!mono) {
      cv::remap(right, r2, r.map_rx, r.map_ry, cv::INTER_LINEAR);
      right = r2;
    }
  }
  p.index = index;
  p.time_s = io::toUnixSeconds(observation->timestamp);
  p.frame = mono ? map::makeMonoFrame(index, p.time_s, left, r.camera, orb_, &p.ms_extract)
                 : map::makeStereoFrame(index, p.time_s, left, right, r.camera, orb_, stereo_, &p.ms_extract, &p.ms_stereo);
  p.features = p.frame.size();
  for (double d : p.frame.depth_m) p.stereo += d > 0 ? 1 : 0;
  for (bool c : p.frame.close) p.close_stereo += c ? 1 : 0;
  return p;
}

mrpt::obs::CObservation::Ptr FrameSource::pairImage(const mrpt::obs::CObservationImage::Ptr& image, bool left, const std::string& where) {
  auto& pending = left ? pending_left_ : pending_right_;
  auto& pending_where = left ? pending_left_where_ : pending_right_where_;
  if (pending)  // a second image of the same camera before its partner came: the first has none
    skip(skipped_.unpaired, pending_where + std::string(": ") + (left ? "left" : "right") + " image without a partner before the next one", -1);
  pending = image;
  pending_where = where;
  if (!pending_left_ || !pending_right_) return nullptr;
  const double tl = io::toUnixSeconds(pending_left_->timestamp), tr = io::toUnixSeconds(pending_right_->timestamp);
  if (!(std::abs(tl - tr) <= options_.pair_tolerance_s)) {
    // The older one can no longer be paired (the log is in time order): count it, keep the newer.
    const bool drop_left = tl < tr;
    char gap[96];
    std::snprintf(gap, sizeof(gap), ": %s image %.1f ms from the nearest %s one", drop_left ? "left" : "right",
                  1000 * std::abs(tl - tr), drop_left ? "right" : "left");
    skip(skipped_.unpaired, (drop_left ? pending_left_where_ : pending_right_where_) + gap + " (beyond [sensors] stereo_pair_tolerance_ms)", -1);
    (drop_left ? pending_left_ : pending_right_).reset();
    return nullptr;
  }
  auto stereo = mrpt::obs::CObservationStereoImages::Create();
  stereo->sensorLabel = pending_left_->sensorLabel;
  stereo->timestamp = pending_left_->timestamp;
  stereo->imageLeft = pending_left_->image;
  stereo->imageRight = pending_right_->image;
  stereo->hasImageRight = true;
  stereo->cameraPose = mrpt::poses::CPose3DQuat(pending_left_->cameraPose);
  if (!options_.stereo_calibration) {
    for (const auto* img : {&pending_left_, &pending_right_})
      if (io::uncalibrated((*img)->cameraParams))
        throw noCalibration(*img == pending_left_ ? pending_left_where_ : pending_right_where_, (*img)->sensorLabel);
    // (With a calibration file, prepare() puts it in.)
    stereo->leftCamera = pending_left_->cameraParams;
    stereo->rightCamera = pending_right_->cameraParams;
    // The right camera in the left one's frame, from the poses the two cameras were recorded with.
    stereo->rightCameraPose = mrpt::poses::CPose3DQuat(pending_right_->cameraPose - pending_left_->cameraPose);
  }
  pending_left_.reset();
  pending_right_.reset();
  return stereo;
}

void FrameSource::skip(std::vector<std::string>& list, std::string what, long index) {
  list.push_back(std::move(what));
  if (list.size() <= 5)
    core::logWarn(list.back() + (index >= 0 ? ": frame " + std::to_string(index) + " skipped" : std::string(": left out")) +
                  (list.size() == 5 ? " (further ones are counted in summary.json)" : ""));
}

void FrameSource::stream(const Handlers& h, const std::atomic<bool>* stop) {
  io::RawlogReader reader(rawlog_);
  io::RawlogItem item;
  long index = -1;
  int produced = 0;
  const bool mono = options_.monocular;
  while (reader.next(item)) {
    io::absolutiseImages(item, reader.imagesDir());
    if (stop && stop->load()) return;
    if (!item.observation) continue;
    mrpt::obs::CObservation::Ptr o = item.observation;
    if (h.time) h.time(io::toUnixSeconds(o->timestamp));
    const std::string label = o->sensorLabel;
    const bool paired = !options_.right_label.empty();
    if (label != options_.camera_label && !(paired && label == options_.right_label)) {
      if (label == options_.gps_label && h.gps) {
        if (auto gps = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(o)) {
          io::GpsFix fix;
          if (auto f = io::extractGpsFix(*gps)) fix = *f;
          fix.time_s = io::toUnixSeconds(gps->timestamp);  // a message without position is counted too
          h.gps(fix, Eigen::Vector3d(gps->sensorPose.x(), gps->sensorPose.y(), gps->sensorPose.z()));
        }
      } else if (label == options_.imu_label && h.imu) {
        if (auto imu = std::dynamic_pointer_cast<mrpt::obs::CObservationIMU>(o)) {
          using namespace mrpt::obs;
          inertial::ImuSample s;
          s.time_s = io::toUnixSeconds(imu->timestamp);
          s.has_gyro = imu->has(IMU_WX) && imu->has(IMU_WY) && imu->has(IMU_WZ);
          if (s.has_gyro) s.gyro_rad_s = Eigen::Vector3d(imu->get(IMU_WX), imu->get(IMU_WY), imu->get(IMU_WZ));
          s.has_accel = imu->has(IMU_X_ACC) && imu->has(IMU_Y_ACC) && imu->has(IMU_Z_ACC);
          if (s.has_accel) s.accel_m_s2 = Eigen::Vector3d(imu->get(IMU_X_ACC), imu->get(IMU_Y_ACC), imu->get(IMU_Z_ACC));
          s.R_vehicle_imu = io::toEigen(imu->sensorPose).linear();
          h.imu(s);
        }
      }
      continue;
    }
    if (paired) {
      // Two monocular cameras make the stereo pair: a frame once both images of one instant came.
      auto image = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(o);
      if (!image) continue;
      o = pairImage(image, label == options_.camera_label, rawlog_ + ": object #" + std::to_string(item.object_index));
      if (!o) continue;
    }
    const bool is_camera = mono ? static_cast<bool>(std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(o))
                                : static_cast<bool>(std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(o));
    if (!is_camera) continue;
    ++index;
    if (index < options_.skip_frames) continue;
    if (options_.max_frames > 0 && produced >= options_.max_frames) return;
    const double t = io::toUnixSeconds(o->timestamp);
    if (!std::isfinite(t) || t <= last_frame_time_s_) {
      // A camera clock that jumped back (or repeats): such a frame cannot be put in time order
      // with the others (a trajectory must have increasing times), so it is left out.
      char times[128];
      std::snprintf(times, sizeof(times), ": time %.6f s is not after the previous frame's (%.6f s)", t, last_frame_time_s_);
      skip(skipped_.time_order, rawlog_ + ": object #" + std::to_string(item.object_index) + times, index);
      continue;
    }
    PreparedFrame p;
    try {
      p = prepare(o, index, rawlog_ + ": object #" + std::to_string(item.object_index));
    } catch (const MissingImage& e) {
      // One lost image file costs its frame, not the run (the tracker sees a gap in time); a
      // missing folder, or [run] missing_images = stop, ends it.
      if (e.folder || !options_.skip_missing_images) throw;
      skip(skipped_.missing_image, e.what(), index);
      continue;
    }
    ++produced;
    last_frame_time_s_ = t;
    if (!h.frame(std::move(p))) return;
  }
  for (const auto& [img, where] : {std::pair{&pending_left_, &pending_left_where_}, std::pair{&pending_right_, &pending_right_where_}})
    if (*img) skip(skipped_.unpaired, *where + ": the log ends before its partner image", -1);
}

}  // namespace orbis::pipeline
