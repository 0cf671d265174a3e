#include "grpo/nn/lora.hpp"

#include <torch/nn/functional/dropout.h>
#include <torch/nn/init.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <cmath>
#include <stdexcept>

namespace grpo::nn {

double LoraOptions::scaling() const {
  if (r_ <= 0) throw std::invalid_argument("LoRA rank must be positive, got " + std::to_string(r_));
  return use_rslora_ ? alpha_ / std::sqrt(static_cast<double>(r_)) : alpha_ / static_cast<double>(r_);
}

LoraLinearImpl::LoraLinearImpl(std::int64_t in_features, std::int64_t out_features, bool with_bias)
    : in_features_(in_features), out_features_(out_features) {
  // The same initialisation as torch::nn::Linear (and PyTorch's nn.Linear).
  weight = register_parameter("weight", torch::empty({out_features, in_features}));
  torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));
  if (with_bias) {
    bias = register_parameter("bias", torch::empty({out_features}));
    const double bound = in_features > 0 ? 1.0 / std::sqrt(static_cast<double>(in_features)) : 0.0;
    torch::nn::init::uniform_(bias, -bound, bound);
  }
}

torch::Tensor LoraLinearImpl::forward(const torch::Tensor& x) {
  auto y = nn::linear(x, weight, bias);
  if (!has_adapter() || !enabled_ || merged_) return y;
  auto h = options_.dropout() > 0 ? torch::dropout(x, options_.dropout(), is_training()) : x;
  return y + lora_B(lora_A(h)) * options_.scaling();
}

void LoraLinearImpl::add_adapter(const LoraOptions& options) {
  if (has_adapter()) throw std::logic_error("LoraLinear already has an adapter");
  options.scaling();  // validates r
  options_ = options;
  lora_A = register_module("lora_A", torch::nn::Linear(torch::nn::LinearOptions(in_features_, options.r()).bias(false)));
  lora_B = register_module("lora_B", torch::nn::Linear(torch::nn::LinearOptions(options.r(), out_features_).bias(false)));
  {
    torch::NoGradGuard no_grad;
    torch::nn::init::kaiming_uniform_(lora_A->weight, std::sqrt(5.0));
    lora_B->weight.zero_();
  }
  lora_A->to(weight.device(), weight.scalar_type());
  lora_B->to(weight.device(), weight.scalar_type());
  weight.set_requires_grad(false);
  if (bias.defined()) bias.set_requires_grad(false);
  enabled_ = true;
  merged_ = false;
}

void LoraLinearImpl::remove_adapter() {
  if (!has_adapter()) return;
  if (merged_) unmerge();
  unregister_module("lora_A");
  unregister_module("lora_B");
  lora_A = nullptr;
  lora_B = nullptr;
  weight.set_requires_grad(true);
  if (bias.defined()) bias.set_requires_grad(true);
}

const LoraOptions& LoraLinearImpl::adapter_options() const {
  if (!has_adapter()) throw std::logic_error("LoraLinear has no adapter");
  return options_;
}

void LoraLinearImpl::set_adapter_enabled(bool enabled) {
  if (!has_adapter()) throw std::logic_error("LoraLinear has no adapter to enable or disable");
  if (!enabled && merged_) throw std::logic_error("cannot disable a merged LoRA adapter: unmerge() first");
  enabled_ = enabled;
}

torch::Tensor LoraLinearImpl::delta_weight() const {
  if (!has_adapter()) throw std::logic_error("LoraLinear has no adapter");
  return torch::matmul(lora_B->weight, lora_A->weight) * options_.scaling();
}

void LoraLinearImpl::merge() {
  if (!has_adapter() || merged_) return;
  if (!enabled_) throw std::logic_error("cannot merge a switched-off LoRA adapter");
  torch::NoGradGuard no_grad;
  unmerged_weight_ = weight.detach().clone();  // unmerge() restores it bit for bit
  weight.add_(delta_weight());
  merged_ = true;
}

void LoraLinearImpl::unmerge() {
  if (!has_adapter() || !merged_) return;
  torch::NoGradGuard no_grad;
  weight.copy_(unmerged_weight_);
  unmerged_weight_ = torch::Tensor();
  merged_ = false;
}

}  // namespace grpo::nn
