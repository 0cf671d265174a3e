#include "grpo/io/curve_certificate.hpp"

#include "detail/text_util.hpp"
#include "io/file_util.hpp"

#include <cstdint>
#include <sstream>
#include <stdexcept>

namespace grpo::io {
namespace {

using grpo::detail::copy_trimmed;

constexpr const char* kZ85 = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";

int z85_value(char c) {
  for (int i = 0; i < 85; ++i)
    if (kZ85[i] == c) return i;
  return -1;
}

}  // namespace

bool is_z85_key(const std::string& key) {
  if (key.size() != 40) return false;
  for (std::size_t i = 0; i < key.size(); i += 5) {  // each 5 characters: one 32-bit word, below 2^32
    std::uint64_t v = 0;
    for (std::size_t j = 0; j < 5; ++j) {
      const int d = z85_value(key[i + j]);
      if (d < 0) return false;
      v = v * 85 + static_cast<std::uint64_t>(d);
    }
    if (v > 0xffffffffULL) return false;
  }
  return true;
}

CurveCertificate parse_curve_certificate(const std::string& text, const std::string& where) {
  CurveCertificate c;
  const auto bare = copy_trimmed(text);
  if (is_z85_key(bare)) {  // a file of just one key ('=' is a Z85 character: no "name = value" parse first)
    c.public_key = bare;
    return c;
  }
  std::istringstream in(text);
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    const auto t = copy_trimmed(line);
    if (t.empty() || t[0] == '#') continue;
    const auto eq = t.find('=');
    if (eq == std::string::npos) continue;  // section names: metadata, curve
    const auto name = copy_trimmed(t.substr(0, eq));
    if (name != "public-key" && name != "secret-key") continue;  // metadata entries
    auto value = copy_trimmed(t.substr(eq + 1));
    if (value.size() >= 2 && value.front() == '"' && value.back() == '"') value = value.substr(1, value.size() - 2);
    const auto at = where + ":" + std::to_string(line_no);
    if (!is_z85_key(value)) throw std::runtime_error(at + ": " + name + " is not a 40-character Z85 CURVE key");
    auto& slot = name == "public-key" ? c.public_key : c.secret_key;
    if (!slot.empty()) throw std::runtime_error(at + ": " + name + " given twice");
    slot = value;
  }
  if (c.public_key.empty()) throw std::runtime_error(where + ": no public-key (not a ZeroMQ CURVE certificate)");
  return c;
}

CurveCertificate read_curve_certificate(const std::string& path) {
  return parse_curve_certificate(read_text_file(path), path);
}

std::string curve_certificate_text(const CurveCertificate& cert, bool with_secret) {
  std::string t = with_secret ? "#   ZeroMQ CURVE **Secret** Certificate\n"
                                "#   DO NOT PROVIDE THIS FILE TO OTHER USERS nor change its permissions.\n"
                              : "#   ZeroMQ CURVE Public Certificate\n"
                                "#   Exchange securely, or use a secure mechanism to verify the contents\n"
                                "#   of this file after exchange.\n";
  t += "#   Written by grpo keygen.\n\nmetadata\ncurve\n    public-key = \"" + cert.public_key + "\"\n";
  if (with_secret) t += "    secret-key = \"" + cert.secret_key + "\"\n";
  return t;
}

}  // namespace grpo::io
