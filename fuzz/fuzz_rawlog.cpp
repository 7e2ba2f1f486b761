// Fuzzes the streaming rawlog reader: any byte string must read as observations or end with a
// RawlogError, never crash. Inputs go through a file because MRPT streams read files.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "TempFile.h"
#include "orbis/io/Rawlog.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = orbis::fuzz::tempPath(".rawlog");
  if (!orbis::fuzz::writeTemp(path, data, size)) return 0;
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
