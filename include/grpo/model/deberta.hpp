#pragma once
/// \file
/// The DeBERTa-v3 encoder as libtorch modules (torch-level API).
///
/// The modules mirror Hugging Face's `DebertaV2Model` (transformers 4.27.1) so that
/// `named_parameters()` equals the checkpoint keys without the `deberta.` prefix
/// (`encoder.layer.0.attention.self.query_proj.weight`, ...): loading a checkpoint is a lookup.
/// Every projection is a grpo::nn::LoraLinear (a linear layer that can carry a LoRA adapter, with
/// the same parameter names). The numerics follow the same order of operations, so outputs match Hugging Face's to float32
/// rounding (see tests/torch/test_deberta_parity.cpp and docs/architecture.md).
///
/// Dimensions: B batch, L tokens, H hidden, E embedding width, I intermediate width, nh heads,
/// d head width, S attention span (rows of relative embeddings used: 2S).
///
/// Example:
///
///     auto config = grpo::model::load_deberta_config("model/config.json");
///     grpo::model::DebertaModel model(config);
///     grpo::model::load_encoder_weights(*model, grpo::io::SafetensorsFile::open("model/model.safetensors"));
///     model->eval();
///     auto out = model->forward(input_ids, attention_mask);             // [B, L] int64 each
///     auto pooled = grpo::model::mean_pool(out.last_hidden_state, attention_mask);  // [B, H]

#include "grpo/model/config.hpp"
#include "grpo/nn/lora.hpp"

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/normalization.h>

#include <string>
#include <vector>

namespace grpo::io {
class SafetensorsFile;
}

namespace grpo::model {

// ---------------------------------------------------------------------------------------------
// Relative positions (pure functions)

/// bucket(r) of DeBERTa's log-bucketed relative positions for one distance r:
/// r when |r| <= bucket_size / 2, else sign(r) * (ceil(log(|r| / mid) / log((max_position - 1) / mid) * (mid - 1)) + mid).
std::int64_t log_bucket_position(std::int64_t relative, std::int64_t bucket_size, std::int64_t max_position);

/// rel[i, j] = bucket(i - j) for 0 <= i < query_len, 0 <= j < key_len: [query_len, key_len] int64.
/// No bucketing when bucket_size <= 0 or max_position <= 0.
torch::Tensor build_relative_position(std::int64_t query_len, std::int64_t key_len, std::int64_t bucket_size,
                                      std::int64_t max_position);

/// Mean over real tokens: sum_t m[t] x[t] / max(sum_t m[t], 1e-9). hidden [B, L, H], mask [B, L] -> [B, H].
torch::Tensor mean_pool(const torch::Tensor& hidden, const torch::Tensor& mask);

/// One layer's projections of the relative embeddings, [1, nh, 2S, d] each: key_proj or pos_key_proj
/// (c2p) and query_proj or pos_query_proj (p2c) applied to AttentionContext::rel_embeddings. They
/// depend only on the weights, so a caller that runs many inputs with fixed weights (online
/// decisions) computes them once (DebertaEncoderImpl::relative_projections) instead of per forward.
struct RelativeProjections {
  torch::Tensor pos_key;    ///< undefined without c2p
  torch::Tensor pos_query;  ///< undefined without p2c
};

/// What every layer of one forward pass shares, computed once per input shape.
struct AttentionContext {
  torch::Tensor mask;            ///< [B, 1, L, L] bool: m[b,i] && m[b,j].
  torch::Tensor rel_index;       ///< [L, L] int64: clamp(bucket(i - j) + S, 0, 2S - 1) (undefined without relative attention).
  torch::Tensor rel_embeddings;  ///< [2S, H]: the (layer-normed) relative embeddings (undefined without relative attention).
  /// The rows of the relative embeddings this input can use: [rel_begin, rel_begin + rel_count) of
  /// the 2S (a sequence of L tokens reaches at most 2L - 1 of them); rel_index counts from rel_begin.
  /// Projecting or scoring only these rows gives the same values as all 2S.
  std::int64_t rel_begin = 0;
  std::int64_t rel_count = 0;
  /// Per layer index, precomputed projections (see RelativeProjections); a layer beyond the end,
  /// or with both tensors undefined, computes its own.
  std::vector<RelativeProjections> projections;
};

/// The real tokens of a padded batch as one stack: a packed forward runs its row-wise products
/// (every projection, the feed-forward layers, the LayerNorms) on [T, F], T the batch's real tokens,
/// instead of [B, L, F], and skips the padding's share of the work; the attention scores unpack to
/// [B, L, F]. Tokens keep their order (row by row), so a row's tokens are one run of the stack.
struct TokenPacking {
  torch::Tensor index;  ///< [T] int64: b * L + i of every real token (mask[b, i] != 0), in order
  std::int64_t batch = 0, length = 0;
  std::int64_t tokens() const { return index.defined() ? index.size(0) : 0; }
  /// Whether packing leaves rows out (some padding), i.e. is worth its two copies.
  bool saves_rows() const { return tokens() < batch * length; }
  /// [B, L, F] -> [T, F]: the real tokens' rows.
  torch::Tensor pack(const torch::Tensor& padded) const;
  /// [T, F] -> [B, L, F], zeros on the padding.
  torch::Tensor unpack(const torch::Tensor& packed) const;
};

/// The packing of a batch with mask [B, L] (0/1, any pattern).
TokenPacking pack_tokens(const torch::Tensor& mask);

// ---------------------------------------------------------------------------------------------
// Modules

/// `embeddings.*`: word (+ position, + token type) embeddings, projection, LayerNorm, mask.
class DebertaEmbeddingsImpl : public torch::nn::Module {
 public:
  explicit DebertaEmbeddingsImpl(const DebertaConfig& config);
  /// input_ids [B, L] int64, mask [B, L] (0/1), token_type_ids [B, L] or undefined -> [B, L, H].
  torch::Tensor forward(const torch::Tensor& input_ids, const torch::Tensor& mask,
                        const torch::Tensor& token_type_ids = {});
  /// The same from word vectors [B, L, E] the caller looked up (forward(ids) == this of
  /// word_embeddings(ids)): a table other than word_embeddings, as pretraining's shared embeddings use.
  torch::Tensor forward_word_vectors(torch::Tensor word_vectors, const torch::Tensor& mask,
                                     const torch::Tensor& token_type_ids = {});

