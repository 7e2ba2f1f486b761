/** \file PoseConversions.h
 * Eigen isometries to and from MRPT poses (sensor poses stored in observations).
 */
#pragma once

#include <Eigen/Geometry>
#include <mrpt/poses/CPose3D.h>

namespace orbis::io {

mrpt::poses::CPose3D toMrptPose(const Eigen::Isometry3d& T);
Eigen::Isometry3d toEigen(const mrpt::poses::CPose3D& pose);

}  // namespace orbis::io
