#include "grpo/nn/lora.hpp"

#include "grpo/runtime.hpp"
#include "packed_linear.hpp"

#include <torch/csrc/autograd/function.h>
#include <torch/csrc/autograd/functions/utils.h>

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

namespace {
thread_local bool skip_init = false;
}  // namespace

SkipInitGuard::SkipInitGuard() : previous_(skip_init) { skip_init = true; }
SkipInitGuard::~SkipInitGuard() { skip_init = previous_; }
bool SkipInitGuard::active() { return skip_init; }

LoraLinearImpl::LoraLinearImpl(std::int64_t in_features, std::int64_t out_features, bool with_bias)
    : in_features_(in_features), out_features_(out_features) {
  // The same initialisation as torch::nn::Linear (and PyTorch's nn.Linear), unless skipped.
  weight = register_parameter("weight", torch::empty({out_features, in_features}));
  if (!skip_init) torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));
  if (with_bias) {
    bias = register_parameter("bias", torch::empty({out_features}));
    const double bound = in_features > 0 ? 1.0 / std::sqrt(static_cast<double>(in_features)) : 0.0;
    if (!skip_init) torch::nn::init::uniform_(bias, -bound, bound);
  }
}

namespace {

// The base product through a packed weight; its backward gives the input's gradient from the
// same packed weight (the weight itself does not train).
struct PackedBackward : torch::autograd::Node {
  std::shared_ptr<detail::PackedLinear> packed;
  torch::autograd::variable_list apply(torch::autograd::variable_list&& grads) override {
    if (!grads[0].defined()) return {at::Tensor()};
    return {packed->backward_input(grads[0])};
  }
  std::string name() const override { return "grpo::PackedLinearBackward"; }
};

at::Tensor packed_product_with_grad(const at::Tensor& x, const std::shared_ptr<detail::PackedLinear>& packed) {
  at::Tensor y;
  {
    at::NoGradGuard no_grad;
    y = packed->forward(x);
  }
  auto node = std::shared_ptr<PackedBackward>(new PackedBackward(), torch::autograd::deleteNode);
  node->packed = packed;
  node->set_next_edges(torch::autograd::collect_next_edges(x));
  torch::autograd::set_history(y, node);
  return y;
}

}  // namespace

bool LoraLinearImpl::pack(Precision precision) {
  if (dense_released_) {
    if (packed_ && packed_precision() != precision)
      throw std::logic_error("cannot repack a LoraLinear in another precision after its dense weight was released");
    return static_cast<bool>(packed_);
  }
  unpack();
  if (matmul_kernels() != MatmulKernels::kOneDnn || merged_) return false;
  if (!weight.device().is_cpu() || weight.scalar_type() != at::kFloat || weight.requires_grad()) return false;
  if (bias.defined() && (bias.scalar_type() != at::kFloat || bias.requires_grad())) return false;
  packed_ = std::make_shared<detail::PackedLinear>(weight, bias,
                                                   precision == Precision::kBFloat16 ? at::kBFloat16 : at::kFloat);
  packed_weight_version_ = weight._version();
  packed_bias_version_ = bias.defined() ? bias._version() : 0;
  packed_weight_data_ = weight.data_ptr();
  return true;
}

Precision LoraLinearImpl::packed_precision() const {
  return packed_ && packed_->storage() == at::kBFloat16 ? Precision::kBFloat16 : Precision::kFloat32;
}

std::size_t LoraLinearImpl::packed_bytes() const { return packed_ ? packed_->bytes() : 0; }

void LoraLinearImpl::unpack() {
  if (dense_released_) throw std::logic_error("cannot unpack a LoraLinear whose dense weight was released");
  packed_.reset();
}

void LoraLinearImpl::share_pack(const LoraLinearImpl& other) {
  if (!other.packed_ || other.weight.data_ptr() != weight.data_ptr())
    throw std::logic_error("share_pack: the other layer has no pack of this layer's weight");
  packed_ = other.packed_;
  packed_weight_version_ = weight._version();
  packed_bias_version_ = bias.defined() ? bias._version() : 0;
  packed_weight_data_ = weight.data_ptr();
}

