// KITTI raw OXTS (RT3003 GPS/INS) -> rawlog of GNSS fixes and IMU samples; the OXTS solution in
// a local ENU frame -> TUM ground truth.
#include <mrpt/obs/CObservationIMU.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "ImportCommon.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Gps.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;

namespace orbis::io {
namespace {
using core::InputError;
using core::where;

struct OxtsRecord {
  int64_t unix_ns = 0;
  double v[30] = {};
  std::string file;
};

enum : int {
  kLat = 0, kLon, kAlt, kRoll, kPitch, kYaw, kVn, kVe, kVf, kVl, kVu, kAx, kAy, kAz, kAf, kAl, kAu,
  kWx, kWy, kWz, kWf, kWl, kWu, kPosAccuracy, kVelAccuracy, kNavstat, kNumsats, kPosmode, kVelmode,
  kOrimode
};

/** OxTS NCOM position mode (and navigation status) to NMEA GGA quality. With navstat 4 (locked)
 * and no GNSS solution (posmode 0) the unit still outputs its INS-propagated position: that is
 * dead reckoning, not an invalid fix. */
int posmodeToFixQuality(int posmode, int navstat) {
  if (navstat != 4) return kFixInvalid;
  switch (posmode) {
    case 0:
    case -1:
      return kFixDeadReckoning;
    case 3:  // SPS
      return kFixGps;
    case 4:  // differential
    case 7:  // WAAS/SBAS
    case 8:  // OmniSTAR VBS
      return kFixDgps;
    case 5:  // RTK float
    case 9:  // OmniSTAR HP
      return kFixRtkFloat;
    case 6:  // RTK integer
      return kFixRtkFixed;
    default:  // none, search, doppler, no data, blanked
      return kFixInvalid;
  }
}

std::vector<OxtsRecord> readOxtsFolder(const fs::path& dir, std::vector<std::string>& notes) {
  const fs::path stamps = dir / "timestamps.txt";
  detail::requireFile(stamps.string(), "OXTS timestamps.txt");
  detail::requireFolder((dir / "data").string(), "OXTS data");
  std::vector<OxtsRecord> out;
  size_t index = 0, non_increasing = 0;
  std::string first_non_increasing;
  for (const auto& [line, text] : detail::readLines(stamps.string())) {
    OxtsRecord r;
    if (!parseDateTimeUtc(core::trim(text), r.unix_ns))
      throw InputError(where(stamps.string(), line) + ": '" + core::trim(text) +
                       "' is not 'YYYY-MM-DD HH:MM:SS.fffffffff'");
    char name[32];
    std::snprintf(name, sizeof(name), "%010zu.txt", index++);
    r.file = (dir / "data" / name).string();
    if (!fs::exists(r.file)) {
      notes.push_back(r.file + ": missing data file; record skipped");
      continue;
    }
    const auto lines = detail::readLines(r.file);
    if (lines.empty()) {
      notes.push_back(r.file + ": empty; record skipped");
      continue;
    }
    const auto f = core::split(core::trim(lines[0].second), " \t", true);
    if (f.size() != 30)
      throw InputError(where(r.file, lines[0].first) + ": expected 30 OXTS fields, found " +
                       std::to_string(f.size()));
    bool ok = true;
    for (int i = 0; i < 30; ++i) {
      auto v = core::parseDouble(f[i]);
      if (!v) throw InputError(where(r.file, lines[0].first) + ": field " + std::to_string(i + 1) +
                               " '" + f[i] + "' is not a number");
      r.v[i] = *v;
      ok = ok && std::isfinite(*v);
    }
    if (!ok) {
      notes.push_back(r.file + ": NaN fields; record skipped");
      continue;
    }
    if (!out.empty() && r.unix_ns <= out.back().unix_ns) {
      if (non_increasing++ == 0) first_non_increasing = where(stamps.string(), line);
      continue;
    }
    out.push_back(r);
  }
  if (non_increasing)
    notes.push_back(std::to_string(non_increasing) +
                    " records with a time stamp not after the previous one were skipped (first: " +
                    first_non_increasing + ")");
  if (out.empty()) throw InputError(dir.string() + ": no OXTS records");
  return out;
}

mrpt::obs::CObservationIMU::Ptr toImu(const OxtsRecord& r, const std::string& label) {
  auto imu = mrpt::obs::CObservationIMU::Create();
  imu->sensorLabel = label;
  imu->timestamp = fromUnixNanoseconds(r.unix_ns);
  using namespace mrpt::obs;
  imu->set(IMU_X_ACC, r.v[kAx]);
  imu->set(IMU_Y_ACC, r.v[kAy]);
  imu->set(IMU_Z_ACC, r.v[kAz]);
  imu->set(IMU_WX, r.v[kWx]);
  imu->set(IMU_WY, r.v[kWy]);
  imu->set(IMU_WZ, r.v[kWz]);
  imu->set(IMU_ROLL, r.v[kRoll]);
  imu->set(IMU_PITCH, r.v[kPitch]);
  imu->set(IMU_YAW, r.v[kYaw]);
  imu->set(IMU_X_VEL, r.v[kVf]);
  imu->set(IMU_Y_VEL, r.v[kVl]);
  imu->set(IMU_Z_VEL, r.v[kVu]);
  return imu;
}
}  // namespace

ImportResult importKittiOxts(const std::string& folder, const std::string& out_rawlog,
                             const std::string& gt_path, const ImportParams& params) {
  detail::requireFolder(folder, "KITTI OXTS");
  fs::path root(folder), gps_dir, imu_dir;
  if (fs::is_directory(root / "oxts")) {
    gps_dir = root / "oxts";
    imu_dir = (params.oxts_imu_rate_hz == 100 && fs::is_directory(root / "oxts_100hz"))
                  ? root / "oxts_100hz"
                  : gps_dir;
  } else if (fs::exists(root / "timestamps.txt") && fs::is_directory(root / "data")) {
    gps_dir = imu_dir = root;
  } else {
    throw InputError(folder + ": no oxts/ folder (nor timestamps.txt + data/ here)");
  }
  ImportResult result;
  result.rawlog_path = out_rawlog;
  if (params.oxts_imu_rate_hz == 100 && imu_dir == gps_dir)
    result.notes.push_back("no oxts_100hz/ folder: IMU taken from the 10 Hz records");
  if (params.oxts_imu_rate_hz != 100 && params.oxts_imu_rate_hz != 10)
    throw core::ConfigError("[import] oxts_imu_rate_hz must be 10 or 100");

  const auto gps = readOxtsFolder(gps_dir, result.notes);
  const auto imu = imu_dir == gps_dir ? gps : readOxtsFolder(imu_dir, result.notes);

  RawlogWriter writer(out_rawlog);
  detail::TimeOrderedWriter ordered;
  for (const auto& r : gps) {
    GpsFix fix;
    fix.time_s = toUnixSeconds(fromUnixNanoseconds(r.unix_ns));
    fix.latitude_deg = r.v[kLat];
    fix.longitude_deg = r.v[kLon];
    fix.altitude_m = r.v[kAlt];
    fix.fix_quality = posmodeToFixQuality(static_cast<int>(r.v[kPosmode]), static_cast<int>(r.v[kNavstat]));
    fix.satellites = static_cast<int>(r.v[kNumsats]);
    // pos_accuracy is the horizontal (north/east) accuracy in metres.
    fix.sigma_east_m = fix.sigma_north_m = r.v[kPosAccuracy];
    auto obs = makeGpsObservation(fix, params.gps_label);
    ordered.add(obs, 1);
  }
  for (const auto& r : imu) ordered.add(toImu(r, params.imu_label), 0);
  ordered.writeTo(writer, result);
  writer.close();

  if (!gt_path.empty()) {
    // The OXTS unit's pose in ENU at the first record: x east, y north, z up; yaw 0 = east.
    const LocalEnuFrame frame(gps[0].v[kLat], gps[0].v[kLon], gps[0].v[kAlt]);
    Trajectory gt;
    for (const auto& r : gps) {
      StampedPose p;
      p.time_s = toUnixSeconds(fromUnixNanoseconds(r.unix_ns));
      p.pose.translation() = frame.toEnu(r.v[kLat], r.v[kLon], r.v[kAlt]);
      p.pose.linear() = (Eigen::AngleAxisd(r.v[kYaw], Eigen::Vector3d::UnitZ()) *
                         Eigen::AngleAxisd(r.v[kPitch], Eigen::Vector3d::UnitY()) *
                         Eigen::AngleAxisd(r.v[kRoll], Eigen::Vector3d::UnitX()))
                            .toRotationMatrix();
      gt.push_back(p);
    }
    writeTum(gt_path, gt);
    result.gt_path = gt_path;
    result.gt_poses = gt.size();
    char origin[160];
    std::snprintf(origin, sizeof(origin), "ground truth ENU origin: lat %.9f lon %.9f alt %.3f",
                  gps[0].v[kLat], gps[0].v[kLon], gps[0].v[kAlt]);
    result.notes.push_back(origin);
  }
  return result;
}

}  // namespace orbis::io
