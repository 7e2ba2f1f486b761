// Fuzzes the INI parser and the whole-schema check: any input must give a document or a
// ConfigError, never a crash, hang or other exception.
#include <cstdint>
#include <string>

#include "orbis/core/Error.h"
#include "orbis/core/Ini.h"
#include "orbis/core/Params.h"
#include "orbis/eval/Metrics.h"
#include "orbis/inspect/Inspector.h"
#include "orbis/io/Importers.h"
#include "orbis/io/Sensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  if (text.find("@include") != std::string::npos) return 0;  // no file system access
  static orbis::core::ConfigSchema schema = [] {
    orbis::core::ConfigSchema s;
    s.add<orbis::io::SensorParams>();
    s.add<orbis::io::ImportParams>();
    s.add<orbis::inspect::InspectParams>();
    s.add<orbis::eval::EvalParams>();
    return s;
  }();
  try {
    const auto doc = orbis::core::IniDocument::parse(text, "fuzz.ini");
    schema.checkDocument(doc);
    for (const auto& s : doc.sections())
      if (const auto* p = schema.find(s.name)) {
        auto fresh = p->cloneDefaults();
        fresh->loadSection(s);
        (void)fresh->toIni();
      }
  } catch (const orbis::core::ConfigError&) {
  }
  return 0;
}
