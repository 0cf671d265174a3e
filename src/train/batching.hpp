#pragma once
// Private helpers shared by the trainers: a portable seeded shuffle, tokenizing records once, and
// right-padding token rows into batches.

#include "grpo/data/dialogue.hpp"
#include "grpo/text/tokenizer.hpp"

#include <ATen/ATen.h>

#include <cstdint>
#include <stdexcept>
#include <vector>

namespace grpo::train::detail {

// splitmix64: the same order on every platform (std::shuffle's output differs across standard libraries).
struct SplitMix64 {
  std::uint64_t state;
  std::uint64_t next() {
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  template <typename T>
  void shuffle(std::vector<T>& v) {
    for (std::size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[next() % i]);
  }
};

// Token ids of every record's "HUMAN: ... ROBOT: ..." text; an error names the record.
inline std::vector<std::vector<std::int64_t>> tokenize_records(const text::DebertaTokenizer& tokenizer,
                                                               const std::vector<data::DialogueRecord>& records) {
  std::vector<std::vector<std::int64_t>> rows;
  rows.reserve(records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    try {
      rows.push_back(tokenizer.encode(data::format_text(records[i])));
    } catch (const std::exception& e) {
      throw std::invalid_argument("record " + std::to_string(i) + " (id '" + records[i].id + "'): " + e.what());
    }
  }
  return rows;
}

// rows[idx[0..n)] right-padded into ids [n, L] and mask [n, L] on `device`.
inline std::pair<at::Tensor, at::Tensor> pad_rows(const std::vector<std::vector<std::int64_t>>& rows,
                                                  const std::size_t* idx, std::size_t n, std::int64_t pad_id,
                                                  const c10::Device& device) {
  std::size_t L = 0;
  for (std::size_t i = 0; i < n; ++i) L = std::max(L, rows[idx[i]].size());
  const auto shape = std::vector<std::int64_t>{static_cast<std::int64_t>(n), static_cast<std::int64_t>(L)};
  auto ids = at::full(shape, pad_id, at::kLong);
  auto mask = at::zeros(shape, at::kLong);
  auto* pi = ids.data_ptr<std::int64_t>();
  auto* pm = mask.data_ptr<std::int64_t>();
  for (std::size_t i = 0; i < n; ++i) {
    const auto& r = rows[idx[i]];
    for (std::size_t t = 0; t < r.size(); ++t) {
      pi[i * L + t] = r[t];
      pm[i * L + t] = 1;
    }
  }
  return {ids.to(device), mask.to(device)};
}

}  // namespace grpo::train::detail
