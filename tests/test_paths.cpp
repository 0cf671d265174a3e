// The source tree's absolute paths, compiled into this file alone (tests/CMakeLists.txt): every other
// test file is then the same object in any clone, which the compiler cache shares between clones.

#include "test_util.hpp"

#include <stdexcept>

#ifndef GRPO_SOURCE_DIR
#error "GRPO_SOURCE_DIR must be set by tests/CMakeLists.txt"
#endif

namespace grpo::test {

namespace {
std::filesystem::path existing_directory(const std::filesystem::path& dir, const char* what) {
  if (!std::filesystem::is_directory(dir)) throw std::runtime_error(std::string(what) + " not found at " + dir.string());
  return dir;
}
}  // namespace

std::filesystem::path source_dir() { return existing_directory(GRPO_SOURCE_DIR, "source tree"); }

std::filesystem::path fixtures_dir() { return existing_directory(source_dir() / "tests" / "fixtures", "test fixtures"); }

}  // namespace grpo::test
