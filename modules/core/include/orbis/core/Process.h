/** \file Process.h
 * Facts about this process that runs report.
 */
#pragma once

namespace orbis::core {

/** Resident set size in MiB from /proc/self/statm (0 where it cannot be read). */
double residentMegabytes();

}  // namespace orbis::core
