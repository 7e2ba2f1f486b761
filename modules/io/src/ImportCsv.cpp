// Plain CSV GPS / IMU logs -> rawlog. The header row names the columns (any order):
//   GPS: time_s|time_ns, latitude_deg, longitude_deg [, altitude_m, fix_quality, hdop,
//        satellites, sigma_east_m, sigma_north_m, sigma_up_m]
//   IMU: time_s|time_ns, gyro_x_rad_s, gyro_y_rad_s, gyro_z_rad_s, acc_x_m_s2, acc_y_m_s2, acc_z_m_s2
// A file is GPS or IMU by its columns; a folder is scanned for *.csv.
#include <mrpt/obs/CObservationIMU.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "ImportCommon.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Time.h"

namespace fs = std::filesystem;

namespace orbis::io {
namespace {
using core::InputError;
using core::where;

const std::vector<std::string> kGpsColumns = {"time_s",     "time_ns",      "latitude_deg",
                                              "longitude_deg", "altitude_m", "fix_quality",
                                              "hdop",       "satellites",   "sigma_east_m",
                                              "sigma_north_m", "sigma_up_m"};
const std::vector<std::string> kImuColumns = {"time_s",       "time_ns",      "gyro_x_rad_s",
                                              "gyro_y_rad_s", "gyro_z_rad_s", "acc_x_m_s2",
                                              "acc_y_m_s2",   "acc_z_m_s2"};

void importOne(const std::string& path, const ImportParams& params,
               detail::TimeOrderedWriter& ordered, ImportResult& result) {
  const auto lines = detail::readLines(path);
  if (lines.empty()) throw InputError(path + ": empty CSV file");
  auto header = core::split(core::trim(lines[0].second), ",");
  for (auto& h : header) h = core::trim(h);
  if (!header.empty() && !header[0].empty() && header[0][0] == '#') header[0] = core::trim(header[0].substr(1));
  std::map<std::string, size_t> col;
  for (size_t i = 0; i < header.size(); ++i) col[header[i]] = i;
  const bool is_gps = col.count("latitude_deg") && col.count("longitude_deg");
  const bool is_imu = col.count("gyro_x_rad_s") && col.count("acc_x_m_s2");
  if (!is_gps && !is_imu)
    throw InputError(where(path, lines[0].first) +
                     ": header names neither a GPS log (latitude_deg, longitude_deg) nor an IMU "
                     "log (gyro_*_rad_s, acc_*_m_s2); see doc/formats.md");
  const auto& known = is_gps ? kGpsColumns : kImuColumns;
  for (const auto& h : header)
    if (std::find(known.begin(), known.end(), h) == known.end())
      throw InputError(where(path, lines[0].first) + ": unknown column '" + h + "'" +
                       core::didYouMean(h, known));
  if (!col.count("time_s") && !col.count("time_ns"))
    throw InputError(where(path, lines[0].first) + ": needs a time_s or time_ns column");
  if (is_imu)
    for (const char* c : {"gyro_y_rad_s", "gyro_z_rad_s", "acc_y_m_s2", "acc_z_m_s2"})
      if (!col.count(c)) throw InputError(where(path, lines[0].first) + ": missing column '" + c + "'");

  double previous = -1e300;
  size_t without_fix = 0, rows = 0;
  for (size_t li = 1; li < lines.size(); ++li) {
    const int line = lines[li].first;
    const std::string& text = lines[li].second;
    if (core::trim(text)[0] == '#') continue;
    auto fields = core::split(text, ",");
    if (fields.size() != header.size())
      throw InputError(where(path, line) + ": " + std::to_string(fields.size()) + " fields, header has " +
                       std::to_string(header.size()));
    auto number = [&](const std::string& name) -> std::optional<double> {
      auto it = col.find(name);
      if (it == col.end()) return std::nullopt;
      const std::string f = core::trim(fields[it->second]);
      if (f.empty() || core::toLower(f) == "nan") return NAN;
      auto v = core::parseDouble(f);
      if (!v) throw InputError(where(path, line) + ": column " + name + ": '" + f + "' is not a number");
      return v;
    };
    double t;
    mrpt::Clock::time_point stamp;
    if (col.count("time_ns")) {
      auto ns = core::parseInt(fields[col["time_ns"]]);
      if (!ns) throw InputError(where(path, line) + ": time_ns '" + fields[col["time_ns"]] + "' is not an integer");
      stamp = fromUnixNanoseconds(*ns);
      t = toUnixSeconds(stamp);
    } else {
      t = *number("time_s");
      if (!std::isfinite(t)) throw InputError(where(path, line) + ": time_s is not finite");
      stamp = fromUnixSeconds(t);
    }
    if (t <= previous)
      throw InputError(where(path, line) + ": time " + core::formatDouble(t) +
                       " is not after the previous row (" + core::formatDouble(previous) + ")");
    previous = t;
    ++rows;
    if (is_gps) {
      GpsFix fix;
      fix.time_s = t;
      fix.latitude_deg = *number("latitude_deg");
      fix.longitude_deg = *number("longitude_deg");
      fix.altitude_m = number("altitude_m").value_or(NAN);
      fix.fix_quality = static_cast<int>(number("fix_quality").value_or(kFixGps));
      fix.hdop = number("hdop").value_or(NAN);
      fix.satellites = static_cast<int>(number("satellites").value_or(-1));
      fix.sigma_east_m = number("sigma_east_m").value_or(NAN);
      fix.sigma_north_m = number("sigma_north_m").value_or(NAN);
      fix.sigma_up_m = number("sigma_up_m").value_or(NAN);
      if (!std::isfinite(fix.latitude_deg) || !std::isfinite(fix.longitude_deg) ||
          (fix.latitude_deg == 0 && fix.longitude_deg == 0)) {
        // A receiver without a fix: recorded as such (GGA quality 0), as a real log would be
        // (0/0 is what many loggers write for "no position", never a place anyone surveys).
        fix.fix_quality = kFixInvalid;
        fix.latitude_deg = fix.longitude_deg = 0;
        ++without_fix;
      } else if (std::abs(fix.latitude_deg) > 90 || std::abs(fix.longitude_deg) > 180) {
        throw InputError(where(path, line) + ": latitude/longitude out of range");
      }
      auto obs = makeGpsObservation(fix, params.gps_label);
      obs->timestamp = stamp;
      ordered.add(obs, 1);
    } else {
      auto imu = mrpt::obs::CObservationIMU::Create();
      imu->sensorLabel = params.imu_label;
      imu->timestamp = stamp;
      using namespace mrpt::obs;
      const std::pair<const char*, TIMUDataIndex> map[] = {
          {"gyro_x_rad_s", IMU_WX},     {"gyro_y_rad_s", IMU_WY},     {"gyro_z_rad_s", IMU_WZ},
          {"acc_x_m_s2", IMU_X_ACC}, {"acc_y_m_s2", IMU_Y_ACC}, {"acc_z_m_s2", IMU_Z_ACC}};
      for (const auto& [name, index] : map) {
        const double v = *number(name);
        if (!std::isfinite(v)) throw InputError(where(path, line) + ": column " + std::string(name) + " is not finite");
        imu->set(index, v);
      }
      ordered.add(imu, 0);
    }
  }
  result.notes.push_back(path + ": " + std::to_string(rows) + (is_gps ? " GNSS" : " IMU") + " rows" +
                         (without_fix ? ", " + std::to_string(without_fix) + " without a fix" : ""));
}
}  // namespace

ImportResult importCsv(const std::vector<std::string>& inputs, const std::string& out_rawlog,
                       const ImportParams& params) {
  std::vector<std::string> files;
  for (const auto& in : inputs) {
    if (fs::is_directory(in)) {
      std::vector<std::string> here;
      for (const auto& e : fs::directory_iterator(in))
        if (e.is_regular_file() && core::toLower(e.path().extension().string()) == ".csv")
          here.push_back(e.path().string());
      std::sort(here.begin(), here.end());
      if (here.empty()) throw InputError(in + ": no .csv files in this folder");
      files.insert(files.end(), here.begin(), here.end());
    } else if (fs::is_regular_file(in)) {
      files.push_back(in);
    } else {
      throw InputError(in + ": not found");
    }
  }
  if (files.empty()) throw InputError("no CSV input given");
  ImportResult result;
  result.rawlog_path = out_rawlog;
  detail::TimeOrderedWriter ordered;
  for (const auto& f : files) importOne(f, params, ordered, result);
  RawlogWriter writer(out_rawlog);
  ordered.writeTo(writer, result);
  writer.close();
  return result;
}

}  // namespace orbis::io
