#pragma once
// Shared helpers for the test binaries: fixture paths and scratch directories.

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <stdexcept>
#include <string>

namespace grpo::test {

/// The source tree's root (datasets/, tests/fixtures/ ...). Defined in test_paths.cpp, the one
/// file compiled with the tree's absolute path, so that every other test file compiles to the same
/// object in any clone (the compiler cache shares them). Throws when the directory is missing.
std::filesystem::path source_dir();

/// The directory of the committed fixtures (tests/fixtures). Throws when it is missing, so that a
/// test that needs a fixture fails loudly instead of skipping.
std::filesystem::path fixtures_dir();

inline std::filesystem::path fixture(const std::string& relative) {
  auto p = fixtures_dir() / relative;
  if (!std::filesystem::exists(p)) throw std::runtime_error("test fixture missing: " + p.string());
  return p;
}

/// A fresh directory under the system temp dir, removed with everything in it on destruction.
class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    auto base = std::filesystem::temp_directory_path();
    for (int attempt = 0; attempt < 100; ++attempt) {
      auto candidate = base / ("grpo-test-" + std::to_string(rd()));
      if (std::filesystem::create_directory(candidate)) {
        path_ = candidate;
        return;
      }
    }
    throw std::runtime_error("could not create a temporary directory under " + base.string());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

inline std::string read_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void write_file(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error("cannot write " + p.string());
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

/// The message of the exception `f` throws, or "(no exception)".
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

}  // namespace grpo::test
