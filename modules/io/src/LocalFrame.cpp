#include "orbis/io/LocalFrame.h"

#include <GeographicLib/LocalCartesian.hpp>

namespace orbis::io {

LocalEnuFrame::LocalEnuFrame(double lat, double lon, double alt)
    : lat0_(lat), lon0_(lon), alt0_(alt),
      frame_(std::make_unique<GeographicLib::LocalCartesian>(lat, lon, alt)) {}
LocalEnuFrame::~LocalEnuFrame() = default;
LocalEnuFrame::LocalEnuFrame(const LocalEnuFrame& o)
    : lat0_(o.lat0_), lon0_(o.lon0_), alt0_(o.alt0_),
      frame_(std::make_unique<GeographicLib::LocalCartesian>(*o.frame_)) {}
LocalEnuFrame& LocalEnuFrame::operator=(const LocalEnuFrame& o) {
  lat0_ = o.lat0_;
  lon0_ = o.lon0_;
  alt0_ = o.alt0_;
  frame_ = std::make_unique<GeographicLib::LocalCartesian>(*o.frame_);
  return *this;
}

Eigen::Vector3d LocalEnuFrame::toEnu(double lat, double lon, double alt) const {
  double x, y, z;
  frame_->Forward(lat, lon, alt, x, y, z);
  return {x, y, z};
}

Eigen::Vector3d LocalEnuFrame::toGeodetic(const Eigen::Vector3d& enu) const {
  double lat, lon, alt;
  frame_->Reverse(enu.x(), enu.y(), enu.z(), lat, lon, alt);
  return {lat, lon, alt};
}

}  // namespace orbis::io
