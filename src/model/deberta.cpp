#include "grpo/model/deberta.hpp"

#include "detail/shape_string.hpp"

#include <ATen/ATen.h>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace grpo::model {

namespace F = torch::nn::functional;

// ---------------------------------------------------------------------------------------------
// Relative positions

std::int64_t log_bucket_position(std::int64_t relative, std::int64_t bucket_size, std::int64_t max_position) {
  const std::int64_t mid = bucket_size / 2;
  const std::int64_t abs_pos = (relative < mid && relative > -mid) ? mid - 1 : std::llabs(relative);
  if (abs_pos <= mid) return relative;
  // Hugging Face evaluates this in float32; for every configuration we test (including
  // deberta-v3-base over |r| <= 4096) double gives the same integers (docs/architecture.md).
  const double log_pos =
      std::ceil(std::log(static_cast<double>(abs_pos) / static_cast<double>(mid)) /
                std::log(static_cast<double>(max_position - 1) / static_cast<double>(mid)) * static_cast<double>(mid - 1)) +
      static_cast<double>(mid);
  const auto bucket = static_cast<std::int64_t>(log_pos);
  return relative < 0 ? -bucket : bucket;
}

torch::Tensor build_relative_position(std::int64_t query_len, std::int64_t key_len, std::int64_t bucket_size,
                                      std::int64_t max_position) {
  // Every entry depends only on i - j: fill a table over the distances once, then index it.
  const std::int64_t lo = -(key_len - 1), hi = query_len - 1;
  std::vector<std::int64_t> table(static_cast<std::size_t>(std::max<std::int64_t>(hi - lo + 1, 0)));
  const bool bucketed = bucket_size > 0 && max_position > 0;
  for (std::int64_t r = lo; r <= hi; ++r)
    table[static_cast<std::size_t>(r - lo)] = bucketed ? log_bucket_position(r, bucket_size, max_position) : r;
  auto out = torch::empty({query_len, key_len}, torch::kLong);
  auto* p = out.data_ptr<std::int64_t>();
  for (std::int64_t i = 0; i < query_len; ++i)
    for (std::int64_t j = 0; j < key_len; ++j) p[i * key_len + j] = table[static_cast<std::size_t>(i - j - lo)];
  return out;
}

torch::Tensor mean_pool(const torch::Tensor& hidden, const torch::Tensor& mask) {
  auto m = mask.to(hidden.scalar_type()).unsqueeze(-1);  // [B, L, 1]
  auto summed = (hidden * m).sum(1);                     // [B, H]
  auto counts = m.sum(1).clamp_min(1e-9);                // [B, 1]
  return summed / counts;
}

// ---------------------------------------------------------------------------------------------
// Token packing

TokenPacking pack_tokens(const torch::Tensor& mask) {
  if (mask.dim() != 2) throw std::invalid_argument("pack_tokens: the mask must be [B, L], got " + std::to_string(mask.dim()) + " dimensions");
  TokenPacking p;
  p.batch = mask.size(0);
  p.length = mask.size(1);
  p.index = mask.reshape({-1}).ne(0).nonzero().reshape({-1});  // ascending: row by row
  return p;
}

torch::Tensor TokenPacking::pack(const torch::Tensor& padded) const {
  if (padded.dim() != 3 || padded.size(0) != batch || padded.size(1) != length)
    throw std::invalid_argument("TokenPacking::pack: expected [" + std::to_string(batch) + ", " + std::to_string(length) +
                                ", F], got " + grpo::detail::shape_string(padded.sizes()));
  return padded.reshape({batch * length, padded.size(2)}).index_select(0, index.to(padded.device()));
}

torch::Tensor TokenPacking::unpack(const torch::Tensor& packed) const {
  if (packed.dim() != 2 || packed.size(0) != tokens())
    throw std::invalid_argument("TokenPacking::unpack: expected [" + std::to_string(tokens()) + ", F], got " +
                                grpo::detail::shape_string(packed.sizes()));
  const auto F = packed.size(1);
  return torch::zeros({batch * length, F}, packed.options())
      .index_copy(0, index.to(packed.device()), packed)
      .view({batch, length, F});
}

