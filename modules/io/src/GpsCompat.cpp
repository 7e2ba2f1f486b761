#include "GpsCompat.h"

#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/rtti/CObject.h>
#include <mrpt/serialization/CArchive.h>

#include <iostream>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>

namespace orbis::io::detail {

namespace {

namespace gnss = mrpt::obs::gnss;

/** A flag byte: 0 or 1, anything else is corruption (loading another value into a bool is
 * undefined behaviour, which UBSan reported on the fuzzer's input). */
bool readFlag(mrpt::serialization::CArchive& in, const char* what) {
  const auto b = in.ReadPOD<uint8_t>();
  if (b > 1) throw std::runtime_error(std::string("the flag '") + what + "' has the byte value " + std::to_string(b) + " (corrupt)");
  return b == 1;
}

class SafeObservationGPS : public mrpt::obs::CObservationGPS {
 public:
  static const mrpt::rtti::TRuntimeClassId* baseClass() {
    return &mrpt::obs::CObservationGPS::GetRuntimeClassIdStatic();
  }

 protected:
  void serializeFrom(mrpt::serialization::CArchive& in, uint8_t version) override {
    if (version < 1 || version > 9) {
      // Version 0 (a raw copy of the GGA/RMC structs) and the current 10 and 11 have no such
      // fault in MRPT 2.5: its own reader handles them (and refuses unknown versions).
      mrpt::obs::CObservationGPS::serializeFrom(in, version);
      return;
    }
    readOldVersion(in, version);
  }

