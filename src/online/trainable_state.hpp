#pragma once
// Private: what an online checkpoint holds besides the adapters (learner.json: learner_state.hpp),
// and the optimizer's file.
//
//     CHECKPOINT/adapters/            the adapters and head copy in PEFT's layout (grpo/policy/adapters.hpp)
//     CHECKPOINT/optimizer.safetensors AdamW's moments under the adapters' PEFT keys + ".exp_avg" / ".exp_avg_sq"
//     CHECKPOINT/learner.json         counters, RNG state, the applied turns, the options that matter

#include <torch/optim/adamw.h>

#include "online/learner_state.hpp"

#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

namespace grpo::online::detail {

/// The adapter parameters under their PEFT keys (grpo::policy::adapter_state).
using NamedParams = std::map<std::string, torch::Tensor>;

/// Writes exp_avg / exp_avg_sq of every parameter (zeros for one the optimizer has not stepped yet).
void save_optimizer(const std::string& path, torch::optim::AdamW& optimizer, const NamedParams& params);

/// Reads an optimizer file strictly against `params` (every key, shape; nothing extra).
std::map<std::string, torch::Tensor> read_optimizer(const std::string& path, const NamedParams& params);

/// Installs moments read by read_optimizer with `step` as every parameter's step count.
void apply_optimizer(torch::optim::AdamW& optimizer, const NamedParams& params,
                     const std::map<std::string, torch::Tensor>& moments, std::int64_t step);

std::string bytes_to_hex(const torch::Tensor& bytes);
torch::Tensor hex_to_bytes(const std::string& hex, const std::string& source);

}  // namespace grpo::online::detail
