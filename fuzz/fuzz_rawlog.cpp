// Fuzzes the streaming rawlog reader: any byte string must read as observations or end with a
// RawlogError, never crash. Inputs go through a file because MRPT streams read files.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "orbis/io/Rawlog.h"

namespace {
const std::string& tempPath() {
  // One file per process, removed when the fuzzer exits (also after a crash is written out).
  static const std::string path = [] {
    std::string p = "/tmp/orbis_fuzz_" + std::to_string(::getpid()) + ".rawlog";
    std::atexit([] { std::remove(tempPath().c_str()); });
    return p;
  }();
  return path;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = tempPath();
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    orbis::io::RawlogReader reader(path);
    orbis::io::RawlogItem item;
    size_t n = 0;
    while (reader.next(item) && ++n < 100000) {
    }
  } catch (const orbis::core::InputError&) {
  }
  return 0;
}
