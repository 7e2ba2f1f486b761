#include "orbis/core/Log.h"

#include <atomic>
#include <iostream>
#include <mutex>

namespace orbis::core {
namespace {
std::atomic<int> g_level{static_cast<int>(LogLevel::Warn)};
std::mutex g_mutex;
}  // namespace

void setLogLevel(LogLevel level) { g_level = static_cast<int>(level); }
LogLevel logLevel() { return static_cast<LogLevel>(g_level.load()); }

void log(LogLevel level, const std::string& message) {
  if (static_cast<int>(level) > g_level.load()) return;
  static const char* kNames[] = {"error", "warning", "info", "debug"};
  std::lock_guard<std::mutex> lock(g_mutex);
  std::cerr << "orbis: " << kNames[static_cast<int>(level)] << ": " << message << "\n";
}

}  // namespace orbis::core
