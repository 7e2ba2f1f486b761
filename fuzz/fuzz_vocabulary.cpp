// Fuzzes the vocabulary file reader and then uses what it accepted: loading must end in a
// vocabulary or a core::InputError naming the file; a loaded vocabulary must turn descriptors
// (taken from the input's last bytes) into a bag of words without reading out of bounds.
#include <unistd.h>

#include <opencv2/core.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "orbis/core/Error.h"
#include "orbis/features/Vocabulary.h"

namespace {
const std::string& tempPath() {
  static const std::string path = [] {
    std::string p = "/tmp/orbis_fuzz_voc_" + std::to_string(::getpid()) + ".voc";
    std::atexit([] { std::remove(tempPath().c_str()); });
    return p;
  }();
  return path;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FILE* f = std::fopen(tempPath().c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    const auto voc = orbis::features::Vocabulary::load(tempPath());
    cv::Mat desc(4, 32, CV_8U);
    for (int i = 0; i < desc.rows * desc.cols; ++i) desc.data[i] = size ? data[(size - 1 - static_cast<size_t>(i) % size)] : 0;
    orbis::features::FeatureVector fv;
    const auto bow = voc.transform(desc, &fv, 2);
    (void)orbis::features::Vocabulary::score(bow, bow);
    (void)voc.word(desc.ptr<uint8_t>(0));
    (void)voc.fingerprint();
  } catch (const orbis::core::InputError&) {
  }
  return 0;
}
