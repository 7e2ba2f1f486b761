/** \file Time.h
 * Conversions between MRPT time stamps (100 ns ticks since 1601) and Unix time, exact for
 * integer nanosecond inputs (EuRoC) so that no precision is lost through doubles.
 */
#pragma once

#include <mrpt/core/Clock.h>

#include <cstdint>
#include <string>

namespace orbis::io {

/** Unix time in nanoseconds to an MRPT time stamp (rounded to MRPT's 100 ns tick). */
mrpt::Clock::time_point fromUnixNanoseconds(int64_t ns);
/** Unix time in seconds to an MRPT time stamp. */
mrpt::Clock::time_point fromUnixSeconds(double seconds);
/** MRPT time stamp to Unix seconds (double). */
double toUnixSeconds(mrpt::Clock::time_point t);
/** Parses "YYYY-MM-DD HH:MM:SS.fffffffff" (UTC) as in KITTI raw timestamps.txt. */
bool parseDateTimeUtc(const std::string& text, int64_t& unix_ns);
/** Parses EXIF "YYYY:MM:DD HH:MM:SS" (taken as UTC). */
bool parseExifDateTime(const std::string& text, int64_t& unix_ns);

}  // namespace orbis::io
