#pragma once
// A small DeBERTa-v3 policy with random weights and non-zero adapters, for the tests that need a
// policy whose reference (adapters off) differs from it, without the shared trained model.

#include <grpo/model/deberta.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/emotion_policy.hpp>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <cstdint>

namespace grpo::test {

/// Hidden 32, 3 layers of 4 heads, a vocabulary of 120, relative attention as DeBERTa-v3's.
inline model::DebertaConfig small_config() {
  model::DebertaConfig c;
  c.vocab_size = 120;
  c.hidden_size = 32;
  c.num_hidden_layers = 3;
  c.num_attention_heads = 4;
  c.intermediate_size = 64;
  c.relative_attention = true;
  c.position_biased_input = false;
  c.c2p = c.p2c = true;
  c.share_att_key = true;
  c.norm_rel_ebd_layer_norm = true;
  c.position_buckets = 16;  // 2S = 32 relative rows; L = 5 uses 9 of them, L = 40 all (log buckets)
  c.max_position_embeddings = 128;
  return c;
}

/// small_config() with six classes, weights from `seed`, the default adapters drawn from seed + 1
/// (not zero, so the policy and its reference differ), in eval mode.
inline policy::EmotionPolicy adapted_policy(std::uint64_t seed) {
  policy::EmotionPolicy p(small_config(), 6);
  policy::init_weights(*p, seed);
  policy::AdapterOptions a;
  policy::inject_adapters(*p, a);
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed + 1);
  for (auto& [name, t] : policy::adapter_state(*p)) t.normal_(0.0, 0.05, gen);
  p->eval();
  return p;
}

}  // namespace grpo::test
