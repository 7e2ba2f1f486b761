/** \file Interrupt.h
 * Ctrl-C (SIGINT), SIGTERM and SIGHUP as a request to stop: the verb finishes the work in hand,
 * writes what it has and exits with 128 + the signal's number (130, 143, 129). A second signal
 * ends the program at once (the default action).
 */
#pragma once

#include <atomic>

namespace orbis::app {

/** Installs the handlers; idempotent. */
void installStopHandlers();
/** Turns true at the first SIGINT, SIGTERM or SIGHUP after installStopHandlers(). */
const std::atomic<bool>& stopFlag();
bool stopRequested();
/** 128 + the signal that asked to stop; 0 when none did. */
int stopExitCode();

}  // namespace orbis::app
