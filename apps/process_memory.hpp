#pragma once
// How grpo's executables set up the process's allocator, once, at start (shared by grpo and grpo-robot).

#include <grpo/runtime.hpp>

#include <cstdlib>
#include <string>

namespace grpo::apps {

/// grpo::keep_freed_memory() (freed tensors' pages reused instead of faulted in again:
/// docs/performance.md), unless GRPO_MALLOC_DEFAULTS=1 asks for glibc's own settings.
inline void set_up_process_memory() {
  const char* defaults = std::getenv("GRPO_MALLOC_DEFAULTS");
  if (defaults == nullptr || std::string(defaults) != "1") grpo::keep_freed_memory();
}

}  // namespace grpo::apps
