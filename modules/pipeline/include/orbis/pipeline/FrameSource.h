/** \file FrameSource.h
 * The first stage of a run: streams a rawlog in log order (never loading it whole), and for each
 * observation of the camera's label decodes the images, rectifies a stereo pair (or undistorts a
 * monocular image) when the log's calibration needs it and extracts the frame's features; the
 * GPS and IMU observations of their labels pass through as they come. Calibration is read from
 * the first camera observation.
 */
#pragma once

#include <mrpt/obs/CObservation.h>
#include <opencv2/core.hpp>

#include <mrpt/img/TStereoCamera.h>
#include <mrpt/obs/CObservationImage.h>

#include <atomic>
#include <optional>
#include <functional>
#include <string>
#include <vector>

#include "orbis/features/OrbExtractor.h"
#include "orbis/features/StereoMatcher.h"
#include "orbis/inertial/Imu.h"
#include "orbis/io/Gps.h"
#include "orbis/map/Frame.h"

namespace orbis::pipeline {

/** Calibration of the camera as the tracker needs it, with rectification maps if needed. */
struct Rectification {
  map::Camera camera;
  bool needed = false;
  cv::Mat map_lx, map_ly, map_rx, map_ry;
  Eigen::Matrix3d R_rect_left = Eigen::Matrix3d::Identity();  ///< X_rect = R X_left
  Eigen::Isometry3d T_vehicle_left = Eigen::Isometry3d::Identity();  ///< the (left) camera on the vehicle
  /** The rectified left camera on the vehicle (the camera of the tracker's poses). */
  Eigen::Isometry3d T_vehicle_rect() const {
    Eigen::Isometry3d T = T_vehicle_left;
    T.linear() = T_vehicle_left.linear() * R_rect_left.transpose();
    return T;
  }
};

/** A camera frame ready for tracking. */
struct PreparedFrame {
  long index = -1;  ///< among the camera's observations
  double time_s = 0;
  map::Frame frame;
  size_t features = 0, stereo = 0, close_stereo = 0;  ///< keypoints, stereo matches, those closer than the close threshold
  double ms_extract = 0, ms_stereo = 0;
  bool first = false;  ///< the first frame: rectification() is valid from here on
};

/** Frames the source left out, one message each (its path or log object first). */
struct SkippedFrames {
  std::vector<std::string> missing_image;  ///< an image file was missing
  std::vector<std::string> time_order;     ///< the time was not after the previous frame's
  std::vector<std::string> unpaired;       ///< a pair's image without its partner within the tolerance
};

struct SourceOptions {
  std::string camera_label, gps_label, imu_label;
  /** A stereo pair recorded as two CObservationImage: camera_label is the left camera's,
   * right_label the right one's (empty: camera_label is a stereo or a monocular camera). A left
   * and a right image within pair_tolerance_s make a frame at the left image's time. */
  std::string right_label;
  double pair_tolerance_s = 0.005;
  /** [sensors] calibration_file: replaces the stereo observations' own calibration (or, for a
   * pair of two images, the images' calibration and the cameras' recorded poses)... */
  std::optional<mrpt::img::TStereoCamera> stereo_calibration;
  /** ... or the monocular images'. */
  std::optional<mrpt::img::TCamera> mono_calibration;
  bool monocular = false;
  int skip_frames = 0, max_frames = 0;  ///< max 0 = all
  bool skip_missing_images = true;      ///< a frame whose image file is missing is skipped (else an InputError)
};

class FrameSource {
 public:
  struct Handlers {
    std::function<bool(PreparedFrame&&)> frame;  ///< false: stop
    std::function<void(const io::GpsFix&, const Eigen::Vector3d& antenna_in_vehicle)> gps;
    std::function<void(const inertial::ImuSample&)> imu;
    /** Every observation's time stamp (the log's clock, for the synchroniser). */
    std::function<void(double time_s)> time;
  };
  FrameSource(std::string rawlog, SourceOptions options, const features::OrbExtractor& orb, const features::StereoMatcher& stereo);
  /** Streams to the handlers until the end of the log, a handler's false or `stop`. Throws
   * core::InputError (naming the object) on a corrupt log, a missing image or a bad calibration. */
  void stream(const Handlers& handlers, const std::atomic<bool>* stop = nullptr);
  /** Valid once the first frame was produced. */
  const Rectification& rectification() const { return rect_; }
  const SkippedFrames& skipped() const { return skipped_; }

 private:
  PreparedFrame prepare(const mrpt::obs::CObservation::Ptr& obs, long index, const std::string& where);
  /** Paired stereo: keeps `image` as the latest left or right one; returns the stereo observation
   * when it completes a pair (the older unpaired image is counted). */
  mrpt::obs::CObservation::Ptr pairImage(const mrpt::obs::CObservationImage::Ptr& image, bool left, const std::string& where);
  mrpt::obs::CObservationImage::Ptr pending_left_, pending_right_;
  std::string pending_left_where_, pending_right_where_;
  std::string rawlog_;
  SourceOptions options_;
  const features::OrbExtractor& orb_;
  const features::StereoMatcher& stereo_;
  Rectification rect_;
  bool calibrated_ = false;
  /** Records a skipped frame; the first five are also warnings. */
  static void skip(std::vector<std::string>& list, std::string what, long index);
  SkippedFrames skipped_;
  double last_frame_time_s_ = -1e300;
  bool external_found_ = false;  ///< an external image file of the log was found
};

}  // namespace orbis::pipeline