  torch::nn::Embedding word_embeddings{nullptr};        ///< [V, E]
  torch::nn::Embedding position_embeddings{nullptr};    ///< [max_position_embeddings, E], only if position_biased_input
  torch::nn::Embedding token_type_embeddings{nullptr};  ///< [type_vocab_size, E], only if type_vocab_size > 0
  grpo::nn::LoraLinear embed_proj{nullptr};                ///< [H, E] no bias, only if E != H
  torch::nn::LayerNorm LayerNorm{nullptr};              ///< [H]

 private:
  DebertaConfig config_;
};
TORCH_MODULE(DebertaEmbeddings);

/// `attention.self.*`: disentangled self-attention (content, c2p and p2c terms).
class DebertaSelfAttentionImpl : public torch::nn::Module {
 public:
  explicit DebertaSelfAttentionImpl(const DebertaConfig& config);
  /// x [B, L, H] -> context [B, L, nh*d]. When `probs` is given, the attention probabilities
  /// [B, nh, L, L] are stored there. `cached`: this layer's precomputed relative projections.
  torch::Tensor forward(const torch::Tensor& x, const AttentionContext& ctx, torch::Tensor* probs = nullptr,
                        const RelativeProjections* cached = nullptr);
  /// forward() on the packed rows x [T, H] of a batch `packing` describes -> context [T, nh*d].
  torch::Tensor forward_packed(const torch::Tensor& x, const TokenPacking& packing, const AttentionContext& ctx,
                               const RelativeProjections* cached = nullptr);
  /// The attention itself from the projected q, k, v [B, L, nh*d] -> context [B, L, nh*d]: what
  /// forward() does after the three projections (for callers that compute those another way).
  torch::Tensor attend(const torch::Tensor& query, const torch::Tensor& key, const torch::Tensor& value,
                       const AttentionContext& ctx, torch::Tensor* probs = nullptr,
                       const RelativeProjections* cached = nullptr);
  /// This layer's projections of the relative embeddings R [2S, H] (what forward computes when not cached).
  RelativeProjections relative_projections(const torch::Tensor& rel_embeddings);
  /// The same from `frozen`, this layer's projections of R without adapters: only the adapters'
  /// branches are computed and added (rank r instead of the whole weight); the same values.
  RelativeProjections relative_projections(const RelativeProjections& frozen, const torch::Tensor& rel_embeddings);

  grpo::nn::LoraLinear query_proj{nullptr}, key_proj{nullptr}, value_proj{nullptr};  ///< [nh*d, H]
  grpo::nn::LoraLinear pos_key_proj{nullptr};    ///< only if !share_att_key and c2p
  grpo::nn::LoraLinear pos_query_proj{nullptr};  ///< only if !share_att_key and p2c

