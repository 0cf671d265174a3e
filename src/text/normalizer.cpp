#include "text/normalizer.hpp"

#include <cstring>
#include <stdexcept>

#include "text/utf8.hpp"

namespace grpo::text::detail {
namespace {

// Darts-clone unit accessors (darts.h, DoubleArrayUnit).
inline bool unit_has_leaf(std::uint32_t u) { return ((u >> 8) & 1) == 1; }
inline std::uint32_t unit_value(std::uint32_t u) { return u & ((1u << 31) - 1); }
inline std::uint32_t unit_label(std::uint32_t u) { return u & ((1u << 31) | 0xFFu); }
inline std::uint32_t unit_offset(std::uint32_t u) { return (u >> 10) << ((u & (1u << 9)) >> 6); }

bool ends_with(const std::string& s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

Normalizer::Normalizer(const SentencePieceModel::NormalizerSpec& spec, bool treat_whitespace_as_suffix,
                       const std::vector<std::string>& user_defined, std::string source)
    : add_dummy_prefix_(spec.add_dummy_prefix),
      remove_extra_whitespaces_(spec.remove_extra_whitespaces),
      escape_whitespaces_(spec.escape_whitespaces),
      treat_whitespace_as_suffix_(treat_whitespace_as_suffix),
      source_(std::move(source)) {
  const std::string_view blob = spec.precompiled_charsmap;
  if (!blob.empty()) {
    const auto fail = [&](const std::string& what) {
      throw std::runtime_error(source_ + ": malformed precompiled_charsmap (" + std::to_string(blob.size()) +
                               " bytes): " + what);
    };
    if (blob.size() <= 4) fail("shorter than its 4-byte header");
    std::uint32_t trie_size = 0;
    for (int i = 0; i < 4; ++i) trie_size |= static_cast<std::uint32_t>(static_cast<unsigned char>(blob[i])) << (8 * i);
    if (trie_size > blob.size() - 4)
      fail("trie of " + std::to_string(trie_size) + " bytes but only " + std::to_string(blob.size() - 4) +
           " bytes follow the header");
    if (trie_size < 4) fail("empty trie (" + std::to_string(trie_size) + " bytes)");
    units_.resize(trie_size / 4);
    for (std::size_t i = 0; i < units_.size(); ++i) {
      std::uint32_t u = 0;
      for (int b = 0; b < 4; ++b)
        u |= static_cast<std::uint32_t>(static_cast<unsigned char>(blob[4 + 4 * i + b])) << (8 * b);
      units_[i] = u;
    }
    replacements_ = std::string(blob.substr(4 + trie_size));
  }
  std::vector<std::pair<std::string, std::int32_t>> entries;
  for (const auto& s : user_defined) entries.emplace_back(s, 0);
  user_defined_ = ByteTrie(std::move(entries));
}

std::pair<std::string_view, std::size_t> Normalizer::normalize_prefix(std::string_view input) const {
  if (input.empty()) return {};

  // User-defined symbols are copied as they are.
  if (!user_defined_.empty()) {
    const std::size_t n = user_defined_.longest_prefix(input);
    if (n > 0) return {input.substr(0, n), n};
  }

  // The longest charsmap rule (Darts-clone commonPrefixSearch over the whole input).
  std::size_t longest_length = 0;
  std::uint32_t longest_value = 0;
  if (!units_.empty()) {
    const std::size_t num_units = units_.size();
    std::size_t node = unit_offset(units_[0]);
    for (std::size_t i = 0; i < input.size(); ++i) {
      const auto c = static_cast<unsigned char>(input[i]);
      node ^= c;
      if (node >= num_units) break;  // a well-formed trie never points outside; treat as no match
      const std::uint32_t unit = units_[node];
      if (unit_label(unit) != c) break;
      node ^= unit_offset(unit);
      if (unit_has_leaf(unit)) {
        if (node >= num_units)
          throw std::runtime_error(source_ + ": malformed precompiled_charsmap: leaf unit " + std::to_string(node) +
                                   " outside the trie of " + std::to_string(num_units) + " units");
        longest_length = i + 1;
        longest_value = unit_value(units_[node]);
      }
    }
  }

  if (longest_length == 0) {
    const std::size_t n = valid_char_len(input);
    if (n == 0) return {kReplacementChar, 1};  // a malformed byte becomes U+FFFD and consumes 1 byte
    return {input.substr(0, n), n};
  }

  if (longest_value >= replacements_.size())
    throw std::runtime_error(source_ + ": malformed precompiled_charsmap: replacement offset " +
                             std::to_string(longest_value) + " outside the " + std::to_string(replacements_.size()) +
                             "-byte string blob");
  const char* begin = replacements_.data() + longest_value;
  const void* nul = std::memchr(begin, '\0', replacements_.size() - longest_value);
  if (nul == nullptr)
    throw std::runtime_error(source_ + ": malformed precompiled_charsmap: replacement at offset " +
                             std::to_string(longest_value) + " is not NUL-terminated");
  return {std::string_view(begin, static_cast<std::size_t>(static_cast<const char*>(nul) - begin)), longest_length};
}

std::string Normalizer::normalize(std::string_view input) const {
  std::string out;
  if (input.empty()) return out;

  // Leading whitespace.
  if (remove_extra_whitespaces_) {
    while (!input.empty()) {
      const auto p = normalize_prefix(input);
      if (p.first != " ") break;
      input.remove_prefix(p.second);
    }
  }
  if (input.empty()) return out;

  out.reserve(input.size() * 3);
  const auto add_ws = [&] {
    if (escape_whitespaces_) {
      out.append(kSpaceSymbol);
    } else {
      out += ' ';
    }
  };

  if (!treat_whitespace_as_suffix_ && add_dummy_prefix_) add_ws();

  bool is_prev_space = remove_extra_whitespaces_;
  while (!input.empty()) {
    const auto p = normalize_prefix(input);
    std::string_view sp = p.first;
    // Drops the leading spaces of a replacement when the previous output ended with a space.
    while (is_prev_space && !sp.empty() && sp.front() == ' ') sp.remove_prefix(1);
    if (!sp.empty()) {
      for (char c : sp) {
        if (escape_whitespaces_ && c == ' ') {
          out.append(kSpaceSymbol);
        } else {
          out += c;
        }
      }
      is_prev_space = sp.back() == ' ';
    }
    input.remove_prefix(p.second);
    if (!remove_extra_whitespaces_) is_prev_space = false;
  }

  // Trailing whitespace.
  if (remove_extra_whitespaces_) {
    const std::string_view space = escape_whitespaces_ ? kSpaceSymbol : std::string_view(" ");
    while (ends_with(out, space)) out.resize(out.size() - space.size());
  }

  if (treat_whitespace_as_suffix_ && add_dummy_prefix_) add_ws();
  return out;
}

}  // namespace grpo::text::detail
