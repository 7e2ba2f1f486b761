/** \file JpegGuard.h
 * libjpeg's default error_exit ends the process; JpegGuard.cpp makes it throw core::InputError
 * instead (see there). */
#pragma once

namespace orbis::io::detail {
/** True when libjpeg's own jpeg_std_error was found under the program's (always, with the
 * system's shared libjpeg). Called by registerMrptClasses(), which also keeps JpegGuard.cpp in
 * the program: its jpeg_std_error is referenced only by shared libraries. */
bool jpegGuardInstalled();
}  // namespace orbis::io::detail
