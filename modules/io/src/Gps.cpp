#include "orbis/io/Gps.h"

#include <cmath>
#include <ctime>

#include "orbis/io/Time.h"

namespace orbis::io {

using namespace mrpt::obs;

std::string fixQualityName(int q) {
  switch (q) {
    case kFixInvalid:
      return "invalid";
    case kFixGps:
      return "gps";
    case kFixDgps:
      return "dgps";
    case kFixPps:
      return "pps";
    case kFixRtkFixed:
      return "rtk-fixed";
    case kFixRtkFloat:
      return "rtk-float";
    case kFixDeadReckoning:
      return "dead-reckoning";
    case kFixManual:
      return "manual";
    case kFixSimulated:
      return "simulated";
    default:
      return "code-" + std::to_string(q);
  }
}

namespace {
int novatelToNmea(gnss::nv_oem6_position_type::nv_position_type_t t) {
  using namespace gnss::nv_oem6_position_type;
  switch (t) {
    case NONE:
      return kFixInvalid;
    case SINGLE:
      return kFixGps;
    case PSRDIFF:
    case WAAS:
    case INS_PSRDIFF:
      return kFixDgps;
    case L1_INT:
    case NARROW_INT:
    case WIDE_INT:
    case INS_RTKFIXED:
      return kFixRtkFixed;
    case L1_FLOAT:
    case NARROW_FLOAT:
    case IONOFREE_FLOAT:
    case FLOATCONV:
    case INS_RTKFLOAT:
      return kFixRtkFloat;
    case PROPAGATED:
    case INS_PSRSP:
      return kFixDeadReckoning;
    case FIXEDPOS:
    case FIXEDHEIGHT:
      return kFixManual;
    default:
      return kFixGps;
  }
}
}  // namespace

std::optional<GpsFix> extractGpsFix(const CObservationGPS& obs) {
  GpsFix fix;
  fix.time_s = toUnixSeconds(obs.timestamp);
  bool have = false;
  if (obs.hasMsgClass<gnss::Message_NMEA_GGA>()) {
    const auto& f = obs.getMsgByClass<gnss::Message_NMEA_GGA>().fields;
    fix.latitude_deg = f.latitude_degrees;
    fix.longitude_deg = f.longitude_degrees;
    fix.altitude_m = f.altitude_meters;
    fix.fix_quality = f.fix_quality;
    fix.hdop = f.thereis_HDOP ? static_cast<double>(f.HDOP) : NAN;
    fix.satellites = static_cast<int>(f.satellitesUsed);
    fix.message = "GGA";
    have = true;
  }
  if (obs.hasMsgClass<gnss::Message_NV_OEM6_BESTPOS>()) {
    const auto& f = obs.getMsgByClass<gnss::Message_NV_OEM6_BESTPOS>().fields;
    if (!have) {
      fix.latitude_deg = f.lat;
      fix.longitude_deg = f.lon;
      fix.altitude_m = f.hgt;
      fix.fix_quality = f.solution_stat == gnss::nv_oem6_solution_status::SOL_COMPUTED
                            ? novatelToNmea(f.position_type)
                            : kFixInvalid;
      fix.satellites = f.num_sats_sol;
      fix.message = "BESTPOS";
      have = true;
    }
    fix.sigma_north_m = f.lat_sigma;
    fix.sigma_east_m = f.lon_sigma;
    fix.sigma_up_m = f.hgt_sigma;
  }
  if (!have && obs.hasMsgClass<gnss::Message_TOPCON_PZS>()) {
    const auto& f = obs.getMsgByClass<gnss::Message_TOPCON_PZS>();
    fix.latitude_deg = f.latitude_degrees;
    fix.longitude_deg = f.longitude_degrees;
    fix.altitude_m = f.height_meters;
    fix.fix_quality = f.Fix;
    fix.message = "PZS";
    have = true;
  }
  if (!have && obs.hasMsgClass<gnss::Message_NMEA_RMC>()) {
    const auto& f = obs.getMsgByClass<gnss::Message_NMEA_RMC>().fields;
    fix.latitude_deg = f.latitude_degrees;
    fix.longitude_deg = f.longitude_degrees;
    fix.fix_quality = f.validity_char == 'A' ? kFixGps : kFixInvalid;
    fix.message = "RMC";
    have = true;
  }
  if (!have) return std::nullopt;
  return fix;
}

CObservationGPS::Ptr makeGpsObservation(const GpsFix& fix, const std::string& label) {
  auto obs = CObservationGPS::Create();
  obs->sensorLabel = label;
  obs->timestamp = fromUnixSeconds(fix.time_s);
  obs->originalReceivedTimestamp = obs->timestamp;
  obs->has_satellite_timestamp = true;

  const double t = fix.time_s;
  const std::time_t whole = static_cast<std::time_t>(std::floor(t));
  std::tm utc{};
  gmtime_r(&whole, &utc);
  const double seconds = utc.tm_sec + (t - std::floor(t));

  gnss::Message_NMEA_GGA gga;
  gga.fields.UTCTime.hour = static_cast<uint8_t>(utc.tm_hour);
  gga.fields.UTCTime.minute = static_cast<uint8_t>(utc.tm_min);
  gga.fields.UTCTime.sec = seconds;
  gga.fields.latitude_degrees = fix.latitude_deg;
  gga.fields.longitude_degrees = fix.longitude_deg;
  gga.fields.altitude_meters = std::isfinite(fix.altitude_m) ? fix.altitude_m : 0.0;
  gga.fields.fix_quality = static_cast<uint8_t>(fix.fix_quality);
  gga.fields.satellitesUsed = fix.satellites > 0 ? static_cast<uint32_t>(fix.satellites) : 0;
  gga.fields.thereis_HDOP = std::isfinite(fix.hdop);
  gga.fields.HDOP = std::isfinite(fix.hdop) ? static_cast<float>(fix.hdop) : 0.0f;
  obs->setMsg(gga);

  gnss::Message_NMEA_RMC rmc;
  rmc.fields.UTCTime = gga.fields.UTCTime;
  rmc.fields.validity_char = fix.fix_quality > 0 ? 'A' : 'V';
  rmc.fields.latitude_degrees = fix.latitude_deg;
  rmc.fields.longitude_degrees = fix.longitude_deg;
  rmc.fields.date_day = static_cast<uint8_t>(utc.tm_mday);
  rmc.fields.date_month = static_cast<uint8_t>(utc.tm_mon + 1);
  rmc.fields.date_year = static_cast<uint8_t>(utc.tm_year % 100);
  rmc.fields.positioning_mode = fix.fix_quality >= kFixDgps ? 'D' : 'A';
  obs->setMsg(rmc);

  if (std::isfinite(fix.sigma_east_m) && std::isfinite(fix.sigma_north_m)) {
    gnss::Message_NV_OEM6_BESTPOS best;
    using namespace gnss::nv_oem6_position_type;
    best.fields.solution_stat = fix.fix_quality > 0 ? gnss::nv_oem6_solution_status::SOL_COMPUTED
                                                    : gnss::nv_oem6_solution_status::INSUFFICIENT_OBS;
    switch (fix.fix_quality) {
      case kFixGps:
        best.fields.position_type = SINGLE;
        break;
      case kFixDgps:
        best.fields.position_type = PSRDIFF;
        break;
      case kFixRtkFixed:
        best.fields.position_type = NARROW_INT;
        break;
      case kFixRtkFloat:
        best.fields.position_type = NARROW_FLOAT;
        break;
      default:
        best.fields.position_type = NONE;
    }
    best.fields.lat = fix.latitude_deg;
    best.fields.lon = fix.longitude_deg;
    best.fields.hgt = gga.fields.altitude_meters;
    best.fields.lat_sigma = static_cast<float>(fix.sigma_north_m);
    best.fields.lon_sigma = static_cast<float>(fix.sigma_east_m);
    best.fields.hgt_sigma =
        static_cast<float>(std::isfinite(fix.sigma_up_m) ? fix.sigma_up_m : 0.0);
    best.fields.num_sats_sol = static_cast<uint8_t>(fix.satellites > 0 ? fix.satellites : 0);
    obs->setMsg(best);
  }
  return obs;
}

}  // namespace orbis::io