 private:
  /** Versions 1-9, in the order of MRPT 2.5's reader; each message is complete before it is
   * handed to the message list, which then owns it (`gnss_message_ptr::set`). */
  void readOldVersion(mrpt::serialization::CArchive& in, uint8_t version) {
    clear();
    if (version >= 3)
      in >> timestamp;
    else
      timestamp = INVALID_TIMESTAMP;

    const bool has_gga = readFlag(in, "has_gga");
    if (has_gga) {
      gnss::Message_NMEA_GGA gga;
      auto& f = gga.fields;
      MRPT_READ_POD(in, f.UTCTime.hour);
      MRPT_READ_POD(in, f.UTCTime.minute);
      MRPT_READ_POD(in, f.UTCTime.sec);
      MRPT_READ_POD(in, f.latitude_degrees);
      MRPT_READ_POD(in, f.longitude_degrees);
      MRPT_READ_POD(in, f.fix_quality);
      MRPT_READ_POD(in, f.altitude_meters);
      if (version >= 9) {
        MRPT_READ_POD(in, f.geoidal_distance);
        MRPT_READ_POD(in, f.orthometric_altitude);
        MRPT_READ_POD(in, f.corrected_orthometric_altitude);
      } else {
        f.geoidal_distance = 0;
        f.orthometric_altitude = 0;
        f.corrected_orthometric_altitude = 0;
      }
      MRPT_READ_POD(in, f.satellitesUsed);
      f.thereis_HDOP = readFlag(in, "thereis_HDOP");
      MRPT_READ_POD(in, f.HDOP);
      setMsg(gga);
    }

    const bool has_rmc = readFlag(in, "has_rmc");
    if (has_rmc) {
      gnss::Message_NMEA_RMC rmc;
      auto& f = rmc.fields;
      MRPT_READ_POD(in, f.UTCTime.hour);
      MRPT_READ_POD(in, f.UTCTime.minute);
      MRPT_READ_POD(in, f.UTCTime.sec);
      MRPT_READ_POD(in, f.validity_char);
      MRPT_READ_POD(in, f.latitude_degrees);
      MRPT_READ_POD(in, f.longitude_degrees);
      MRPT_READ_POD(in, f.speed_knots);
      MRPT_READ_POD(in, f.direction_degrees);
      setMsg(rmc);
    }

    if (version > 1)
      in >> sensorLabel;
    else
      sensorLabel.clear();
    if (version >= 4)
      in >> sensorPose;
    else
      sensorPose.setFromValues(0, 0, 0, 0, 0, 0);

    if (version >= 5) {
      const bool has_pzs = readFlag(in, "has_pzs");
      if (has_pzs) {
        auto pzs = std::make_unique<gnss::Message_TOPCON_PZS>();
        auto& p = *pzs;
        MRPT_READ_POD(in, p.latitude_degrees);
        MRPT_READ_POD(in, p.longitude_degrees);
        MRPT_READ_POD(in, p.height_meters);
        MRPT_READ_POD(in, p.RTK_height_meters);
        MRPT_READ_POD(in, p.PSigma);
        MRPT_READ_POD(in, p.angle_transmitter);
        MRPT_READ_POD(in, p.nId);
        MRPT_READ_POD(in, p.Fix);
        MRPT_READ_POD(in, p.TXBattery);
        MRPT_READ_POD(in, p.RXBattery);
        MRPT_READ_POD(in, p.error);
        if (version >= 6) {
          p.hasCartesianPosVel = readFlag(in, "hasCartesianPosVel");
          MRPT_READ_POD(in, p.cartesian_x);
          MRPT_READ_POD(in, p.cartesian_y);
          MRPT_READ_POD(in, p.cartesian_z);
          MRPT_READ_POD(in, p.cartesian_vx);
          MRPT_READ_POD(in, p.cartesian_vy);
          MRPT_READ_POD(in, p.cartesian_vz);
          p.hasPosCov = readFlag(in, "hasPosCov");
          in.ReadBufferFixEndianness(&p.pos_covariance(0, 0), p.pos_covariance.size());
          p.hasVelCov = readFlag(in, "hasVelCov");
          in.ReadBufferFixEndianness(&p.vel_covariance(0, 0), p.vel_covariance.size());
          p.hasStats = readFlag(in, "hasStats");
          MRPT_READ_POD(in, p.stats_GPS_sats_used);
          MRPT_READ_POD(in, p.stats_GLONASS_sats_used);
          if (version >= 8)
            MRPT_READ_POD(in, p.stats_rtk_fix_progress);
          else
            p.stats_rtk_fix_progress = 0;
        } else {
          p.hasCartesianPosVel = p.hasPosCov = p.hasVelCov = p.hasStats = false;
        }
        messages[gnss::TOPCON_PZS].set(pzs.release());
      }
    }

    if (version >= 7) {
      // MRPT 2.5 keeps an (empty) SATS message in every version 7-9 observation, and refuses
      // the satellite lists themselves. They are the pre-2.0 vectors (a 32-bit count, then the
      // items), which MRPT still reads for these element types; a wrong guess fails the
      // object's end-flag check, a clean corrupt-object error.
      auto sats = std::make_unique<gnss::Message_TOPCON_SATS>();
      const bool has_sats = readFlag(in, "has_sats");
      if (has_sats) in >> sats->USIs >> sats->ELs >> sats->AZs;
      messages[gnss::TOPCON_SATS].set(sats.release());
    }

    if (originalReceivedTimestamp == INVALID_TIMESTAMP) originalReceivedTimestamp = timestamp;
  }
};

const mrpt::rtti::TRuntimeClassId& safeClassId() {
  static const mrpt::rtti::TRuntimeClassId id{
      mrpt::obs::CObservationGPS::className,
      []() -> std::shared_ptr<mrpt::rtti::CObject> { return std::make_shared<SafeObservationGPS>(); },
      &SafeObservationGPS::baseClass};
  return id;
}

}  // namespace

bool safeGpsReaderInstalled() {
  return mrpt::rtti::findRegisteredClass(mrpt::obs::CObservationGPS::className) == &safeClassId() &&
         mrpt::rtti::findRegisteredClass("CObservationGPS", true) == &safeClassId();
}

void installSafeGpsReader() {
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  if (safeGpsReaderInstalled()) return;
  // MRPT's registry warns on std::cerr when a name is registered again with another id: that is
  // the point here, so the warning is kept off the console.
  std::ostringstream sink;
  std::streambuf* previous = std::cerr.rdbuf(sink.rdbuf());
  try {
    mrpt::rtti::registerClass(&safeClassId());
  } catch (...) {
    std::cerr.rdbuf(previous);
    throw;
  }
  std::cerr.rdbuf(previous);
}

}  // namespace orbis::io::detail
