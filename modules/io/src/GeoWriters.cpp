#include "orbis/io/GeoWriters.h"

#include "orbis/core/Strings.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>

#include "orbis/core/Error.h"

namespace orbis::io {
namespace {
std::ofstream openForWrite(const std::string& path) {
  std::ofstream out(path);
  if (!out) throw core::Error(path + ": cannot write file");
  return out;
}
/** ISO 8601 UTC with milliseconds (KML's <when>). */
std::string isoTime(double unix_s) {
  const double whole = std::floor(unix_s);
  const std::time_t t = static_cast<std::time_t>(whole);
  std::tm utc{};
  gmtime_r(&t, &utc);
  int ms = static_cast<int>(std::lround((unix_s - whole) * 1000));
  if (ms > 999) ms = 999;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1, utc.tm_mday,
                utc.tm_hour, utc.tm_min, utc.tm_sec, ms);
  return buf;
}
}  // namespace

void writeGeoCsv(const std::string& path, const std::vector<GeoPoint>& points) {
  auto out = openForWrite(path);
  const bool with_fix = !points.empty() && points.front().fix_quality >= 0;
  out << "time_s,latitude_deg,longitude_deg,altitude_m" << (with_fix ? ",fix_quality,hdop" : "")
      << "\n";
  char buf[256];
  for (const auto& p : points) {
    std::snprintf(buf, sizeof(buf), "%.6f,%.9f,%.9f,%.4f", p.time_s, p.latitude_deg,
                  p.longitude_deg, p.altitude_m);
    out << buf;
    if (with_fix) {
      std::snprintf(buf, sizeof(buf), ",%d,%.2f", p.fix_quality, p.hdop);
      out << buf;
    }
    out << "\n";
  }
}

void writeKml(const std::string& path, const std::string& name, const std::vector<GeoPoint>& points) {
  auto out = openForWrite(path);
  // The path as a LineString (every KML reader, GDAL's included) and as a gx:Track with each
  // point's time (Google Earth's time slider).
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<kml xmlns=\"http://www.opengis.net/kml/2.2\" xmlns:gx=\"http://www.google.com/kml/ext/2.2\">\n<Document>\n"
      << "<name>" << core::xmlEscape(name) << "</name>\n"
      << "<Style id=\"track\"><LineStyle><color>ff0000ff</color><width>3</width></LineStyle>"
         "</Style>\n"
      << "<Placemark>\n<name>" << core::xmlEscape(name) << "</name>\n<styleUrl>#track</styleUrl>\n"
      << "<LineString>\n<altitudeMode>absolute</altitudeMode>\n<coordinates>\n";
  char buf[128];
  for (const auto& p : points) {
    std::snprintf(buf, sizeof(buf), "%.9f,%.9f,%.3f\n", p.longitude_deg, p.latitude_deg,
                  p.altitude_m);
    out << buf;
  }
  out << "</coordinates>\n</LineString>\n</Placemark>\n";
  if (!points.empty()) {
    out << "<Placemark>\n<name>" << core::xmlEscape(name) << " (timed)</name>\n<styleUrl>#track</styleUrl>\n<visibility>0</visibility>\n"
        << "<gx:Track>\n<altitudeMode>absolute</altitudeMode>\n";
    for (const auto& p : points) out << "<when>" << isoTime(p.time_s) << "</when>\n";
    for (const auto& p : points) {
      std::snprintf(buf, sizeof(buf), "<gx:coord>%.9f %.9f %.3f</gx:coord>\n", p.longitude_deg, p.latitude_deg, p.altitude_m);
      out << buf;
    }
    out << "</gx:Track>\n</Placemark>\n";
  }
  out << "</Document>\n</kml>\n";
}

void writeGeoJson(const std::string& path, const std::string& name,
                  const std::vector<GeoPoint>& points) {
  auto out = openForWrite(path);
  nlohmann::json coordinates = nlohmann::json::array(), times = nlohmann::json::array();
  for (const auto& p : points) {
    coordinates.push_back({p.longitude_deg, p.latitude_deg, p.altitude_m});
    times.push_back(p.time_s);
  }
  nlohmann::json properties = {{"name", name}, {"points", points.size()}, {"times_s", times}};
  if (!points.empty()) {
    properties["start_time_s"] = points.front().time_s;
    properties["end_time_s"] = points.back().time_s;
  }
  const nlohmann::json doc = {
      {"type", "FeatureCollection"},
      {"features", {{{"type", "Feature"}, {"properties", properties}, {"geometry", {{"type", "LineString"}, {"coordinates", coordinates}}}}}}};
  out << doc.dump() << "\n";
}

}  // namespace orbis::io
