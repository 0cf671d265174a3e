#pragma once
// Private text helpers shared by the readers and writers (ASCII whitespace and case only).

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <string>
#include <string_view>

namespace grpo::detail {

/// `v` with `digits` decimals ("%.*f").
inline std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

inline std::string_view trim(std::string_view s) {
  auto is_space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

/// The first line of a message (libtorch's carry a stack trace after it).
inline std::string first_line(std::string_view s) { return std::string(s.substr(0, s.find('\n'))); }

/// trim() as a string of its own.
inline std::string copy_trimmed(std::string_view s) { return std::string(trim(s)); }

/// `s` with its first letter in upper case ("my brother" -> "My brother"; ASCII only).
inline std::string capitalized(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

inline std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

/// `s` as it may appear inside a one-line error message: control characters (a newline, a tab,
/// a NUL) written as \n, \t, \xNN, and at most `max` bytes, "..." marking a cut.
inline std::string printable(std::string_view s, std::size_t max = 80) {
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (out.size() >= max) {
      out += "...";
      break;
    }
    const auto c = static_cast<unsigned char>(s[i]);
    if (c == '\n') out += "\\n";
    else if (c == '\r') out += "\\r";
    else if (c == '\t') out += "\\t";
    else if (c < 0x20 || c == 0x7f) out += std::string("\\x") + hex[c >> 4] + hex[c & 15];
    else out += static_cast<char>(c);
  }
  return out;
}

}  // namespace grpo::detail
