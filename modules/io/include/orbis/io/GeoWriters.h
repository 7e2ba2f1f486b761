/** \file GeoWriters.h
 * Tracks of geodetic points (degrees, metres) as CSV, KML (Google Earth) and GeoJSON (QGIS).
 */
#pragma once

#include <string>
#include <vector>

namespace orbis::io {

struct GeoPoint {
  double time_s = 0;
  double latitude_deg = 0, longitude_deg = 0, altitude_m = 0;
  int fix_quality = -1;  ///< -1: not applicable (estimated positions)
  double hdop = -1;      ///< < 0: not applicable
};

/** `time_s,latitude_deg,longitude_deg,altitude_m[,fix_quality,hdop]` with a header line. */
void writeGeoCsv(const std::string& path, const std::vector<GeoPoint>& points);
/** One LineString placemark named `name` (absolute altitudes). */
void writeKml(const std::string& path, const std::string& name, const std::vector<GeoPoint>& points);
/** A FeatureCollection with one LineString (lon, lat, alt order as GeoJSON requires). */
void writeGeoJson(const std::string& path, const std::string& name,
                  const std::vector<GeoPoint>& points);

}  // namespace orbis::io
