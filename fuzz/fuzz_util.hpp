#pragma once
// Shared by the fuzz targets: the input as text, and the one rule every target follows: a parser
// may refuse its input only with a std::exception carrying a one-line message; anything else (a
// crash, a sanitizer report, a hang, another exception, a message with a newline) is a finding.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

namespace grpo::fuzz {

inline std::string text(const std::uint8_t* data, std::size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

/// Runs `f`; a std::exception is a refusal and must say what in one non-empty line.
template <class F>
void refuse_cleanly(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    const std::string what = e.what();
    if (what.empty() || what.find('\n') != std::string::npos) {
      std::fprintf(stderr, "error message not one line: [%s]\n", what.c_str());
      std::abort();
    }
  }
}

/// A property that must hold: abort (a finding) with the message when it does not.
inline void require(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "property violated: %s\n", what);
    std::abort();
  }
}

}  // namespace grpo::fuzz
