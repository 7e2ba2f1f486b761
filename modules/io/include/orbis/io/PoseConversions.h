/** \file PoseConversions.h
 * Eigen isometries to MRPT poses (sensor poses stored in observations).
 */
#pragma once

#include <Eigen/Geometry>
#include <mrpt/poses/CPose3D.h>

namespace orbis::io {

mrpt::poses::CPose3D toMrptPose(const Eigen::Isometry3d& T);

}  // namespace orbis::io
