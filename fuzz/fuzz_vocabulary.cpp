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

#include "TempFile.h"
#include "orbis/core/Error.h"
#include "orbis/features/Vocabulary.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (!orbis::fuzz::writeTemp(orbis::fuzz::tempPath(".voc"), data, size)) return 0;
  try {
    const auto voc = orbis::features::Vocabulary::load(orbis::fuzz::tempPath(".voc"));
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
