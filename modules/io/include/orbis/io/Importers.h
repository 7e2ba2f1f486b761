/** \file Importers.h
 * Converters from dataset folders to MRPT rawlogs (observations-only, time-ordered, images in
 * `<out>_Images/`), with ground truth to TUM. Each throws InputError naming the file and line of
 * the first problem it cannot work around; what it works around is listed in ImportResult::notes.
 */
#pragma once

#include <map>
#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::io {

struct ImportParams : core::ParamsBase<ImportParams> {
  std::string stereo_label = "STEREO";
  std::string camera_label = "CAMERA";
  std::string imu_label = "IMU";
  std::string gps_label = "GPS";
  double imu_margin_s = 1.0;         ///< EuRoC: IMU/GT kept this long around the images (-1 = all)
  double kitti_rate_hz = 10.0;       ///< KITTI without times.txt
  int oxts_imu_rate_hz = 100;        ///< KITTI OXTS: IMU from oxts_100hz (100) or oxts (10)
  double images_period_s = 1.0;      ///< photos without EXIF time: spacing
  double camera_fx_px = 0, camera_fy_px = 0, camera_cx_px = 0, camera_cy_px = 0;  ///< 0 = EXIF
  double camera_sensor_width_mm = 0;  ///< 0 = from EXIF focal-plane resolution or 35 mm focal
  double gps_sigma_default_m = 0;     ///< photos: horizontal sigma to record (0 = none)
  int jpeg_quality = 95;              ///< unused for copied files; for re-encoded images

  std::string section() const override { return "import"; }
  std::string description() const override {
    return "Options of 'orbis import' (labels given to imported sensors, dataset quirks)";
  }
  void describe(core::ParamTable& t) override;
};

struct ImportResult {
  std::string rawlog_path;
  std::string gt_path;                       ///< "" when no ground truth was written
  std::map<std::string, size_t> count_by_label;
  double first_time_s = 0, last_time_s = 0;
  size_t gt_poses = 0;
  std::vector<std::string> notes;            ///< warnings worth a line each

  size_t total() const;
};

/** EuRoC ASL folder (the one holding mav0/, or mav0 itself). `gt_frame`: "camera" (left camera
 * pose: body pose composed with cam0's T_BS) or "body". */
ImportResult importEuroc(const std::string& folder, const std::string& out_rawlog,
                         const std::string& gt_path, const std::string& gt_frame,
                         const ImportParams& params);
/** KITTI odometry sequence folder (image_0/1 or image_l/r, calib.txt, times.txt, poses.txt). */
ImportResult importKitti(const std::string& folder, const std::string& out_rawlog,
                         const std::string& gt_path, const ImportParams& params);
/** KITTI raw drive folder holding oxts/ (and optionally oxts_100hz/), or an oxts folder. GT: the
 * OXTS solution in a local ENU frame at the first fix. */
ImportResult importKittiOxts(const std::string& folder, const std::string& out_rawlog,
                             const std::string& gt_path, const ImportParams& params);
/** Folder of photos (JPEG) with EXIF GPS: mono images plus GPS fixes. */
ImportResult importImages(const std::string& folder, const std::string& out_rawlog,
                          const ImportParams& params);
/** CSV GPS and/or IMU logs (files, or a folder holding gps.csv / imu.csv); see doc/formats.md. */
ImportResult importCsv(const std::vector<std::string>& inputs, const std::string& out_rawlog,
                       const ImportParams& params);

}  // namespace orbis::io
