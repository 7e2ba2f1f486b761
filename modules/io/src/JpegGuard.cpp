// libjpeg's default error handler ends the process: jpeg_std_error() installs an error_exit that
// prints the message and calls exit(EXIT_FAILURE). MRPT 2.5's CImage::loadFromStreamAsJPEG (the
// reader of JPEG-compressed images embedded in a rawlog) keeps that default, so one corrupt
// image in a log ended `orbis` with status 1 and libjpeg's one line ("Not a JPEG file: starts
// with 0x30 0x30"), naming neither the log nor the observation, and writing none of the run's
// remaining outputs (found by fuzz_rawlog, tests/data/fuzz_regressions/jpeg_exit.rawlog).
//
// The program defines jpeg_std_error itself, which interposes libjpeg's for every caller in the
// process (as AllocationBudget.cpp does for mrpt::aligned_malloc): it calls libjpeg's own (found
// with dlsym(RTLD_NEXT)) and replaces only error_exit, by one that throws core::InputError with
// libjpeg's message. The exception unwinds through libjpeg's C frames (x86-64 code carries
// unwind tables) into MRPT's deserialiser and on to RawlogReader, which reports "corrupt rawlog
// at object #N, byte offset B: corrupt JPEG image: ...". Callers that install their own
// error_exit after jpeg_std_error (OpenCV's imgcodecs, GDAL) are not affected. The one
// jpeg_decompress_struct of the failed image is not destroyed (a few KB, once per corrupt image).
#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>
#include <string>

extern "C" {
#include <jpeglib.h>
}

#include "JpegGuard.h"
#include "orbis/core/Error.h"

namespace {

using StdErrorFn = struct jpeg_error_mgr* (*)(struct jpeg_error_mgr*);

StdErrorFn libjpegStdError() {
  static const StdErrorFn real = reinterpret_cast<StdErrorFn>(dlsym(RTLD_NEXT, "jpeg_std_error"));
  return real;
}

[[noreturn]] void throwingErrorExit(j_common_ptr cinfo) {
  char message[JMSG_LENGTH_MAX] = {0};
  if (cinfo && cinfo->err && cinfo->err->format_message) (*cinfo->err->format_message)(cinfo, message);
  throw orbis::core::InputError(std::string("corrupt JPEG image: ") + (message[0] ? message : "libjpeg error"));
}

}  // namespace

extern "C" struct jpeg_error_mgr* jpeg_std_error(struct jpeg_error_mgr* err) {
  const StdErrorFn real = libjpegStdError();
  if (!real) {
    // libjpeg is linked statically into a caller, or not at all: nothing to interpose.
    std::fputs("orbis: libjpeg's jpeg_std_error was not found (dlsym RTLD_NEXT)\n", stderr);
    std::abort();
  }
  struct jpeg_error_mgr* e = real(err);
  e->error_exit = throwingErrorExit;
  return e;
}

namespace orbis::io::detail {
bool jpegGuardInstalled() { return libjpegStdError() != nullptr; }
}  // namespace orbis::io::detail
