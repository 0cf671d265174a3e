#pragma once
// Private UTF-8 helpers with exactly SentencePiece's notion of a character and of validity.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace grpo::text::detail {

/// UTF-8 of U+2581 (LOWER ONE EIGHTH BLOCK), SentencePiece's whitespace symbol.
inline constexpr std::string_view kSpaceSymbol = "\xE2\x96\x81";
/// UTF-8 of U+FFFD (REPLACEMENT CHARACTER).
inline constexpr std::string_view kReplacementChar = "\xEF\xBF\xBD";

/// Byte length of the character that starts with `lead`, from the high nibble alone (SentencePiece's
/// OneCharLen): 0x00-0xBF -> 1, 0xC0-0xDF -> 2, 0xE0-0xEF -> 3, 0xF0-0xFF -> 4. Callers clip it to
/// the bytes left.
inline std::size_t one_char_len(unsigned char lead) {
  static constexpr unsigned char kTable[16] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2, 2, 3, 4};
  return kTable[lead >> 4];
}

inline bool is_trail_byte(unsigned char c) { return (c & 0xC0) == 0x80; }

inline bool is_valid_codepoint(std::uint32_t c) { return c < 0xD800 || (c >= 0xE000 && c <= 0x10FFFF); }

/// Length of the well-formed UTF-8 character at the start of `s`, or 0 when it is malformed
/// (truncated, overlong, a surrogate, above U+10FFFF, a stray trail byte). `s` must not be empty.
/// Same rules as SentencePiece's IsValidDecodeUTF8 (which also accepts an encoded U+FFFD).
inline std::size_t valid_char_len(std::string_view s) {
  const auto b0 = static_cast<unsigned char>(s[0]);
  const std::size_t len = s.size();
  if (b0 < 0x80) return 1;
  if ((b0 & 0xE0) == 0xC0) {
    if (len < 2) return 0;
    const auto b1 = static_cast<unsigned char>(s[1]);
    const std::uint32_t cp = ((b0 & 0x1Fu) << 6) | (b1 & 0x3Fu);
    return is_trail_byte(b1) && cp >= 0x80 && is_valid_codepoint(cp) ? 2 : 0;
  }
  if ((b0 & 0xF0) == 0xE0) {
    if (len < 3) return 0;
    const auto b1 = static_cast<unsigned char>(s[1]), b2 = static_cast<unsigned char>(s[2]);
    const std::uint32_t cp = ((b0 & 0x0Fu) << 12) | ((b1 & 0x3Fu) << 6) | (b2 & 0x3Fu);
    return is_trail_byte(b1) && is_trail_byte(b2) && cp >= 0x800 && is_valid_codepoint(cp) ? 3 : 0;
  }
  if ((b0 & 0xF8) == 0xF0) {
    if (len < 4) return 0;
    const auto b1 = static_cast<unsigned char>(s[1]), b2 = static_cast<unsigned char>(s[2]),
               b3 = static_cast<unsigned char>(s[3]);
    const std::uint32_t cp =
        ((b0 & 0x07u) << 18) | ((b1 & 0x3Fu) << 12) | ((b2 & 0x3Fu) << 6) | (b3 & 0x3Fu);
    return is_trail_byte(b1) && is_trail_byte(b2) && is_trail_byte(b3) && cp >= 0x10000 &&
                   is_valid_codepoint(cp)
               ? 4
               : 0;
  }
  return 0;
}

/// Decodes the well-formed character at the start of `s` (valid_char_len(s) == n > 0).
inline std::uint32_t decode_char(std::string_view s, std::size_t n) {
  const auto b = [&](std::size_t i) { return static_cast<std::uint32_t>(static_cast<unsigned char>(s[i])); };
  switch (n) {
    case 1: return b(0);
    case 2: return ((b(0) & 0x1F) << 6) | (b(1) & 0x3F);
    case 3: return ((b(0) & 0x0F) << 12) | ((b(1) & 0x3F) << 6) | (b(2) & 0x3F);
    default: return ((b(0) & 0x07) << 18) | ((b(1) & 0x3F) << 12) | ((b(2) & 0x3F) << 6) | (b(3) & 0x3F);
  }
}

/// Appends the UTF-8 encoding of a valid code point.
inline void append_utf8(std::string& out, std::uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (cp >> 18));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

/// Printable form of arbitrary bytes for error messages: ASCII kept, other bytes as \xNN,
/// cut to `max_bytes`.
inline std::string escape_bytes(std::string_view s, std::size_t max_bytes = 64) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (std::size_t i = 0; i < s.size() && i < max_bytes; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7F && c != '\\') {
      out += static_cast<char>(c);
    } else {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  if (s.size() > max_bytes) out += "...";
  return out;
}

}  // namespace grpo::text::detail
