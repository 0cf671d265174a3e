#pragma once
/// \file
/// The group sampler of GRPO for a categorical policy (torch-level, pure function).
///
/// Dimensions: B inputs, G candidates per input, K classes.
///
/// Example:
///
///     grpo::rl::SamplerOptions options;          // G = 4, with replacement, shown uniformly (the paper)
///     auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
///     auto s = grpo::rl::sample_groups(logits, options, gen);
///     // s.candidates [B, G], s.logp [B, G], s.displayed [B] (index into G), s.displayed_class [B]

#include "grpo/rl/choices.hpp"

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>

namespace grpo::rl {

struct SamplerOptions {
  std::int64_t group_size = 4;     ///< G (the paper: 4 online, 10 offline)
  bool with_replacement = true;    ///< without replacement requires G <= K
  double temperature = 1.0;        ///< sampling distribution softmax(logits / T)
  DisplayRule display = DisplayRule::kUniform;
};

struct GroupSample {
  at::Tensor candidates;       ///< [B, G] int64 class ids
  at::Tensor logp;             ///< [B, G] log-probability of each candidate under the sampling distribution
  at::Tensor log_probs;        ///< [B, K] the sampling distribution, log_softmax(logits / T)
  at::Tensor displayed;        ///< [B] int64 index into the group
  at::Tensor displayed_class;  ///< [B] int64 class shown
};

/// Samples G candidates per row of `logits` [B, K] (no gradient flows through the result).
/// Reproducible for a given generator state. Throws std::invalid_argument for G < 1, T <= 0, or
/// G > K without replacement.
GroupSample sample_groups(const at::Tensor& logits, const SamplerOptions& options, at::Generator generator);

}  // namespace grpo::rl
