#pragma once
/// \file
/// A linear layer that can carry a LoRA adapter (torch-level API).
///
/// `LoraLinear` is a drop-in linear layer (`weight` [out, in], `bias` [out], y = x Wᵀ + b) whose
/// parameter names equal `torch::nn::Linear`'s, so checkpoints load by name. `add_adapter()` adds
/// the low-rank branch exactly as PEFT does:
///
///     y = x Wᵀ + b + lora_B(lora_A(dropout(x))) · scaling,  scaling = alpha / r  (alpha / sqrt(r) with rsLoRA)
///
/// with `lora_A.weight` [r, in] Kaiming-uniform (a = sqrt(5)) and `lora_B.weight` [out, r] zero, so a
/// fresh adapter leaves the output unchanged. Adding an adapter freezes `weight` and `bias`; only
/// the adapter trains. Switching the adapter off skips the branch and gives exactly the base layer
/// (the reference policy of GRPO, with no second copy of the model).
///
/// Example:
///
///     grpo::nn::LoraLinear proj(768, 768);
///     proj->add_adapter(grpo::nn::LoraOptions(8).alpha(16).dropout(0.05));
///     auto y = proj(x);                 // base + adapter
///     proj->set_adapter_enabled(false); // base only, bit for bit
///     proj->merge();                    // fold B·A·scaling into weight (faster inference); unmerge() undoes it

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>

#include "grpo/runtime.hpp"

namespace grpo::nn {

namespace detail {
class PackedLinear;
}

/// y = x Wᵀ + b (x [..., in], weight [out, in], bias [out] or undefined) on the kernels
/// grpo::matmul_kernels() selects: with oneDNN, a CPU float32/bfloat16 call whose weight and bias do
/// not train runs through oneDNN, forward and (for the input's gradient) backward; anything else is
/// at::linear. Every LoraLinear computes its base product with it.
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

/// While one lives on a thread, the LoraLinear layers (and the encoder's embedding tables)
/// constructed there leave their weights uninitialised (torch::empty, whose pages the system maps only when written): for models whose
/// weights are loaded or shared right after, so that building one costs neither the random
/// initialisation's time nor, for shared weights, memory.
class SkipInitGuard {
 public:
  SkipInitGuard();
  ~SkipInitGuard();
  /// Whether one lives on this thread (the encoder's embedding tables skip their initialisation too).
  static bool active();
  SkipInitGuard(const SkipInitGuard&) = delete;
  SkipInitGuard& operator=(const SkipInitGuard&) = delete;

 private:
  bool previous_;
};

/// a [..., M, K] · b [..., K, N] (torch::matmul for tensors of equal rank >= 2) on the selected kernels:
/// with oneDNN and float32 CPU tensors, oneDNN's matmul on the tensors' own strides (permuted or
/// transposed views are not copied), and when a gradient is needed both gradients through oneDNN
/// too (summed over broadcast batch dimensions); anything else (expanded views among them) is
/// torch::matmul. The attention products of the encoder use it.
torch::Tensor matmul(const torch::Tensor& a, const torch::Tensor& b);

/// Settings of one LoRA adapter. `LoraOptions(8).alpha(16).dropout(0.05).use_rslora(true)`.
struct LoraOptions {
  explicit LoraOptions(std::int64_t r = 8) : r_(r) {}

  /// alpha / r, or alpha / sqrt(r) with rsLoRA. Throws std::invalid_argument unless r > 0.
  double scaling() const;

  /// Rank of the update (PEFT default 8).
  TORCH_ARG(std::int64_t, r);
  /// Scale numerator (PEFT default 8).
  TORCH_ARG(double, alpha) = 8.0;
  /// Dropout on the LoRA branch's input only (PEFT default 0).
  TORCH_ARG(double, dropout) = 0.0;
  /// rsLoRA: scaling alpha / sqrt(r) instead of alpha / r.
  TORCH_ARG(bool, use_rslora) = false;
};

class LoraLinearImpl : public torch::nn::Module {
 public:
  /// A plain linear layer [out, in] (+ bias), initialised as torch::nn::Linear is.
  LoraLinearImpl(std::int64_t in_features, std::int64_t out_features, bool bias = true);

