// Fuzzes the .orbismap reader past its checksum: the input is the payload (sections), and the
// harness writes the header that makes it pass the size and checksum checks, so every byte
// reaches the section parsers (META JSON, MAPS, GEO_, DENS). Reading, describing, loading the
// maps into an Atlas and the dense maps into a builder must end in a result or a core::Error
// naming the file. A seed: the payload of a real map (see fuzz/README.md).
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "TempFile.h"
#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/pipeline/MapFile.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  // First byte: the section count the header claims (the real files have 3 or 4).
  const uint32_t sections = data[0] % 8;
  const std::string payload(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::string file = orbis::core::checksummedHeader("ORBISMAP", orbis::pipeline::kMapFileVersion, sections, payload) + payload;
  if (!orbis::fuzz::writeTemp(orbis::fuzz::tempPath(".orbismap"), file.data(), file.size())) return 0;
  try {
    const auto m = orbis::pipeline::MapFile::read(orbis::fuzz::tempPath(".orbismap"));
    (void)m.describe();
    orbis::map::Atlas atlas(m.firstMapId());
    m.loadInto(atlas);
    if (m.hasDenseMaps() && !m.monocular()) {
      orbis::mapping::MappingParams mapping;
      mapping.background = false;  // no worker thread per input
      orbis::mapping::MapBuilder builder(mapping, {}, {}, {}, m.camera());
      m.loadDense(builder);
    }
  } catch (const orbis::core::Error&) {
  }
  return 0;
}
