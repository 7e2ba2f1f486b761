#include "Interrupt.h"

#include <csignal>
#include <initializer_list>

namespace orbis::app {
namespace {
std::atomic<bool> g_stop{false};
std::atomic<int> g_signal{0};

extern "C" void onStopSignal(int sig) {
  g_signal = sig;
  g_stop = true;  // lock-free atomics only: async-signal-safe
}
}  // namespace

void installStopHandlers() {
  struct sigaction sa {};
  sa.sa_handler = onStopSignal;
  sigemptyset(&sa.sa_mask);
  // Reset to the default after the first delivery: a second Ctrl-C ends a stuck program.
  sa.sa_flags = SA_RESETHAND;
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaction(sig, &sa, nullptr);
}

const std::atomic<bool>& stopFlag() { return g_stop; }
bool stopRequested() { return g_stop.load(); }
int stopExitCode() {
  const int sig = g_signal.load();
  return sig > 0 ? 128 + sig : 0;
}

}  // namespace orbis::app