// ---------------------------------------------------------------------------------------------
// Embeddings

namespace {
// torch::nn::Embedding draws N(0, 1) for every entry; under nn::SkipInitGuard (a model about to be
// loaded) the table is left uninitialised instead: at DeBERTa-v3-base's vocabulary that is 98M
// random numbers and 393 MB of pages not written for nothing.
torch::nn::Embedding make_embedding(std::int64_t count, std::int64_t dim) {
  torch::nn::EmbeddingOptions options(count, dim);
  if (grpo::nn::SkipInitGuard::active()) options._weight(torch::empty({count, dim}));
  return torch::nn::Embedding(options);
}
}  // namespace

DebertaEmbeddingsImpl::DebertaEmbeddingsImpl(const DebertaConfig& config) : config_(config) {
  const auto E = config.embedding_dim(), H = config.hidden_size;
  word_embeddings = register_module(
      "word_embeddings", make_embedding(config.vocab_size, E));
  if (config.position_biased_input)
    position_embeddings = register_module(
        "position_embeddings", make_embedding(config.max_position_embeddings, E));
  if (config.type_vocab_size > 0)
    token_type_embeddings = register_module(
        "token_type_embeddings", make_embedding(config.type_vocab_size, E));
  if (E != H) embed_proj = register_module("embed_proj", grpo::nn::LoraLinear(E, H, /*bias=*/false));
  LayerNorm = register_module(
      "LayerNorm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({H}).eps(config.layer_norm_eps)));
}

torch::Tensor DebertaEmbeddingsImpl::forward(const torch::Tensor& input_ids, const torch::Tensor& mask,
                                             const torch::Tensor& token_type_ids) {
  return forward_word_vectors(word_embeddings(input_ids), mask, token_type_ids);
}

torch::Tensor DebertaEmbeddingsImpl::forward_word_vectors(torch::Tensor x, const torch::Tensor& mask,
                                                          const torch::Tensor& token_type_ids) {
  if (x.dim() != 3 || x.size(0) != mask.size(0) || x.size(1) != mask.size(1))
    throw std::invalid_argument("word vectors must be [B, L, E] for a [B, L] mask");
  if (x.scalar_type() != at::kFloat && x.scalar_type() != at::kDouble) x = x.to(at::kFloat);  // a 16-bit table
  if (position_embeddings) {
    const auto L = x.size(1);
    if (L > config_.max_position_embeddings)
      throw std::invalid_argument("sequence of " + std::to_string(L) + " tokens exceeds max_position_embeddings " +
                                  std::to_string(config_.max_position_embeddings));
    x = x + position_embeddings(torch::arange(L, mask.options().dtype(torch::kLong))).unsqueeze(0);
  }
  if (token_type_embeddings)
    x = x + token_type_embeddings(token_type_ids.defined() ? token_type_ids
                                                           : torch::zeros(mask.sizes(), mask.options().dtype(torch::kLong)));
  if (embed_proj) x = embed_proj(x);
  x = LayerNorm(x);
  return x * mask.unsqueeze(2).to(x.scalar_type());
}

// ---------------------------------------------------------------------------------------------
// Attention

DebertaSelfAttentionImpl::DebertaSelfAttentionImpl(const DebertaConfig& config) : config_(config) {
  const auto H = config.hidden_size, all = config.num_attention_heads * config.head_dim();
  query_proj = register_module("query_proj", grpo::nn::LoraLinear(H, all));
  key_proj = register_module("key_proj", grpo::nn::LoraLinear(H, all));
  value_proj = register_module("value_proj", grpo::nn::LoraLinear(H, all));
  if (config.relative_attention && !config.share_att_key) {
    if (config.c2p) pos_key_proj = register_module("pos_key_proj", grpo::nn::LoraLinear(H, all));
    if (config.p2c) pos_query_proj = register_module("pos_query_proj", grpo::nn::LoraLinear(H, all));
  }
}

torch::Tensor DebertaSelfAttentionImpl::split_heads(const torch::Tensor& x) const {
  const auto nh = config_.num_attention_heads;
  // [N, L, nh*d] -> [N, nh, L, d]
  return x.view({x.size(0), x.size(1), nh, -1}).permute({0, 2, 1, 3});
}

RelativeProjections DebertaSelfAttentionImpl::relative_projections(const torch::Tensor& rel_embeddings) {
  RelativeProjections out;
  auto R1 = rel_embeddings.unsqueeze(0);  // [1, 2S, H]
  if (config_.c2p) out.pos_key = split_heads(config_.share_att_key ? key_proj(R1) : pos_key_proj(R1));
  if (config_.p2c) out.pos_query = split_heads(config_.share_att_key ? query_proj(R1) : pos_query_proj(R1));
  return out;
}

RelativeProjections DebertaSelfAttentionImpl::relative_projections(const RelativeProjections& frozen,
                                                                   const torch::Tensor& rel_embeddings) {
  auto R1 = rel_embeddings.unsqueeze(0);  // [1, 2S, H]
  const auto plus_branch = [&](const torch::Tensor& base, grpo::nn::LoraLinear& proj) {
    const auto delta = proj->adapter_delta(R1);
    return delta.defined() ? base + split_heads(delta) : base;
  };
  RelativeProjections out;
  if (config_.c2p) out.pos_key = plus_branch(frozen.pos_key, config_.share_att_key ? key_proj : pos_key_proj);
  if (config_.p2c) out.pos_query = plus_branch(frozen.pos_query, config_.share_att_key ? query_proj : pos_query_proj);
  return out;
}

torch::Tensor DebertaSelfAttentionImpl::forward(const torch::Tensor& x, const AttentionContext& ctx,
                                                torch::Tensor* probs_out, const RelativeProjections* cached) {
  auto q = query_proj(x);
  auto k = key_proj(x);
  auto v = value_proj(x);
  return attend(q, k, v, ctx, probs_out, cached);
}

torch::Tensor DebertaSelfAttentionImpl::forward_packed(const torch::Tensor& x, const TokenPacking& packing,
                                                       const AttentionContext& ctx, const RelativeProjections* cached) {
  auto q = packing.unpack(query_proj(x));
  auto k = packing.unpack(key_proj(x));
  auto v = packing.unpack(value_proj(x));
  return packing.pack(attend(q, k, v, ctx, nullptr, cached));
}

torch::Tensor DebertaSelfAttentionImpl::attend(const torch::Tensor& query, const torch::Tensor& key,
                                               const torch::Tensor& value, const AttentionContext& ctx,
                                               torch::Tensor* probs_out, const RelativeProjections* cached) {
  const auto B = query.size(0), L = query.size(1), nh = config_.num_attention_heads;
  auto q = split_heads(query);  // [B, nh, L, d]
  auto k = split_heads(key);
  auto v = split_heads(value);

  // Same order of operations as transformers 4.27.1: Q (K^T / scale), then + c2p / scale + p2c / scale.
  const float scale = std::sqrt(static_cast<float>(q.size(-1)) * static_cast<float>(config_.scale_factor()));
  auto scores = grpo::nn::matmul(q, k.transpose(-1, -2) / scale);  // [B, nh, L, L]

  if (config_.relative_attention && (config_.c2p || config_.p2c)) {
    // Only the rows [rel_begin, rel_begin + rel_count) this length can reach: R' [n, H], n <= 2S.
    const auto rel = cached != nullptr ? *cached
                                       : relative_projections(ctx.rel_embeddings.narrow(0, ctx.rel_begin, ctx.rel_count));
    const auto rows = [&](const torch::Tensor& p) {
      return p.size(2) == ctx.rel_count ? p : p.narrow(2, ctx.rel_begin, ctx.rel_count);  // [1, nh, n, d]
    };
    auto bias = torch::zeros_like(scores);
    if (config_.c2p) {
      const auto pk = rows(rel.pos_key);                                             // [1, nh, n, d]
      auto c2p = grpo::nn::matmul(q, pk.transpose(-1, -2));                            // [B, nh, L, n]
      c2p = torch::gather(c2p, -1, ctx.rel_index.expand({B, nh, L, L}));            // [B, nh, L, L]
      bias = bias + c2p / scale;
    }
    if (config_.p2c) {
      const auto pq = rows(rel.pos_query);                                                 // [1, nh, n, d]
      auto p2c = grpo::nn::matmul(k, pq.transpose(-1, -2));                                 // [B, nh, L(key), n]
      // p2c[b, h, j, i] = K_j . PQ[clamp(-bucket(j - i) + S)], gathered with rel_index^T (bucket is odd), then
      // transposed to [.., i, j].
      p2c = torch::gather(p2c, -1, ctx.rel_index.t().expand({B, nh, L, L})).transpose(-1, -2);
      bias = bias + p2c / scale;
    }
    scores = scores + bias;
  }

  // XSoftmax: masked positions get the lowest float before the softmax and exactly 0 after it, so a
  // fully masked (padded) query row attends to nothing.
  const auto masked = ctx.mask.logical_not();  // [B, 1, L, L]
  scores = scores.masked_fill(masked, std::numeric_limits<float>::lowest());
  auto probs = torch::softmax(scores, -1).masked_fill(masked, 0.0);
  if (probs_out != nullptr) *probs_out = probs;
  auto context = grpo::nn::matmul(probs, v);                   // [B, nh, L, d]
  return context.permute({0, 2, 1, 3}).reshape({B, L, -1});  // [B, L, nh*d]
}

DebertaResidualOutputImpl::DebertaResidualOutputImpl(std::int64_t in_features, std::int64_t hidden, double eps) {
  dense = register_module("dense", grpo::nn::LoraLinear(in_features, hidden));
  LayerNorm = register_module("LayerNorm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({hidden}).eps(eps)));
}

torch::Tensor DebertaResidualOutputImpl::forward(const torch::Tensor& x, const torch::Tensor& residual) {
  return LayerNorm(dense(x) + residual);
}

DebertaAttentionImpl::DebertaAttentionImpl(const DebertaConfig& config) {
  self = register_module("self", DebertaSelfAttention(config));
  output = register_module("output",
                           DebertaResidualOutput(config.num_attention_heads * config.head_dim(), config.hidden_size,
                                                 config.layer_norm_eps));
}

torch::Tensor DebertaAttentionImpl::forward(const torch::Tensor& x, const AttentionContext& ctx, torch::Tensor* probs,
                                            const RelativeProjections* cached) {
  return output(self->forward(x, ctx, probs, cached), x);
}

DebertaIntermediateImpl::DebertaIntermediateImpl(const DebertaConfig& config) : act_(config.hidden_act) {
  dense = register_module("dense", grpo::nn::LoraLinear(config.hidden_size, config.intermediate_size));
}

torch::Tensor DebertaIntermediateImpl::forward(const torch::Tensor& x) { return activate(dense(x)); }

torch::Tensor DebertaIntermediateImpl::activate(const torch::Tensor& h) const {
  if (act_ == "gelu") return torch::gelu(h);
  if (act_ == "gelu_new" || act_ == "gelu_pytorch_tanh") return torch::gelu(h, "tanh");
  if (act_ == "relu") return torch::relu(h);
  return torch::tanh(h);  // validated: "tanh"
}

DebertaLayerImpl::DebertaLayerImpl(const DebertaConfig& config) {
  attention = register_module("attention", DebertaAttention(config));
  intermediate = register_module("intermediate", DebertaIntermediate(config));
  output = register_module("output", DebertaResidualOutput(config.intermediate_size, config.hidden_size,
                                                           config.layer_norm_eps));
}

torch::Tensor DebertaLayerImpl::forward(const torch::Tensor& x, const AttentionContext& ctx, torch::Tensor* probs,
                                        const RelativeProjections* cached) {
  auto a = attention->forward(x, ctx, probs, cached);
  return output(intermediate(a), a);
}

torch::Tensor DebertaLayerImpl::forward_packed(const torch::Tensor& x, const TokenPacking& packing,
                                               const AttentionContext& ctx, const RelativeProjections* cached) {
  auto a = attention->output(attention->self->forward_packed(x, packing, ctx, cached), x);
  return output(intermediate(a), a);
}

// ---------------------------------------------------------------------------------------------
// Encoder and model

DebertaEncoderImpl::DebertaEncoderImpl(const DebertaConfig& config) : config_(config) {
  layer = register_module("layer", torch::nn::ModuleList());
  for (std::int64_t i = 0; i < config.num_hidden_layers; ++i) layer->push_back(DebertaLayer(config));
  if (config.relative_attention) {
    rel_embeddings = register_module(
        "rel_embeddings", make_embedding(2 * config.attention_span(), config.hidden_size));
    if (config.norm_rel_ebd_layer_norm)
      LayerNorm = register_module("LayerNorm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({config.hidden_size})
                                                                        .eps(config.layer_norm_eps)
                                                                        .elementwise_affine(true)));
  }
}

AttentionContext DebertaEncoderImpl::make_context(const torch::Tensor& mask) {
  AttentionContext ctx;
  const auto m = mask.to(torch::kBool);              // [B, L]
  ctx.mask = m.unsqueeze(1).unsqueeze(2).logical_and(m.unsqueeze(1).unsqueeze(3));  // [B, 1, L, L]
  if (config_.relative_attention) {
    const auto L = mask.size(1), S = config_.attention_span();
    auto rel = build_relative_position(L, L, config_.position_buckets, config_.max_relative());
    auto index = (rel + S).clamp(0, 2 * S - 1);
    // bucket() is monotone: the extremes are the distances -(L - 1) and L - 1.
    const bool all = all_relative_rows_ || index.numel() == 0;
    ctx.rel_begin = all ? 0 : index.min().item<std::int64_t>();
    ctx.rel_count = all ? 2 * S : index.max().item<std::int64_t>() - ctx.rel_begin + 1;
    ctx.rel_index = (index - ctx.rel_begin).to(mask.device());
    ctx.rel_embeddings = normalized_rel_embeddings();
  }
  return ctx;
}

torch::Tensor DebertaEncoderImpl::normalized_rel_embeddings() {
  const auto& R = rel_embeddings->weight;
  return LayerNorm ? LayerNorm(R) : R;
}

std::vector<RelativeProjections> DebertaEncoderImpl::relative_projections(std::int64_t from_layer) {
  std::vector<RelativeProjections> out;
  if (!config_.relative_attention || !(config_.c2p || config_.p2c)) return out;
  at::NoGradGuard no_grad;
  const auto R = normalized_rel_embeddings();
  for (std::int64_t i = 0; i < num_layers(); ++i)
    out.push_back(i < from_layer ? RelativeProjections{} : layer_at(i)->attention->self->relative_projections(R));
  return out;
}

std::vector<RelativeProjections> DebertaEncoderImpl::relative_projections(
    std::int64_t from_layer, const std::vector<RelativeProjections>& frozen) {
  std::vector<RelativeProjections> out;
  if (!config_.relative_attention || !(config_.c2p || config_.p2c)) return out;
  at::NoGradGuard no_grad;
  const auto R = normalized_rel_embeddings();
  for (std::int64_t i = 0; i < num_layers(); ++i) {
    const auto& f = static_cast<std::size_t>(i) < frozen.size() ? frozen[static_cast<std::size_t>(i)] : RelativeProjections{};
    if ((config_.c2p && !f.pos_key.defined()) || (config_.p2c && !f.pos_query.defined()))
      throw std::invalid_argument("relative_projections: no frozen projections for layer " + std::to_string(i));
    out.push_back(i < from_layer ? f : layer_at(i)->attention->self->relative_projections(f, R));
  }
  return out;
}

namespace {
void check_layer_range(std::int64_t first, std::int64_t last, std::int64_t layers) {
  if (first < 0 || last > layers || first > last)
    throw std::out_of_range("layers [" + std::to_string(first) + ", " + std::to_string(last) + ") outside [0, " +
                            std::to_string(layers) + ")");
}
}  // namespace

DebertaLayer DebertaEncoderImpl::layer_at(std::int64_t i) const {
  return layer->ptr<DebertaLayerImpl>(static_cast<std::size_t>(i));
}

torch::Tensor DebertaEncoderImpl::forward_layers(torch::Tensor x, const AttentionContext& ctx, std::int64_t first,
                                                 std::int64_t last, std::vector<torch::Tensor>* all) {
  check_layer_range(first, last, num_layers());
  for (auto i = first; i < last; ++i) {
    x = layer_at(i)->forward(x, ctx, nullptr, cached_projections(ctx, i));
    if (all != nullptr) all->push_back(x);
  }
  return x;
}

torch::Tensor DebertaEncoderImpl::forward_layers_unpadded(const torch::Tensor& x, const AttentionContext& ctx,
                                                          const torch::Tensor& mask, std::int64_t first, std::int64_t last) {
  const auto packing = pack_tokens(mask);
  if (!packing.saves_rows()) return forward_layers(x, ctx, first, last);
  return packing.unpack(forward_layers_packed(packing.pack(x), ctx, packing, first, last));
}

torch::Tensor DebertaEncoderImpl::forward_layers_packed(torch::Tensor x, const AttentionContext& ctx,
                                                        const TokenPacking& packing, std::int64_t first,
                                                        std::int64_t last) {
  check_layer_range(first, last, num_layers());
  for (auto i = first; i < last; ++i) x = layer_at(i)->forward_packed(x, packing, ctx, cached_projections(ctx, i));
  return x;
}

const RelativeProjections* cached_projections(const AttentionContext& ctx, std::int64_t layer) {
  if (layer < 0 || static_cast<std::size_t>(layer) >= ctx.projections.size()) return nullptr;
  const auto& p = ctx.projections[static_cast<std::size_t>(layer)];
  return p.pos_key.defined() || p.pos_query.defined() ? &p : nullptr;
}

void init_deberta_weights(torch::nn::Module& module, double std, at::Generator& generator, std::int64_t pad_id) {
  torch::NoGradGuard no_grad;
  const auto ends_with = [](const std::string& s, const std::string& tail) {
    return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
  };
  for (auto& item : module.named_parameters()) {
    const auto& name = item.key();
    auto& p = item.value();
    if (name.find("LayerNorm") != std::string::npos) {
      p.fill_(ends_with(name, "weight") ? 1.0 : 0.0);
    } else if (ends_with(name, "bias")) {
      p.zero_();
    } else {
      p.normal_(0.0, std, generator);
      if (pad_id >= 0 && ends_with(name, "word_embeddings.weight") && pad_id < p.size(0)) p[pad_id].zero_();
    }
  }
}

DebertaModelImpl::DebertaModelImpl(const DebertaConfig& config) : config_(config) {
  config.validate();
  embeddings = register_module("embeddings", DebertaEmbeddings(config));
  encoder = register_module("encoder", DebertaEncoder(config));
}

DebertaOutput DebertaModelImpl::forward(const torch::Tensor& input_ids, const torch::Tensor& attention_mask,
                                        const torch::Tensor& token_type_ids) {
  if (input_ids.dim() != 2)
    throw std::invalid_argument("input_ids must be [B, L], got " + std::to_string(input_ids.dim()) + " dimensions");
  const auto mask = attention_mask.defined() ? attention_mask : torch::ones_like(input_ids);
  if (mask.sizes() != input_ids.sizes())
    throw std::invalid_argument("attention_mask shape differs from input_ids shape");
  return forward_embedded(embeddings->forward(input_ids, mask, token_type_ids), mask);
}

DebertaOutput DebertaModelImpl::forward_word_vectors(const torch::Tensor& word_vectors,
                                                     const torch::Tensor& attention_mask) {
  return forward_embedded(embeddings->forward_word_vectors(word_vectors, attention_mask), attention_mask);
}

DebertaOutput DebertaModelImpl::forward_embedded(const torch::Tensor& x, const torch::Tensor& mask) {
  DebertaOutput out;
  out.hidden_states.push_back(x);
  auto ctx = encoder->make_context(mask);
  out.last_hidden_state = encoder->forward_layers(x, ctx, 0, encoder->num_layers(), &out.hidden_states);
  return out;
}

}  // namespace grpo::model
