#include "orbis/io/GeoWriters.h"

#include <cstdio>
#include <fstream>

#include "orbis/core/Error.h"

namespace orbis::io {
namespace {
std::ofstream openForWrite(const std::string& path) {
  std::ofstream out(path);
  if (!out) throw core::Error(path + ": cannot write file");
  return out;
}
std::string xmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}
std::string jsonEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) continue;
    out += c;
  }
  return out;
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
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n"
      << "<name>" << xmlEscape(name) << "</name>\n"
      << "<Style id=\"track\"><LineStyle><color>ff0000ff</color><width>3</width></LineStyle>"
         "</Style>\n"
      << "<Placemark>\n<name>" << xmlEscape(name) << "</name>\n<styleUrl>#track</styleUrl>\n"
      << "<LineString>\n<altitudeMode>absolute</altitudeMode>\n<coordinates>\n";
  char buf[128];
  for (const auto& p : points) {
    std::snprintf(buf, sizeof(buf), "%.9f,%.9f,%.3f\n", p.longitude_deg, p.latitude_deg,
                  p.altitude_m);
    out << buf;
  }
  out << "</coordinates>\n</LineString>\n</Placemark>\n</Document>\n</kml>\n";
}

void writeGeoJson(const std::string& path, const std::string& name,
                  const std::vector<GeoPoint>& points) {
  auto out = openForWrite(path);
  out << "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"properties\":"
      << "{\"name\":\"" << jsonEscape(name) << "\",\"points\":" << points.size();
  if (!points.empty()) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), ",\"start_time_s\":%.6f,\"end_time_s\":%.6f",
                  points.front().time_s, points.back().time_s);
    out << buf;
  }
  out << "},\"geometry\":{\"type\":\"LineString\",\"coordinates\":[";
  char buf[128];
  for (size_t i = 0; i < points.size(); ++i) {
    std::snprintf(buf, sizeof(buf), "%s[%.9f,%.9f,%.3f]", i ? "," : "", points[i].longitude_deg,
                  points[i].latitude_deg, points[i].altitude_m);
    out << buf;
  }
  out << "]}}]}\n";
}

}  // namespace orbis::io
