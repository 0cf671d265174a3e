// Process-wide settings of grpo/runtime.hpp that the other tests do not exercise.

#include <grpo/runtime.hpp>

#include <doctest/doctest.h>

#include <cstdlib>
#include <cstring>
#include <vector>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

TEST_CASE("keep_freed_memory: large blocks come from malloc's heap, and freeing them hands nothing back") {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__) || !defined(__GLIBC__)
  MESSAGE("skipped: the sanitizers replace glibc's malloc, whose settings this is");
#else
  REQUIRE(grpo::keep_freed_memory());
  const auto before = mallinfo2();
  std::vector<void*> blocks;
  for (int i = 0; i < 8; ++i) {  // 128 MiB in blocks of 16 MiB, each touched
    blocks.push_back(std::malloc(std::size_t{16} << 20));
    REQUIRE(blocks.back() != nullptr);
    std::memset(blocks.back(), 1, std::size_t{16} << 20);
  }
  const auto during = mallinfo2();
  // None is an mmap of its own (glibc's threshold starts at 128 KiB and moves with what was freed).
  CHECK(during.hblkhd < before.hblkhd + (std::size_t{16} << 20));
  for (auto it = blocks.rbegin(); it != blocks.rend(); ++it) std::free(*it);
  const auto after = mallinfo2();
  // The freed top of the heap stays for the next tensors (glibc trims above 2x its threshold).
  CHECK(after.arena >= during.arena);
#endif
}
