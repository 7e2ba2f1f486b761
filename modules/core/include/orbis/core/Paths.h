#pragma once
/** Where Orbis finds its shipped data (configs, vocabulary, sample logs), installed or in a build tree. */

#include <string>

namespace orbis::core {

/** The running program's own path (from /proc/self/exe); empty where it cannot be read. */
std::string executablePath();

/** The folder holding Orbis's shipped data: `config/`, `vocab/`, `grabber/` and `rawlogs/`.
 * In order: the environment variable ORBIS_DATA_DIR; `<folder of the program>/../share/orbis`, which is
 * the installed layout (bin/orbis beside share/orbis) and also the build tree's (CMake links
 * build/share/orbis to the sources); the same one level higher (the build tree's test programs
 * in build/modules/<module>/); `fallback` if given. Throws core::Error naming every place tried
 * when none holds `vocab/`. Nothing here depends on where the sources were when it was built. */
std::string dataDir(const std::string& fallback = "");

}  // namespace orbis::core
