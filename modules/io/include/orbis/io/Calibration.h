/** \file Calibration.h
 * Plausibility of a camera calibration as a rawlog carries it (mrpt::img::TCamera): what `run`
 * refuses and `inspect` reports, with the values printed as stored (unsigned sizes, not -1).
 */
#pragma once

#include <mrpt/img/TCamera.h>

#include <string>

namespace orbis::io {

/** Largest image side accepted, in pixels (the largest camera sensors have about 14,000). */
constexpr unsigned kMaxImageSidePx = 30000;

/** "" when `camera` is a usable pinhole calibration; else what is wrong with it ("image size
 * 0x0 ..."), naming `which` ("left camera", "camera"). */
std::string calibrationProblem(const mrpt::img::TCamera& camera, const std::string& which = "camera");

}  // namespace orbis::io
