/** \file Error.h
 * Exceptions thrown by Orbis libraries. Each carries enough context (file, line, observation,
 * section/key) for an application to print one clear line; libraries never exit().
 */
#pragma once

#include <stdexcept>
#include <string>

namespace orbis::core {

/** Base of all Orbis errors. */
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/** A configuration problem: unknown section/key, unparsable or out-of-range value. */
class ConfigError : public Error {
 public:
  using Error::Error;
};

/** Bad input data: missing files, wrong folder layout, unparsable numbers, corrupt logs. */
class InputError : public Error {
 public:
  using Error::Error;
};

/** The user asked the work to stop (Ctrl-C, SIGTERM, SIGHUP) where it cannot end early with a
 * partial result; the application exits with 128 + the signal's number. */
class Interrupted : public Error {
 public:
  using Error::Error;
};

/** Formats "file:line: message" (line omitted when <= 0, file omitted when empty). */
std::string where(const std::string& file, int line);

}  // namespace orbis::core
