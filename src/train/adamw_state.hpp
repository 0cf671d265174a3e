#pragma once
// Private: AdamW's state of one parameter (libtorch keys it by the parameter's TensorImpl address),
// for the code that saves, restores or rolls it back (online/trainable_state.cpp, train/grpo_step.cpp).

#include <torch/optim/adamw.h>

#include <string>

namespace grpo::train::detail {

inline std::string adamw_state_key(const torch::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

/// The parameter's state, or null before the optimizer's first step on it.
inline torch::optim::AdamWParamState* adamw_state(torch::optim::AdamW& optimizer, const torch::Tensor& p) {
  auto it = optimizer.state().find(adamw_state_key(p));
  if (it == optimizer.state().end()) return nullptr;
  return static_cast<torch::optim::AdamWParamState*>(it->second.get());
}

}  // namespace grpo::train::detail