bool LoraLinearImpl::shares_base_with(const LoraLinearImpl& other) const {
  if (merged_ || other.merged_) return false;
  if (bias.defined() != other.bias.defined() || (bias.defined() && bias.data_ptr() != other.bias.data_ptr())) return false;
  if (packed_ && packed_ == other.packed_ && packed_valid() && other.packed_valid()) return true;
  return !dense_released_ && !other.dense_released_ && weight.data_ptr() == other.weight.data_ptr();
}

void LoraLinearImpl::release_dense_weight() {
  if (merged_) throw std::logic_error("cannot release the weight of a merged LoraLinear");
  if (packed_ && !packed_valid()) throw std::logic_error("cannot release a weight whose pack is stale");
  torch::NoGradGuard no_grad;
  weight.set_data(torch::empty({0}, weight.options()));
  dense_released_ = true;
}

bool LoraLinearImpl::packed_valid() const {
  if (dense_released_) return static_cast<bool>(packed_);
  return packed_ && weight.data_ptr() == packed_weight_data_ && weight._version() == packed_weight_version_ &&
         (!bias.defined() || bias._version() == packed_bias_version_) && !merged_ && weight.scalar_type() == at::kFloat;
}

torch::Tensor LoraLinearImpl::base_forward(const torch::Tensor& x) {
  if (packed_valid() && x.scalar_type() == at::kFloat && x.device().is_cpu() && !weight.requires_grad()) {
    if (at::GradMode::is_enabled() && x.requires_grad()) return packed_product_with_grad(x, packed_);
    return packed_->forward(x);
  }
  if (dense_released_)
    throw std::logic_error("this layer's dense weight was released and its packed copy cannot compute this product");
  return nn::linear(x, weight, bias);
}

torch::Tensor LoraLinearImpl::adapter_delta(const torch::Tensor& x) {
  if (!has_adapter() || !enabled_ || merged_) return {};
  auto h = options_.dropout() > 0 ? torch::dropout(x, options_.dropout(), is_training()) : x;
  // B (A h) as two products of the rows, through nn::matmul: at rank 8 and a few hundred rows
  // oneDNN's matmul is 3-4x faster than libtorch's BLAS path, forward and backward.
  auto sizes = h.sizes().vec();
  sizes.back() = out_features_;
  const auto rows = h.reshape({-1, in_features_});
  const auto delta = nn::matmul(nn::matmul(rows, lora_A->weight.t()), lora_B->weight.t());
  return delta.view(sizes) * options_.scaling();
}

torch::Tensor LoraLinearImpl::forward(const torch::Tensor& x) {
  auto y = base_forward(x);
  const auto delta = adapter_delta(x);
  return delta.defined() ? y + delta : y;
}

void LoraLinearImpl::add_adapter(const LoraOptions& options, const at::Generator& generator) {
  if (has_adapter()) throw std::logic_error("LoraLinear already has an adapter");
  options.scaling();  // validates r
  options_ = options;
  lora_A = register_module("lora_A", torch::nn::Linear(torch::nn::LinearOptions(in_features_, options.r()).bias(false)));
  lora_B = register_module("lora_B", torch::nn::Linear(torch::nn::LinearOptions(options.r(), out_features_).bias(false)));
  {
    torch::NoGradGuard no_grad;
    // Kaiming-uniform with a = sqrt(5), as torch::nn::init::kaiming_uniform_ draws it: bound 1 / sqrt(fan_in).
    const double bound = 1.0 / std::sqrt(static_cast<double>(in_features_));
    lora_A->weight.uniform_(-bound, bound, generator.defined() ? c10::optional<at::Generator>(generator) : c10::nullopt);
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
  if (dense_released_) throw std::logic_error("cannot merge into a released weight");
  unpack();
  if (!has_adapter() || merged_) return;
  if (!enabled_) throw std::logic_error("cannot merge a switched-off LoRA adapter");
  torch::NoGradGuard no_grad;
  unmerged_weight_ = weight.detach().clone();  // unmerge() restores it bit for bit
  weight.add_(delta_weight());
  merged_ = true;
}

void LoraLinearImpl::unmerge() {
  if (!has_adapter() || !merged_) return;
  unpack();
  torch::NoGradGuard no_grad;
  weight.copy_(unmerged_weight_);
  unmerged_weight_ = torch::Tensor();
  merged_ = false;
}

}  // namespace grpo::nn
