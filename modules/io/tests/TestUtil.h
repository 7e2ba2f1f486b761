#pragma once
#include <unistd.h>

#include <filesystem>
#include <string>

namespace orbis::test {
/** A fresh folder under the system temp dir, removed by the destructor. */
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& name) {
    path = std::filesystem::temp_directory_path() /
           ("orbis_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string operator/(const std::string& f) const { return (path / f).string(); }
};
}  // namespace orbis::test
