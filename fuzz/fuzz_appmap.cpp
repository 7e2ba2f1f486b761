// Fuzzes the .appmap reader past its checksum: the input is the payload after the header, and
// the harness writes the header that passes the size and checksum checks, so every byte reaches
// the parser (origin, descriptor spec with the onnx fields of version 2, PCA projection, entries,
// descriptor matrix). Reading, summarising and one l1 and one cosine query on what was read
// must end in a result or a core::Error. Seeds: payloads of a hog map and an onnx map
// (fuzz/README.md). The first byte picks the version the header claims (1 or 2).
#include <cstdint>
#include <string>

#include "TempFile.h"
#include "orbis/appearance/AppearanceMap.h"
#include "orbis/appearance/PlaceRecognition.h"
#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint32_t version = 1 + data[0] % 2;
  const std::string payload(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::string file = orbis::core::checksummedHeader("ORBISAPP", version, 0, payload) + payload;
  const std::string path = orbis::fuzz::tempPath(".appmap");
  if (!orbis::fuzz::writeTemp(path, file.data(), file.size())) return 0;
  try {
    auto m = orbis::appearance::AppearanceMap::read(path);
    (void)m.summary();
    if (m.size() > 0 && m.dims() > 0) {
      Eigen::VectorXf q = Eigen::VectorXf::Zero(m.dims());
      q[0] = 1;
      for (const char* method : {"l1", "cosine"}) {
        orbis::appearance::RecognizerOptions o;
        o.method = method;
        o.l1.working_set = 2;  // the working-set path and its check, on small maps too
        (void)orbis::appearance::PlaceRecognizer(m, o).queryOnce(q);
      }
    }
  } catch (const orbis::core::Error&) {
  }
  return 0;
}
