// The one temporary file a harness feeds its readers through (they take paths): per process,
// removed when the fuzzer exits, also after a crash is written out.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace orbis::fuzz {

inline const std::string& tempPath(const char* suffix) {
  static const std::string path = [suffix] {
    std::string p = "/tmp/orbis_fuzz_" + std::to_string(::getpid()) + suffix;
    std::atexit([] { std::remove(tempPath("").c_str()); });
    return p;
  }();
  return path;
}

/** Writes the input to the temporary file; false if it cannot. */
inline bool writeTemp(const std::string& path, const void* data, size_t size) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  return true;
}

}  // namespace orbis::fuzz
