// A whole file as text ("" when it cannot be read): the sweep's results, summaries and configs.
#pragma once

#include <fstream>
#include <sstream>
#include <string>

namespace orbis::sweep {

inline std::string readText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace orbis::sweep