  /// x [..., in] -> [..., out]
  torch::Tensor forward(const torch::Tensor& x);

  /// Adds the LoRA branch (registers lora_A and lora_B) and freezes weight and bias. `lora_A` is
  /// drawn from `generator` (libtorch's global one when it is undefined). Throws std::logic_error
  /// when one is already there.
  void add_adapter(const LoraOptions& options, const at::Generator& generator = {});
  /// Removes the branch (unmerging first) and makes weight and bias trainable again.
  void remove_adapter();
  bool has_adapter() const { return static_cast<bool>(lora_A); }
  const LoraOptions& adapter_options() const;

  /// Turns the branch on or off without removing it. Throws std::logic_error when turning a
  /// merged adapter off (unmerge first).
  void set_adapter_enabled(bool enabled);
  bool adapter_enabled() const { return has_adapter() && enabled_; }

  /// B·A·scaling [out, in], the update the adapter adds to weight.
  torch::Tensor delta_weight() const;
  /// Adds delta_weight() into weight (the branch is then skipped); unmerge() restores the
  /// weight exactly (merge() keeps a copy of it). Train with the adapter unmerged.
  void merge();
  void unmerge();
  bool merged() const { return merged_; }

  /// Reorders the frozen weight once into oneDNN's blocked layout, so that forward (and the input's
  /// gradient) skip the reorder oneDNN does on every call otherwise: the fast path for decisions.
  /// Only with oneDNN kernels, a float32 CPU weight that does not train, and no merged adapter;
  /// returns whether it packed. The packed copy costs the weight's size again (half of it in
  /// bfloat16, see grpo::Precision). While weight and bias are unchanged forward uses it; after any
  /// change (copy_, merge) it falls back to nn::linear (float32) until pack() is called again.
  bool pack(Precision precision = Precision::kFloat32);
  void unpack();
  bool packed() const { return static_cast<bool>(packed_); }
  /// The precision of the packed copy (kFloat32 when there is none).
  Precision packed_precision() const;
  /// Bytes of the packed copy (0 when there is none).
  std::size_t packed_bytes() const;
  /// x Wᵀ + b alone (no adapter branch), through the packed weight when it is valid.
  torch::Tensor base_forward(const torch::Tensor& x);
  /// The adapter branch alone, B (A x) scaling [..., out] (with dropout when training), or an
  /// undefined tensor when no branch adds anything (no adapter, switched off or merged):
  /// forward(x) is base_forward(x) + adapter_delta(x).
  torch::Tensor adapter_delta(const torch::Tensor& x);
  /// Lets go of the dense weight (it becomes an empty tensor) to save its memory when the packed copy
  /// is all that will be used: forward then runs only through the pack (and throws std::logic_error
  /// without one, or for a product the pack cannot do). Saving or merging such a layer is not possible.
  void release_dense_weight();
  bool dense_weight_released() const { return dense_released_; }
  /// Uses `other`'s packed weight (the same frozen weight, shared storage) instead of packing again.
  void share_pack(const LoraLinearImpl& other);
  /// Whether base_forward computes the same product as `other`'s: the same packed copy, or the same
  /// weight and bias storage; neither merged. Their adapters may differ.
  bool shares_base_with(const LoraLinearImpl& other) const;

  std::int64_t in_features() const { return in_features_; }
  std::int64_t out_features() const { return out_features_; }

  torch::Tensor weight;                       ///< [out, in]
  torch::Tensor bias;                         ///< [out] (undefined without bias)
  torch::nn::Linear lora_A{nullptr};          ///< weight [r, in], only with an adapter
  torch::nn::Linear lora_B{nullptr};          ///< weight [out, r], only with an adapter

 private:
  std::int64_t in_features_, out_features_;
  LoraOptions options_;
  bool enabled_ = true;
  bool merged_ = false;
  torch::Tensor unmerged_weight_;  // weight before merge()
  std::shared_ptr<detail::PackedLinear> packed_;
  std::uint32_t packed_weight_version_ = 0, packed_bias_version_ = 0;
  const void* packed_weight_data_ = nullptr;
  bool dense_released_ = false;
  bool packed_valid() const;
};
TORCH_MODULE(LoraLinear);

}  // namespace grpo::nn
