#include "grpo/policy/emotion_policy.hpp"

#include "grpo/model/layer_across.hpp"

#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/init.h>

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>

namespace grpo::policy {

EmotionPolicyImpl::EmotionPolicyImpl(const model::DebertaConfig& config, std::int64_t num_classes, double head_dropout)
    : num_classes_(num_classes), head_dropout_(head_dropout) {
  if (num_classes < 2) throw std::invalid_argument("an emotion policy needs at least 2 classes, got " + std::to_string(num_classes));
  if (head_dropout < 0 || head_dropout >= 1)
    throw std::invalid_argument("head dropout must be in [0, 1), got " + std::to_string(head_dropout));
  deberta = register_module("deberta", model::DebertaModel(config));
  classifier = register_module("classifier", nn::LoraLinear(config.hidden_size, num_classes));
  dropout = register_module("dropout", torch::nn::Dropout(head_dropout));
}

torch::Tensor EmotionPolicyImpl::pooled(const torch::Tensor& input_ids, const torch::Tensor& attention_mask) {
  auto out = deberta->forward(input_ids, attention_mask);
  return model::mean_pool(out.last_hidden_state, attention_mask);
}

torch::Tensor EmotionPolicyImpl::head(const torch::Tensor& pooled) {
  auto x = dropout(pooled);
  if (adapters_enabled_ && trainable_classifier) return trainable_classifier(x);
  return classifier(x);
}

torch::Tensor EmotionPolicyImpl::forward(const torch::Tensor& input_ids, const torch::Tensor& attention_mask) {
  return head(pooled(input_ids, attention_mask));
}

torch::Tensor EmotionPolicyImpl::log_probs(const torch::Tensor& input_ids, const torch::Tensor& attention_mask) {
  return torch::log_softmax(forward(input_ids, attention_mask), -1);
}

torch::Tensor EmotionPolicyImpl::hidden_below(const torch::Tensor& input_ids, const torch::Tensor& attention_mask,
                                              std::int64_t layer,
                                              const std::vector<model::RelativeProjections>& projections) {
  auto x = deberta->embeddings->forward(input_ids, attention_mask);
  auto ctx = deberta->encoder->make_context(attention_mask);
  ctx.projections = projections;
  return deberta->encoder->forward_layers_unpadded(x, ctx, attention_mask, 0, layer);
}

torch::Tensor EmotionPolicyImpl::logits_from(const torch::Tensor& hidden, const torch::Tensor& attention_mask,
                                             std::int64_t layer,
                                             const std::vector<model::RelativeProjections>& projections) {
  auto& encoder = *deberta->encoder;
  auto ctx = encoder.make_context(attention_mask);
  ctx.projections = projections;
  const auto x = encoder.forward_layers_unpadded(hidden, ctx, attention_mask, layer, encoder.num_layers());
  return head(model::mean_pool(x, attention_mask));
}

std::vector<torch::Tensor> logits_across(const std::vector<PolicyRows>& rows, const torch::Tensor& hidden,
                                         const torch::Tensor& mask, std::int64_t layer) {
  if (rows.empty()) return {};
  if (hidden.dim() != 3 || mask.dim() != 2 || hidden.size(0) != mask.size(0) || hidden.size(1) != mask.size(1))
    throw std::invalid_argument("logits_across: hidden must be [B, L, H] and mask [B, L] of the same B and L");
  // Each policy's own batch: its rows, cut to its longest turn, with its context and packing.
  struct Own {
    torch::Tensor mask;
    model::AttentionContext ctx;
    model::TokenPacking packing;
  };
  std::vector<Own> own(rows.size());
  std::vector<model::LayerSegment> segments(rows.size());
  std::int64_t next_row = 0, next_token = 0;
  for (std::size_t u = 0; u < rows.size(); ++u) {
    const auto& r = rows[u];
    if (r.policy == nullptr || r.begin != next_row || r.count < 1 || r.begin + r.count > mask.size(0))
      throw std::invalid_argument("logits_across: entry " + std::to_string(u) + " is not a policy with the next rows of the batch");
    if (r.policy->deberta->encoder->num_layers() != rows.front().policy->deberta->encoder->num_layers())
      throw std::invalid_argument("logits_across: entry " + std::to_string(u) + " has another number of layers");
    auto m = mask.narrow(0, r.begin, r.count);
    const auto used = m.ne(0).any(0).nonzero();
    const auto length = used.numel() > 0 ? used.max().item<std::int64_t>() + 1 : 1;
    own[u].mask = m.narrow(1, 0, length);
    own[u].ctx = r.policy->deberta->encoder->make_context(own[u].mask);
    if (r.projections != nullptr) own[u].ctx.projections = *r.projections;
    own[u].packing = model::pack_tokens(own[u].mask);
    segments[u] = {next_token, own[u].packing.tokens(), &own[u].packing, &own[u].ctx};
    next_row += r.count;
    next_token += own[u].packing.tokens();
  }
  if (next_row != hidden.size(0))
    throw std::invalid_argument("logits_across: the entries cover " + std::to_string(next_row) + " of " +
                                std::to_string(hidden.size(0)) + " rows");

  const auto num_layers = rows.front().policy->deberta->encoder->num_layers();
  if (layer < 0 || layer > num_layers)
    throw std::out_of_range("logits_across: layer " + std::to_string(layer) + " outside [0, " + std::to_string(num_layers) + "]");
  auto x = model::pack_tokens(mask).pack(hidden);
  for (auto i = layer; i < num_layers; ++i) {
    std::vector<model::DebertaLayer> copies;
    for (const auto& r : rows) copies.push_back(r.policy->deberta->encoder->layer_at(i));
    x = model::forward_layer_across(copies, i, x, segments);
  }
  std::vector<torch::Tensor> out;
  for (std::size_t u = 0; u < rows.size(); ++u) {
    const auto& s = segments[u];
    const auto mine = own[u].packing.unpack(x.narrow(0, s.begin, s.count));
    out.push_back(rows[u].policy->head(model::mean_pool(mine, own[u].mask)));
  }
  return out;
}

std::vector<std::pair<std::string, nn::LoraLinear>> EmotionPolicyImpl::lora_layers() {
  std::vector<std::pair<std::string, nn::LoraLinear>> out;
  for (const auto& item : named_modules("", /*include_self=*/false)) {
    if (auto lin = std::dynamic_pointer_cast<nn::LoraLinearImpl>(item.value())) out.emplace_back(item.key(), nn::LoraLinear(lin));
  }
  return out;
}

bool EmotionPolicyImpl::has_adapters() const {
  if (trainable_classifier) return true;
  for (const auto& item : named_modules("", false))
    if (auto lin = std::dynamic_pointer_cast<nn::LoraLinearImpl>(item.value()); lin && lin->has_adapter()) return true;
  return false;
}

void EmotionPolicyImpl::set_adapters_enabled(bool enabled) {
  auto layers = lora_layers();
  if (!enabled)  // check everything before changing anything
    for (auto& [name, lin] : layers)
      if (lin->merged()) throw std::logic_error("cannot switch adapters off: " + name + " is merged (unmerge it first)");
  for (auto& [name, lin] : layers)
    if (lin->has_adapter()) lin->set_adapter_enabled(enabled);
  adapters_enabled_ = enabled;
}

std::int64_t encoder_layer_of(const std::string& name) {
  static const std::string prefix = "deberta.encoder.layer.";
  if (name.rfind(prefix, 0) != 0) return -1;
  const auto end = name.find('.', prefix.size());
  const auto digits = name.substr(prefix.size(), end == std::string::npos ? std::string::npos : end - prefix.size());
  if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stoll(digits);
}

std::size_t pack_frozen_weights(EmotionPolicyImpl& policy, std::int64_t first_layer, Precision precision) {
  std::size_t bytes = 0;
  for (auto& [name, lin] : policy.lora_layers()) {
    const auto layer = encoder_layer_of(name);
    if (layer < 0 || layer < first_layer) continue;
    if (lin->pack(precision)) bytes += lin->packed_bytes();
  }
  return bytes;
}

void init_weights(EmotionPolicyImpl& policy, std::uint64_t seed) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  model::init_deberta_weights(policy, policy.config().initializer_range, gen, policy.config().pad_token_id);
}

}  // namespace grpo::policy
