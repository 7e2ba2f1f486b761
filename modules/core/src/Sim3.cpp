#include "orbis/core/Sim3.h"

#include <Eigen/Dense>

#include <cmath>

#include "orbis/core/Error.h"

namespace orbis::core {

std::ostream& operator<<(std::ostream& os, const Sim3& s) {
  const Eigen::AngleAxisd aa(s.R);
  return os << "Sim3(scale " << s.scale << ", rotation " << aa.angle() * 180.0 / M_PI << " deg about [" << aa.axis().transpose()
            << "], t [" << s.t.transpose() << "])";
}

Sim3 umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale) {
  if (src.cols() < 2 || dst.cols() != src.cols())
    throw Error("similarity fit needs at least 2 paired points (got " + std::to_string(src.cols()) + " and " +
                std::to_string(dst.cols()) + ")");
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, with_scale);
  const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
  Sim3 out;
  out.scale = with_scale ? std::cbrt(sR.determinant()) : 1.0;
  out.R = sR / out.scale;
  out.t = T.topRightCorner<3, 1>();
  return out;
}

Sim3 umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst, bool with_scale) {
  Eigen::Matrix3Xd s(3, static_cast<Eigen::Index>(src.size())), d(3, static_cast<Eigen::Index>(dst.size()));
  for (size_t k = 0; k < src.size(); ++k) s.col(static_cast<Eigen::Index>(k)) = src[k];
  for (size_t k = 0; k < dst.size(); ++k) d.col(static_cast<Eigen::Index>(k)) = dst[k];
  return umeyama(s, d, with_scale);
}

}  // namespace orbis::core
