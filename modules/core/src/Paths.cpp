#include "orbis/core/Paths.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>

#include "orbis/core/Error.h"

namespace orbis::core {

namespace fs = std::filesystem;

std::string executablePath() {
  std::error_code ec;
  const auto p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

std::string dataDir(const std::string& fallback) {
  std::string tried;
  auto holdsData = [&](const fs::path& d, const std::string& why) {
    std::error_code ec;
    if (fs::is_directory(d / "vocab", ec)) return true;
    tried += "\n  " + d.string() + " (" + why + ")";
    return false;
  };
  if (const char* env = std::getenv("ORBIS_DATA_DIR"); env && *env) {
    if (holdsData(env, "ORBIS_DATA_DIR")) return fs::path(env).lexically_normal().string();
    // An explicit setting that is wrong is an error, not a reason to look elsewhere.
    throw Error("ORBIS_DATA_DIR=" + std::string(env) + " has no vocab/ folder (it should be Orbis's share/orbis)");
  }
  if (const auto exe = executablePath(); !exe.empty()) {
    // bin/orbis -> share/orbis (installed, and build/bin in the build tree); the build tree's
    // test programs sit one level deeper (build/modules/<m>/, build/tests/).
    fs::path dir = fs::path(exe).parent_path();
    for (int up = 0; up < 2 && !dir.empty(); ++up, dir = dir.parent_path()) {
      const fs::path d = (dir / ".." / "share" / "orbis").lexically_normal();
      if (holdsData(d, up == 0 ? "beside the program" : "above the program")) return d.string();
    }
  }
  if (!fallback.empty() && holdsData(fallback, "fallback")) return fs::path(fallback).lexically_normal().string();
  throw Error("Orbis's data folder (config/, vocab/) not found; tried:" + tried +
              "\nset ORBIS_DATA_DIR to the installed share/orbis folder");
}

}  // namespace orbis::core
