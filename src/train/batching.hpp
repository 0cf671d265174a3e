#pragma once
// Private helpers shared by the trainers: a portable seeded shuffle, tokenizing records once, and
// right-padding token rows into batches.

#include "grpo/data/dialogue.hpp"
#include "grpo/text/tokenizer.hpp"
#include "grpo/train/distributed.hpp"
#include "data/random.hpp"
#include "detail/fnv1a.hpp"

#include <ATen/ATen.h>

#include <torch/nn/module.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace grpo::train::detail {

// The seed of rank `rank`'s own random draws (dropout): the run's seed on rank 0, so one process
// draws what it always drew, and streams apart from it on the other ranks.
inline std::uint64_t rank_seed(std::uint64_t seed, int rank) {
  return seed + 0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(rank);
}

// The project's FNV-1a over token rows and labels: what every rank of a data-parallel run must share.
inline std::string rows_fingerprint(const std::vector<std::vector<std::int64_t>>& rows,
                                    const std::vector<std::int64_t>& labels) {
  grpo::detail::Fnv1a hash;
  for (const auto& r : rows) {
    const auto length = static_cast<std::int64_t>(r.size());
    hash.add(&length, sizeof length);
    hash.add(r.data(), r.size() * sizeof(std::int64_t));
  }
  hash.add(labels.data(), labels.size() * sizeof(std::int64_t));
  return std::to_string(rows.size()) + " records, " + hash.hex();
}

// Rank 0's parameters and buffers into every rank's module (in place).
inline void broadcast_module(ProcessGroup& group, torch::nn::Module& module) {
  auto tensors = module.parameters();
  for (const auto& b : module.buffers()) tensors.push_back(b);
  group.broadcast(tensors);
}

// splitmix64: the same order on every platform (std::shuffle's output differs across standard libraries).
struct SplitMix64 {
  std::uint64_t state;
  std::uint64_t next() { return data::detail::splitmix64(state); }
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
