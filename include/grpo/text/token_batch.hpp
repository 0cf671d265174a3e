#pragma once
/// \file
/// A batch of tokenized sequences, laid out row-major as the encoder takes them.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace grpo::text {

/// Token ids and attention mask of `batch` sequences, right-padded to `length`.
///
/// Both vectors hold `batch * length` values, row-major ([B, L]). `attention_mask` is 1 for a
/// real token and 0 for padding.
struct TokenBatch {
  std::int64_t batch = 0;                  ///< B: number of sequences.
  std::int64_t length = 0;                 ///< L: tokens per sequence after padding.
  std::vector<std::int64_t> input_ids;     ///< [B, L] token ids.
  std::vector<std::int64_t> attention_mask;///< [B, L] 1 = token, 0 = padding.

  /// Number of real tokens in row `b`.
  std::int64_t row_length(std::int64_t b) const {
    std::int64_t n = 0;
    for (std::int64_t t = 0; t < length; ++t) n += attention_mask[b * length + t] != 0;
    return n;
  }

  /// Throws std::invalid_argument when the sizes disagree or the mask holds values other than 0/1.
  void validate() const {
    if (batch < 0 || length < 0)
      throw std::invalid_argument("TokenBatch: negative shape [" + std::to_string(batch) + ", " +
                                  std::to_string(length) + "]");
    const auto n = static_cast<std::size_t>(batch * length);
    if (input_ids.size() != n || attention_mask.size() != n)
      throw std::invalid_argument("TokenBatch: shape [" + std::to_string(batch) + ", " +
                                  std::to_string(length) + "] needs " + std::to_string(n) +
                                  " values, got " + std::to_string(input_ids.size()) + " ids and " +
                                  std::to_string(attention_mask.size()) + " mask values");
    for (auto m : attention_mask)
      if (m != 0 && m != 1)
        throw std::invalid_argument("TokenBatch: attention_mask values must be 0 or 1, got " +
                                    std::to_string(m));
  }
};

}  // namespace grpo::text
