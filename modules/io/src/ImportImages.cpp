// Folder of geo-tagged photos (UAV surveys, street images) -> rawlog of mono images and GNSS
// fixes from EXIF. Intrinsics from the INI, else from the EXIF focal length scaled to the size of
// the image actually read (photos are often downscaled after capture).
#include <mrpt/obs/CObservationImage.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "ImportCommon.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Exif.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Time.h"

namespace fs = std::filesystem;

namespace orbis::io {
namespace {
using core::InputError;

/** Sensor width in mm from the focal-plane resolution of the original capture. */
std::optional<double> sensorWidthMm(const ExifInfo& e) {
  if (!e.focal_plane_x_resolution || *e.focal_plane_x_resolution <= 0 || !e.pixel_x_dimension)
    return std::nullopt;
  double mm_per_unit = 25.4;
  if (e.focal_plane_resolution_unit == 3) mm_per_unit = 10.0;
  if (e.focal_plane_resolution_unit == 4) mm_per_unit = 1.0;
  return *e.pixel_x_dimension / *e.focal_plane_x_resolution * mm_per_unit;
}
}  // namespace

ImportResult importImages(const std::string& folder, const std::string& out_rawlog,
                          const ImportParams& params) {
  detail::requireFolder(folder, "photo");
  fs::path root(folder);
  if (fs::is_directory(root / "images") && !fs::exists(root / "images.txt")) {
    bool has_jpeg_here = false;
    for (const auto& e : fs::directory_iterator(root)) {
      const std::string ext = core::toLower(e.path().extension().string());
      has_jpeg_here = has_jpeg_here || ext == ".jpg" || ext == ".jpeg";
    }
    if (!has_jpeg_here) root /= "images";
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(root)) {
    const std::string ext = core::toLower(e.path().extension().string());
    if (e.is_regular_file() && (ext == ".jpg" || ext == ".jpeg")) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(root.string() + ": no JPEG photos");

  ImportResult result;
  result.rawlog_path = out_rawlog;
  RawlogWriter writer(out_rawlog);
  detail::TimeOrderedWriter ordered;

  size_t without_time = 0, without_gps = 0, from_gps_clock = 0;
  double previous_time = -1e300;
  std::string intrinsics_note;
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string path = files[i].string();
    const ExifInfo exif = readExif(path);
    mrpt::img::CImage image;
    if (!image.loadFromFile(path)) throw InputError(path + ": cannot decode image");
    const double width = static_cast<double>(image.getWidth());
    const double height = static_cast<double>(image.getHeight());

    // Time: GPS clock (UTC) when present, else DateTimeOriginal, else a fixed spacing.
    double time_s = 0;
    int64_t ns = 0;
    if (!exif.gps_date.empty() && exif.gps_time_of_day_s &&
        parseExifDateTime(exif.gps_date + " 00:00:00", ns)) {
      time_s = ns * 1e-9 + *exif.gps_time_of_day_s;
      ++from_gps_clock;
    } else if (!exif.date_time_original.empty() && parseExifDateTime(exif.date_time_original, ns)) {
      time_s = ns * 1e-9;
    } else {
      time_s = (previous_time > -1e299 ? previous_time : 0.0) + params.images_period_s;
      ++without_time;
    }
    if (time_s <= previous_time) {
      // EXIF times have 1 s resolution; equal stamps are spread, true reversals reported.
      if (previous_time - time_s > 1.0)
        result.notes.push_back(path + ": EXIF time goes back by " +
                               core::formatDouble(previous_time - time_s) + " s; re-timed after the previous photo");
      time_s = previous_time + 0.001;
    }
    previous_time = time_s;

    mrpt::img::TCamera cam;
    cam.ncols = static_cast<uint32_t>(width);
    cam.nrows = static_cast<uint32_t>(height);
    double fx = params.camera_fx_px;
    if (fx <= 0) {
      const double sensor_mm = params.camera_sensor_width_mm > 0
                                   ? params.camera_sensor_width_mm
                                   : sensorWidthMm(exif).value_or(0.0);
      if (exif.focal_length_mm && sensor_mm > 0) {
        fx = *exif.focal_length_mm * width / sensor_mm;
        intrinsics_note = "intrinsics from EXIF focal length " +
                          core::formatDouble(*exif.focal_length_mm) + " mm and sensor width " +
                          core::formatDouble(sensor_mm) + " mm scaled to " +
                          std::to_string(static_cast<int>(width)) + " px";
      } else if (exif.focal_length_35mm) {
        fx = *exif.focal_length_35mm / 36.0 * width;
        intrinsics_note = "intrinsics from EXIF 35 mm equivalent focal length";
      } else {
        throw InputError(path + ": EXIF has no focal length with sensor size; set [import] "
                                "camera_fx_px (and camera_sensor_width_mm or the other camera_* keys)");
      }
    } else {
      intrinsics_note = "intrinsics from [import] camera_*_px";
    }
    const double fy = params.camera_fy_px > 0 ? params.camera_fy_px : fx;
    const double cx = params.camera_cx_px > 0 ? params.camera_cx_px : (width - 1) / 2.0;
    const double cy = params.camera_cy_px > 0 ? params.camera_cy_px : (height - 1) / 2.0;
    cam.setIntrinsicParamsFromValues(fx, fy, cx, cy);
    cam.cameraName = exif.model.empty() ? "camera" : exif.make + " " + exif.model;

    auto obs = mrpt::obs::CObservationImage::Create();
    obs->sensorLabel = params.camera_label;
    obs->timestamp = fromUnixSeconds(time_s);
    obs->cameraParams = cam;
    obs->cameraPose = detail::forwardCameraPose();
    obs->image.setExternalStorage(detail::copyImage(writer, path, files[i].filename().string()));
    ordered.add(obs, 1);

    if (exif.hasGps()) {
      GpsFix fix;
      fix.time_s = time_s;
      fix.latitude_deg = *exif.latitude_deg;
      fix.longitude_deg = *exif.longitude_deg;
      fix.altitude_m = exif.altitude_m.value_or(NAN);
      fix.fix_quality = kFixGps;
      if (params.gps_sigma_default_m > 0)
        fix.sigma_east_m = fix.sigma_north_m = params.gps_sigma_default_m;
      ordered.add(makeGpsObservation(fix, params.gps_label), 0);
    } else {
      ++without_gps;
    }
  }
  ordered.writeTo(writer, result);
  writer.close();
  if (!intrinsics_note.empty()) result.notes.push_back(intrinsics_note);
  if (without_time)
    result.notes.push_back(std::to_string(without_time) + " photos without EXIF time: spaced " +
                           core::formatDouble(params.images_period_s) + " s apart in file-name order");
  if (without_gps) result.notes.push_back(std::to_string(without_gps) + " photos without EXIF GPS");
  if (from_gps_clock) result.notes.push_back(std::to_string(from_gps_clock) + " photos timed by the EXIF GPS clock (UTC)");
  return result;
}

}  // namespace orbis::io
