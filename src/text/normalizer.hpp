#pragma once
// Private: SentencePiece's text normalizer (normalizer.cc of libsentencepiece 0.1.97, same
// algorithm): precompiled charsmap (Darts-clone double-array trie + replacement strings), user-defined
// symbols kept intact, whitespace cleanup, dummy prefix, U+2581 escaping.

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "grpo/text/sentencepiece.hpp"
#include "text/byte_trie.hpp"

namespace grpo::text::detail {

class Normalizer {
 public:
  /// `user_defined` are the pieces the normalizer copies verbatim (longest match first).
  /// Throws std::runtime_error naming `source` when the charsmap is malformed.
  Normalizer(const SentencePieceModel::NormalizerSpec& spec, bool treat_whitespace_as_suffix,
             const std::vector<std::string>& user_defined, std::string source);

  std::string normalize(std::string_view input) const;

 private:
  /// The normalized form of the longest rule matching the start of `input` and the bytes it
  /// consumes (NormalizePrefix).
  std::pair<std::string_view, std::size_t> normalize_prefix(std::string_view input) const;

  bool add_dummy_prefix_, remove_extra_whitespaces_, escape_whitespaces_, treat_whitespace_as_suffix_;
  std::vector<std::uint32_t> units_;  // double-array trie; empty = no charsmap
  std::string replacements_;          // NUL-terminated replacement strings
  ByteTrie user_defined_;
  std::string source_;
};

}  // namespace grpo::text::detail
