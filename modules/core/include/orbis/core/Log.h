/** \file Log.h
 * Minimal leveled logging to stderr. The level is process-wide and set once by the application.
 */
#pragma once

#include <string>

namespace orbis::core {

enum class LogLevel { Error = 0, Warn = 1, Info = 2, Debug = 3 };

void setLogLevel(LogLevel level);
LogLevel logLevel();
void log(LogLevel level, const std::string& message);
inline void logWarn(const std::string& m) { log(LogLevel::Warn, m); }
inline void logInfo(const std::string& m) { log(LogLevel::Info, m); }
inline void logDebug(const std::string& m) { log(LogLevel::Debug, m); }

}  // namespace orbis::core