 private:
  /// [B, L, nh*d] -> [B, nh, L, d]
  torch::Tensor split_heads(const torch::Tensor& x) const;
  DebertaConfig config_;
};
TORCH_MODULE(DebertaSelfAttention);

/// `attention.output.*` and `output.*`: LayerNorm(dense(x) + residual).
class DebertaResidualOutputImpl : public torch::nn::Module {
 public:
  DebertaResidualOutputImpl(std::int64_t in_features, std::int64_t hidden, double eps);
  /// x [B, L, in], residual [B, L, H] -> [B, L, H]
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& residual);

  grpo::nn::LoraLinear dense{nullptr};
  torch::nn::LayerNorm LayerNorm{nullptr};
};
TORCH_MODULE(DebertaResidualOutput);

/// `attention.*`: self-attention followed by its output projection.
class DebertaAttentionImpl : public torch::nn::Module {
 public:
  explicit DebertaAttentionImpl(const DebertaConfig& config);
  torch::Tensor forward(const torch::Tensor& x, const AttentionContext& ctx, torch::Tensor* probs = nullptr,
                        const RelativeProjections* cached = nullptr);

  DebertaSelfAttention self{nullptr};
  DebertaResidualOutput output{nullptr};
};
TORCH_MODULE(DebertaAttention);

/// `intermediate.*`: act(dense(x)).
class DebertaIntermediateImpl : public torch::nn::Module {
 public:
  explicit DebertaIntermediateImpl(const DebertaConfig& config);
  /// [B, L, H] -> [B, L, I]
  torch::Tensor forward(const torch::Tensor& x);
  /// The activation alone: forward(x) == activate(dense(x)).
  torch::Tensor activate(const torch::Tensor& h) const;

  grpo::nn::LoraLinear dense{nullptr};

 private:
  std::string act_;
};
TORCH_MODULE(DebertaIntermediate);

/// `encoder.layer.{i}.*`: one transformer layer.
class DebertaLayerImpl : public torch::nn::Module {
 public:
  explicit DebertaLayerImpl(const DebertaConfig& config);
  /// x [B, L, H] -> [B, L, H]
  torch::Tensor forward(const torch::Tensor& x, const AttentionContext& ctx, torch::Tensor* probs = nullptr,
                        const RelativeProjections* cached = nullptr);
  /// forward() on the packed rows x [T, H] of a batch `packing` describes -> [T, H]: the same
  /// values on the real tokens (to float32 rounding), without the padded rows' products.
  torch::Tensor forward_packed(const torch::Tensor& x, const TokenPacking& packing, const AttentionContext& ctx,
                               const RelativeProjections* cached = nullptr);

  DebertaAttention attention{nullptr};
  DebertaIntermediate intermediate{nullptr};
  DebertaResidualOutput output{nullptr};
};
TORCH_MODULE(DebertaLayer);

/// `encoder.*`: the layers, relative embeddings and their LayerNorm.
class DebertaEncoderImpl : public torch::nn::Module {
 public:
  explicit DebertaEncoderImpl(const DebertaConfig& config);

  /// The mask and relative-position tensors for a batch with mask [B, L].
  AttentionContext make_context(const torch::Tensor& mask);
  /// Whether make_context keeps all 2S relative rows instead of the ones the length can use (same
  /// values, more work: the straightforward way, for benchmarks and the equality tests). Default false.
  void set_use_all_relative_rows(bool all) { all_relative_rows_ = all; }
  /// Every layer's relative projections with the current weights (no gradient; empty without
  /// relative attention); store them in AttentionContext::projections while the weights stay fixed.
  /// `from_layer`: layers below it get undefined entries (for a caller that keeps theirs).
  std::vector<RelativeProjections> relative_projections(std::int64_t from_layer = 0);
  /// The same from `frozen` (every layer's projections without adapters, computed once while
  /// adapters were off, e.g. under policy::AdaptersOff): layers below `from_layer` get their
  /// `frozen` entries as they are, layers from `from_layer` on add only their adapters' branches.
  /// What an online update publishes, without multiplying R by the frozen weights again. Throws
  /// std::invalid_argument when `frozen` misses a layer.
  std::vector<RelativeProjections> relative_projections(std::int64_t from_layer,
                                                        const std::vector<RelativeProjections>& frozen);
  /// Runs layers [first, last) on x [B, L, H]; appends each layer's output to `all` when given.
  torch::Tensor forward_layers(torch::Tensor x, const AttentionContext& ctx, std::int64_t first, std::int64_t last,
                               std::vector<torch::Tensor>* all = nullptr);
  /// forward_layers on x [B, L, H] of a batch with mask [B, L] (ctx from it): with padding, on the
  /// real tokens only (forward_layers_packed), the padded rows of the result 0.
  torch::Tensor forward_layers_unpadded(const torch::Tensor& x, const AttentionContext& ctx, const torch::Tensor& mask,
                                        std::int64_t first, std::int64_t last);
  /// The same on the packed rows x [T, H] of the batch `packing` describes (ctx from its mask) -> [T, H].
  torch::Tensor forward_layers_packed(torch::Tensor x, const AttentionContext& ctx, const TokenPacking& packing,
                                      std::int64_t first, std::int64_t last);
  std::int64_t num_layers() const { return static_cast<std::int64_t>(layer->size()); }
  DebertaLayer layer_at(std::int64_t i) const;

