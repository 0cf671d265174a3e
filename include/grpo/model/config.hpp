#pragma once
/// \file
/// The DeBERTa-v2/v3 encoder configuration, read from a Hugging Face `config.json` (torch-free).
///
/// Keys that are absent take the values Hugging Face transformers 4.27.1 gives them: the
/// `DebertaV2Config` constructor defaults for the keys it declares (vocab_size 128100,
/// hidden_size 1536, relative_attention false, position_biased_input true, ...) and the
/// `getattr(config, key, default)` fallbacks of the modeling code for the others
/// (position_buckets -1, share_att_key false, norm_rel_ebd "none", conv_kernel_size 0, ...).
///
/// Example:
///
///     auto config = grpo::model::load_deberta_config("deberta-v3-base/config.json");
///     // config.hidden_size == 768, config.attention_span() == 256, config.c2p && config.p2c

#include <cstdint>
#include <string>
#include <vector>

namespace grpo::model {

/// The model_type of a grpo policy directory's config.json (grpo::policy::save_policy): a DeBERTa-v2
/// encoder with grpo's head, a type transformers' Auto classes do not know, so that none of them
/// builds a `DebertaV2For*` with a random pooler from it without a word (docs/python.md has the class
/// that loads it). Read as an encoder configuration it is "deberta-v2".
inline constexpr const char* kPolicyModelType = "grpo-emotion-policy";

/// Every field the encoder uses; names follow config.json.
struct DebertaConfig {
  std::string model_type = "deberta-v2";
  std::int64_t vocab_size = 128100;
  std::int64_t hidden_size = 1536;
  std::int64_t num_hidden_layers = 24;
  std::int64_t num_attention_heads = 24;
  std::int64_t intermediate_size = 6144;
  std::string hidden_act = "gelu";            ///< "gelu" (erf), "gelu_new"/"gelu_pytorch_tanh", "relu", "tanh"
  double hidden_dropout_prob = 0.1;
  double attention_probs_dropout_prob = 0.1;
  std::int64_t max_position_embeddings = 512;
  std::int64_t type_vocab_size = 0;
  double initializer_range = 0.02;
  double layer_norm_eps = 1e-7;
  bool relative_attention = false;
  std::int64_t max_relative_positions = -1;   ///< < 1 means max_position_embeddings
  std::int64_t pad_token_id = 0;
  bool position_biased_input = true;
  bool c2p = false;                           ///< "c2p" in pos_att_type
  bool p2c = false;                           ///< "p2c" in pos_att_type
  std::int64_t position_buckets = -1;         ///< <= 0: no log-bucketing
  bool share_att_key = false;
  bool norm_rel_ebd_layer_norm = false;       ///< "layer_norm" in norm_rel_ebd
  std::int64_t embedding_size = -1;           ///< -1 means hidden_size
  std::int64_t attention_head_size = -1;      ///< -1 means hidden_size / num_attention_heads
  std::int64_t conv_kernel_size = 0;          ///< > 0 is refused (no ConvLayer)

  /// embedding_size, or hidden_size when unset.
  std::int64_t embedding_dim() const { return embedding_size > 0 ? embedding_size : hidden_size; }
  /// Per-head width d.
  std::int64_t head_dim() const { return attention_head_size > 0 ? attention_head_size : hidden_size / num_attention_heads; }
  /// Effective maximum relative position: max_relative_positions, or max_position_embeddings.
  std::int64_t max_relative() const { return max_relative_positions < 1 ? max_position_embeddings : max_relative_positions; }
  /// S: half the number of relative-embedding rows used (position_buckets, or max_relative()).
  std::int64_t attention_span() const { return position_buckets > 0 ? position_buckets : max_relative(); }
  /// 1 + c2p + p2c: the attention scores are divided by sqrt(head_dim * scale_factor).
  int scale_factor() const { return 1 + (c2p ? 1 : 0) + (p2c ? 1 : 0); }

  /// Throws std::invalid_argument naming `source` for values the encoder cannot run.
  void validate(const std::string& source = "config") const;
  /// config.json text (the keys above, pos_att_type as a list).
  std::string to_json() const;
};

/// Parses config.json text. `source` names the file in errors. Throws std::runtime_error for
/// malformed JSON or a wrongly typed key, std::invalid_argument for an unsupported option. A
/// policy's model_type (kPolicyModelType) reads as "deberta-v2", the encoder it holds.
DebertaConfig parse_deberta_config(const std::string& json_text, const std::string& source = "config.json");

/// Reads and parses a config.json file.
DebertaConfig load_deberta_config(const std::string& path);

}  // namespace grpo::model
