#pragma once
/// \file
/// The torch-free facade over the DeBERTa-v3 encoder: load a model directory, tokenize, encode.
///
/// This header does not include libtorch, so a robot project that only runs the model pays none
/// of libtorch's compile time; it still links grpo::grpo.
///
/// Example:
///
///     grpo::Encoder encoder = grpo::Encoder::load("models/deberta-v3-tiny");
///     auto batch = encoder.tokenize({grpo::text::format_turn("Do you like cats?", "Cats! Soft!")});
///     grpo::EncoderOutput out = encoder.encode(batch);   // out.mean_pooled.shape == {1, H}

#include "grpo/model/config.hpp"
#include "grpo/text/token_batch.hpp"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace grpo {

/// How to load and run an encoder.
struct EncoderOptions {
  std::string device = "cpu";   ///< "cpu", "cuda" or "cuda:N" (fails clearly without a GPU).
  int num_threads = 0;          ///< libtorch intra-op threads; 0 = OMP_NUM_THREADS, else one per core.
  std::int64_t max_length = 512;///< Tokenizer truncation length (tokens, including [CLS]/[SEP]).
};

/// A dense float32 array, row-major.
struct FloatTensor {
  std::vector<std::int64_t> shape;
  std::vector<float> values;
};

/// Outputs of Encoder::encode, the layout of Hugging Face's `output_hidden_states=True`.
struct EncoderOutput {
  std::vector<FloatTensor> hidden_states;  ///< N + 1 arrays [B, L, H]: embeddings, then each layer.
  FloatTensor last_hidden_state;           ///< [B, L, H]
  FloatTensor mean_pooled;                 ///< [B, H] mean over real tokens.
};

/// What was loaded.
struct EncoderInfo {
  std::string model_dir;
  model::DebertaConfig config;
  std::int64_t parameter_count = 0;
  double load_seconds = 0;                 ///< Wall time of Encoder::load.
  std::string device;
  int num_threads = 0;
  std::string weights_dtype;               ///< dtype stored in model.safetensors ("F32", "F16", ...).
  std::vector<std::string> ignored_keys;   ///< Known-unused checkpoint keys.
  std::vector<std::string> unexpected_keys;///< Checkpoint keys that belong to no encoder parameter.
  bool has_tokenizer = false;              ///< spm.model present.
};

/// A loaded DeBERTa-v3 encoder (in eval mode).
class Encoder {
 public:
  /// Loads `model_dir` (config.json, model.safetensors, optional spm.model). Throws
  /// std::runtime_error naming the file and the problem.
  static Encoder load(const std::string& model_dir, const EncoderOptions& options = {});

  Encoder(Encoder&&) noexcept;
  Encoder& operator=(Encoder&&) noexcept;
  ~Encoder();

  const EncoderInfo& info() const;

  /// Tokenizes texts as `[CLS] text [SEP]`, right-padded; needs spm.model. An empty text is an
  /// error.
  text::TokenBatch tokenize(const std::vector<std::string>& texts) const;

  /// Runs the encoder on a token batch. Throws std::invalid_argument for ids outside the
  /// vocabulary or a malformed batch.
  EncoderOutput encode(const text::TokenBatch& batch) const;

  /// Mean-pooled sentence embeddings [texts][H] (tokenize + encode).
  std::vector<std::vector<float>> embed(const std::vector<std::string>& texts) const;

 private:
  struct Impl;
  explicit Encoder(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace grpo