  torch::nn::ModuleList layer{nullptr};
  torch::nn::Embedding rel_embeddings{nullptr};  ///< [2S, H], only if relative_attention
  torch::nn::LayerNorm LayerNorm{nullptr};       ///< only if "layer_norm" in norm_rel_ebd

 private:
  DebertaConfig config_;
  bool all_relative_rows_ = false;
  /// The relative-position embeddings R [2S, H] as the layers see them (after the encoder's
  /// LayerNorm when the config has one).
  torch::Tensor normalized_rel_embeddings();
};
TORCH_MODULE(DebertaEncoder);

/// Layer `layer`'s precomputed relative projections in `ctx`, or nullptr when the layer computes its own.
const RelativeProjections* cached_projections(const AttentionContext& ctx, std::int64_t layer);

/// Outputs of DebertaModel::forward.
struct DebertaOutput {
  std::vector<torch::Tensor> hidden_states;  ///< N + 1 tensors [B, L, H]: embeddings, then each layer.
  torch::Tensor last_hidden_state;           ///< [B, L, H] == hidden_states.back()
};

/// `DebertaV2Model`: embeddings + encoder (no pooler).
class DebertaModelImpl : public torch::nn::Module {
 public:
  explicit DebertaModelImpl(const DebertaConfig& config);
  /// input_ids [B, L] int64, attention_mask [B, L] (0/1, undefined = all ones).
  DebertaOutput forward(const torch::Tensor& input_ids, const torch::Tensor& attention_mask = {},
                        const torch::Tensor& token_type_ids = {});
  /// forward() from word vectors [B, L, E] instead of ids (see DebertaEmbeddingsImpl::forward_word_vectors);
  /// attention_mask [B, L] is required.
  DebertaOutput forward_word_vectors(const torch::Tensor& word_vectors, const torch::Tensor& attention_mask);
  const DebertaConfig& config() const { return config_; }

  DebertaEmbeddings embeddings{nullptr};
  DebertaEncoder encoder{nullptr};

 private:
  DebertaOutput forward_embedded(const torch::Tensor& embedded, const torch::Tensor& mask);
  DebertaConfig config_;
};
TORCH_MODULE(DebertaModel);

/// Hugging Face's DeBERTa initialisation over every parameter of `module`: LayerNorm weights 1 and
/// biases 0, other biases 0, every other weight (linear layers, embedding tables) N(0, std) drawn
/// from `generator` in named_parameters() order; the row `pad_id` of each "word_embeddings" table
/// is zeroed (pass -1 to keep it).
void init_deberta_weights(torch::nn::Module& module, double std, at::Generator& generator, std::int64_t pad_id);

// ---------------------------------------------------------------------------------------------
// Loading

/// What load_encoder_weights found in a checkpoint.
struct LoadReport {
  std::string prefix;                    ///< "deberta." or "" : the prefix the checkpoint's keys carry.
  std::size_t loaded = 0;                ///< Parameters assigned.
  std::vector<std::string> ignored;      ///< Known-unused keys (lm_predictions.*, position_ids, ...).
  std::vector<std::string> unexpected;   ///< Other keys that belong to no encoder parameter.
  std::string source_dtype;              ///< dtype(s) found in the file, e.g. "F16".
};

/// Copies every parameter of `model` from `file` (keys with or without the `deberta.` prefix),
/// converting F16/BF16/F64 to the parameter's dtype. Strict: a missing key or a wrong shape is a
/// std::runtime_error naming the key(s) and the file.
LoadReport load_encoder_weights(DebertaModelImpl& model, const io::SafetensorsFile& file);

}  // namespace grpo::model
