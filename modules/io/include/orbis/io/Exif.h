/** \file Exif.h
 * The EXIF fields a photo importer needs: GPS position and time, capture time, focal length and
 * focal-plane resolution (for intrinsics), camera make/model.
 */
#pragma once

#include <optional>
#include <string>

namespace orbis::io {

struct ExifInfo {
  std::optional<double> latitude_deg, longitude_deg, altitude_m;
  std::string gps_date;       ///< "YYYY:MM:DD" (GPSDateStamp), UTC
  std::optional<double> gps_time_of_day_s;  ///< GPSTimeStamp, UTC seconds of day
  std::string date_time_original;  ///< "YYYY:MM:DD HH:MM:SS", camera clock
  std::optional<double> focal_length_mm, focal_length_35mm;
  std::optional<double> focal_plane_x_resolution;  ///< pixels per unit
  int focal_plane_resolution_unit = 2;             ///< 2 inch, 3 cm, 4 mm (EXIF codes)
  std::optional<int> pixel_x_dimension, pixel_y_dimension;
  std::string make, model;

  bool hasGps() const { return latitude_deg && longitude_deg; }
};

/** Reads EXIF from a JPEG; returns an empty ExifInfo when the file has none. Throws InputError if
 * the file cannot be read. */
ExifInfo readExif(const std::string& path);

}  // namespace orbis::io
