#include "orbis/io/Calibration.h"

#include <cmath>
#include <cstdio>

namespace orbis::io {

std::string calibrationProblem(const mrpt::img::TCamera& c, const std::string& which) {
  char buf[256];
  if (c.ncols < 8 || c.nrows < 8 || c.ncols > kMaxImageSidePx || c.nrows > kMaxImageSidePx) {
    std::snprintf(buf, sizeof(buf), "%s calibration: image size %ux%u is not a camera's (8 to %u pixels a side)", which.c_str(),
                  static_cast<unsigned>(c.ncols), static_cast<unsigned>(c.nrows), kMaxImageSidePx);
    return buf;
  }
  const double fx = c.fx(), fy = c.fy(), cx = c.cx(), cy = c.cy();
  if (!std::isfinite(fx) || !std::isfinite(fy) || !(fx > 0) || !(fy > 0) || fx > 1e6 || fy > 1e6) {
    std::snprintf(buf, sizeof(buf), "%s calibration: focal length fx %g fy %g px is not a camera's (0 to 1e6)", which.c_str(), fx, fy);
    return buf;
  }
  // The principal point may sit off centre, not off the image by more than its size.
  if (!std::isfinite(cx) || !std::isfinite(cy) || std::abs(cx - 0.5 * c.ncols) > 1.0 * c.ncols || std::abs(cy - 0.5 * c.nrows) > 1.0 * c.nrows) {
    std::snprintf(buf, sizeof(buf), "%s calibration: principal point (%g, %g) px is far outside the %ux%u image", which.c_str(), cx, cy,
                  static_cast<unsigned>(c.ncols), static_cast<unsigned>(c.nrows));
    return buf;
  }
  for (size_t i = 0; i < c.dist.size(); ++i)
    if (!std::isfinite(c.dist[i])) return which + " calibration: a distortion coefficient is not finite";
  return "";
}

}  // namespace orbis::io
