/** \file Gps.h
 * One GNSS fix extracted from an mrpt::obs::CObservationGPS, whatever message carried it
 * (NMEA GGA, RMC, Novatel BESTPOS, Topcon PZS), and the writer side that makes a GGA (+RMC,
 * +BESTPOS when sigmas are known) observation the way rawlog-grabber records a receiver.
 */
#pragma once

#include <mrpt/obs/CObservationGPS.h>

#include <cmath>
#include <optional>
#include <string>

namespace orbis::io {

/** NMEA GGA fix-quality codes. */
enum FixQuality : int {
  kFixInvalid = 0,
  kFixGps = 1,
  kFixDgps = 2,
  kFixPps = 3,
  kFixRtkFixed = 4,
  kFixRtkFloat = 5,
  kFixDeadReckoning = 6,
  kFixManual = 7,
  kFixSimulated = 8
};
std::string fixQualityName(int quality);

struct GpsFix {
  double time_s = 0;  ///< observation time stamp, Unix seconds
  double latitude_deg = NAN, longitude_deg = NAN, altitude_m = NAN;
  int fix_quality = kFixInvalid;  ///< NMEA GGA semantics, mapped for other receivers
  double hdop = NAN;              ///< NaN when the receiver did not report it
  int satellites = -1;            ///< -1 when unknown
  double sigma_east_m = NAN, sigma_north_m = NAN, sigma_up_m = NAN;  ///< NaN when unknown
  std::string message;  ///< which message provided the position: GGA, BESTPOS, PZS, RMC

  bool hasPosition() const {
    return std::isfinite(latitude_deg) && std::isfinite(longitude_deg);
  }
};

/** The best position message of an observation (GGA > BESTPOS > PZS > RMC); nullopt if none. */
std::optional<GpsFix> extractGpsFix(const mrpt::obs::CObservationGPS& obs);

/** Builds a GPS observation carrying `fix` as GGA and RMC (and Novatel BESTPOS when the
 * sigmas are finite, since GGA has no field for them). */
mrpt::obs::CObservationGPS::Ptr makeGpsObservation(const GpsFix& fix, const std::string& label);

}  // namespace orbis::io
