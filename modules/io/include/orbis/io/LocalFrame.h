/** \file LocalFrame.h
 * Geodetic <-> local ENU through GeographicLib's LocalCartesian, exact both ways (MRPT's
 * ENUToGeocentric is off by ~0.25% of distance).
 */
#pragma once

#include <Eigen/Core>
#include <memory>

namespace GeographicLib {
class LocalCartesian;
}

namespace orbis::io {

class LocalEnuFrame {
 public:
  LocalEnuFrame(double latitude_deg, double longitude_deg, double altitude_m);
  ~LocalEnuFrame();
  LocalEnuFrame(const LocalEnuFrame& other);
  LocalEnuFrame& operator=(const LocalEnuFrame& other);

  Eigen::Vector3d toEnu(double latitude_deg, double longitude_deg, double altitude_m) const;
  /** Returns (lat_deg, lon_deg, alt_m). */
  Eigen::Vector3d toGeodetic(const Eigen::Vector3d& enu) const;
  double originLatitudeDeg() const { return lat0_; }
  double originLongitudeDeg() const { return lon0_; }
  double originAltitudeM() const { return alt0_; }

 private:
  double lat0_, lon0_, alt0_;
  std::unique_ptr<GeographicLib::LocalCartesian> frame_;
};

}  // namespace orbis::io
