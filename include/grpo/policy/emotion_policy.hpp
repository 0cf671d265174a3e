#pragma once
/// \file
/// The emotion policy: DeBERTa-v3 encoder, masked mean pooling, dropout, linear head (torch-level).
///
/// pi(k | turn) = softmax(W · dropout(mean_pool(encoder(turn))) + b)_k over K emotion classes, the
/// classifier of the paper (dropout p = 0.3). Parameter names are Hugging Face's for a
/// `DebertaV2For*` model: `deberta.embeddings...`, `deberta.encoder...`, `classifier.weight`
/// [K, H], `classifier.bias` [K], so the encoder part of a saved policy loads in transformers.
///
/// For GRPO the policy carries adapters (see grpo/policy/adapters.hpp): LoRA branches in chosen
/// encoder projections and `trainable_classifier`, a full trained copy of the head (PEFT's
/// `modules_to_save`). `set_adapters_enabled(false)` skips both and uses the original head: that is
/// exactly the frozen starting policy, the reference of GRPO, with no second model in memory.
///
/// Example:
///
///     grpo::policy::EmotionPolicy policy(encoder_config, /*num_classes=*/6);
///     auto logits = policy(input_ids, attention_mask);        // [B, K]
///     auto logp = policy->log_probs(input_ids, attention_mask);  // [B, K]

#include "grpo/model/deberta.hpp"
#include "grpo/nn/lora.hpp"

#include <torch/nn/modules/dropout.h>

namespace grpo::policy {

class EmotionPolicyImpl : public torch::nn::Module {
 public:
  EmotionPolicyImpl(const model::DebertaConfig& config, std::int64_t num_classes, double head_dropout = 0.3);

  /// input_ids [B, L] int64, attention_mask [B, L] -> logits [B, K].
  torch::Tensor forward(const torch::Tensor& input_ids, const torch::Tensor& attention_mask);
  /// log_softmax of forward(): [B, K].
  torch::Tensor log_probs(const torch::Tensor& input_ids, const torch::Tensor& attention_mask);
  /// Head on pooled features: pooled [B, H] -> logits [B, K] (dropout in training mode). Uses
  /// trainable_classifier when adapters are enabled and it exists, else classifier.
  torch::Tensor head(const torch::Tensor& pooled);
  /// Encoder + pooling: [B, L] -> [B, H].
  torch::Tensor pooled(const torch::Tensor& input_ids, const torch::Tensor& attention_mask);

  /// Output of the layers below `layer` (embeddings, then layers [0, layer)): [B, L, H]. With
  /// adapters only in layers >= `layer`, this is the same for the policy and its reference and
  /// can be computed once per input (GRPO caches it). `projections`: precomputed relative
  /// projections per layer (model::DebertaEncoderImpl::relative_projections), valid while the
  /// weights they came from are unchanged; empty = computed in every layer. A batch with padding
  /// runs the layers on its real tokens only (model::TokenPacking); its padded rows are then 0.
  torch::Tensor hidden_below(const torch::Tensor& input_ids, const torch::Tensor& attention_mask, std::int64_t layer,
                             const std::vector<model::RelativeProjections>& projections = {});
  /// The rest of the policy from hidden_below's output: layers [layer, N), pooling, head -> logits [B, K]
  /// (with padding, also on the real tokens only; forward and backward).
  torch::Tensor logits_from(const torch::Tensor& hidden, const torch::Tensor& attention_mask, std::int64_t layer,
                            const std::vector<model::RelativeProjections>& projections = {});

  /// Turns every LoRA branch and the head copy on or off (off = the frozen starting policy).
  void set_adapters_enabled(bool enabled);
  bool adapters_enabled() const { return adapters_enabled_; }
  /// Whether any adapter or head copy is installed.
  bool has_adapters() const;

  std::int64_t num_classes() const { return num_classes_; }
  double head_dropout() const { return head_dropout_; }
  const model::DebertaConfig& config() const { return deberta->config(); }

  /// Every LoraLinear of the policy with its dotted name ("deberta.encoder.layer.3.attention.self.query_proj", "classifier").
  std::vector<std::pair<std::string, nn::LoraLinear>> lora_layers();

  model::DebertaModel deberta{nullptr};
  nn::LoraLinear classifier{nullptr};            ///< [K, H], the original head
  nn::LoraLinear trainable_classifier{nullptr};  ///< [K, H], the trained copy (only with adapters)
  torch::nn::Dropout dropout{nullptr};

 private:
  std::int64_t num_classes_;
  double head_dropout_;
  bool adapters_enabled_ = true;
};
TORCH_MODULE(EmotionPolicy);

/// One policy's rows of a batch decided across policies (logits_across).
struct PolicyRows {
  EmotionPolicyImpl* policy = nullptr;
  /// Its relative projections per layer (as logits_from takes them); nullptr = none.
  const std::vector<model::RelativeProjections>* projections = nullptr;
  std::int64_t begin = 0;  ///< its first row of the batch
  std::int64_t count = 0;  ///< its rows
};

/// logits_from for several policies on one base (every frozen weight the same storage, adapters and
/// head copies of their own), each over its own rows of hidden [B, L, H] and mask [B, L] (in order,
/// together every row once): layers [layer, N) run once across all of them
/// (model::forward_layer_across) on the real tokens only, then each policy's pooling and head on
/// its rows. Returns each policy's logits [count, K]: those of its own logits_from on its rows (to
/// float32 rounding). No gradient (std::logic_error while gradients are enabled);
/// std::invalid_argument when the rows do not cover the batch or the policies' layers from `layer`
/// up do not share their frozen weights.
std::vector<torch::Tensor> logits_across(const std::vector<PolicyRows>& rows, const torch::Tensor& hidden,
                                         const torch::Tensor& mask, std::int64_t layer);

/// Switches a policy's adapters off for its lifetime and restores the previous state, also when an
/// exception leaves the scope: `{ AdaptersOff reference(*policy); auto ref = policy->log_probs(ids, mask); }`.
class AdaptersOff {
 public:
  explicit AdaptersOff(EmotionPolicyImpl& policy) : policy_(policy), was_enabled_(policy.adapters_enabled()) {
    policy_.set_adapters_enabled(false);
  }
  ~AdaptersOff() { policy_.set_adapters_enabled(was_enabled_); }
  AdaptersOff(const AdaptersOff&) = delete;
  AdaptersOff& operator=(const AdaptersOff&) = delete;

 private:
  EmotionPolicyImpl& policy_;
  bool was_enabled_;
};

/// The encoder layer a lora_layers() name belongs to ("deberta.encoder.layer.3.attention..." -> 3), or -1.
std::int64_t encoder_layer_of(const std::string& lora_layer_name);

/// Packs (nn::LoraLinearImpl::pack) the frozen linear layers of encoder layers >= `first_layer`,
/// for fast decisions and updates with oneDNN kernels, in `precision` (grpo/runtime.hpp); returns
/// the bytes the packed copies take (0 with BLAS kernels). Call it after the weights are loaded; a
/// weight changed later falls back to the unpacked product until packed again.
std::size_t pack_frozen_weights(EmotionPolicyImpl& policy, std::int64_t first_layer = 0,
                                Precision precision = Precision::kFloat32);

/// Hugging Face's initialisation of a fresh model (`_init_weights`): linear weights and
/// embeddings N(0, initializer_range), biases 0, LayerNorm weight 1 and bias 0, the padding row
/// of the word embeddings 0. Used for from-scratch presets.
void init_weights(EmotionPolicyImpl& policy, std::uint64_t seed);

}  // namespace grpo::policy
