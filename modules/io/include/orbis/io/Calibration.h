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

/** True for MRPT's empty calibration (focal length and principal point all 0), what an image
 * recorded by rawlog-grabber's CCameraSensor carries: no calibration at all, rather than a wrong
 * one (which calibrationProblem names). */
inline bool uncalibrated(const mrpt::img::TCamera& c) { return c.fx() == 0 && c.fy() == 0 && c.cx() == 0 && c.cy() == 0; }

}  // namespace orbis::io
