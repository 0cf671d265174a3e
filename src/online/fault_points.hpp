#pragma once
// Private test hooks of the online loop, driven by environment variables so that a test can
// make a real `grpo online` process slow or kill it at a chosen point (see docs/online.md):
//
//     GRPO_TEST_KILL_AT=update|checkpoint-files|before-current|after-current   SIGKILL at that point
//     GRPO_TEST_SLOW_UPDATE_MS=N                                               every update sleeps N ms
//     GRPO_TEST_POISON_UPDATE=1                                                every update's loss is NaN
//
// Only in a library configured with GRPO_FAULT_POINTS=ON (the default when the tests are built);
// otherwise every hook is an empty inline function and the variables are never read.

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

#ifndef GRPO_FAULT_POINTS
#error "GRPO_FAULT_POINTS must be 0 or 1 (CMakeLists.txt sets it on the files that include this one)"
#endif

namespace grpo::online::detail {

#if GRPO_FAULT_POINTS

/// Kills the process (SIGKILL: no handler, no flush, no destructor) when GRPO_TEST_KILL_AT names
/// `point`, after saying so on stderr ("grpo: fault point NAME reached: SIGKILL"), so that a test
/// can tell that it died there and not somewhere else.
inline void fault_point(const char* point) {
  const char* at = std::getenv("GRPO_TEST_KILL_AT");
  if (at == nullptr || std::strcmp(at, point) != 0) return;
  std::fprintf(stderr, "grpo: fault point %s reached: SIGKILL\n", point);
  std::fflush(stderr);
  std::raise(SIGKILL);
}

/// Sleeps GRPO_TEST_SLOW_UPDATE_MS milliseconds (0 when unset or not a number).
inline void slow_update_hook() {
  const char* ms = std::getenv("GRPO_TEST_SLOW_UPDATE_MS");
  if (ms == nullptr) return;
  const long n = std::strtol(ms, nullptr, 10);
  if (n > 0) std::this_thread::sleep_for(std::chrono::milliseconds(n));
}

/// Whether GRPO_TEST_POISON_UPDATE=1 asks for a NaN loss (to test that such updates are discarded).
inline bool poison_update_hook() {
  const char* v = std::getenv("GRPO_TEST_POISON_UPDATE");
  return v != nullptr && std::strcmp(v, "1") == 0;
}

#else

inline void fault_point(const char*) {}
inline void slow_update_hook() {}
inline bool poison_update_hook() { return false; }

#endif

}  // namespace grpo::online::detail
