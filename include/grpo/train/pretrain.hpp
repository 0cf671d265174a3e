#pragma once
/// \file
/// Pretraining the encoder on plain English text before SFT: the job behind `grpo pretrain`.
///
/// Objective "rtd" (the default) is DeBERTa-v3's replaced-token detection: a generator (the
/// encoder's width, half its layers) learns masked LM; the masked tokens are replaced by its
/// samples; the discriminator (the encoder that is kept) predicts, for every real token, whether it
/// was replaced. Loss = MLM(generator) + rtd_weight * BCE(discriminator). The two share their word
/// embeddings the gradient-disentangled way (GDES): the discriminator reads
/// E_D = stop_gradient(E_G) + E_delta, so the MLM loss alone trains the shared table E_G and the RTD
/// loss only the residual E_delta (initialised at zero); the saved encoder gets E_G + E_delta.
/// Objective "mlm" (the documented fallback) trains the encoder itself with masked LM.
///
/// Masking: `mask_probability` of the tokens other than [CLS]/[SEP]/[PAD], at least one per text,
/// all replaced by [MASK] in the generator's input. The tokenizer is a SentencePiece model trained
/// on the same texts (corpus lines plus the synthetic turns).
///
/// Output, a Hugging Face style snapshot that `grpo sft --base-model DIR` (and transformers'
/// DebertaV2Model) loads:
///
///     DIR/config.json            the encoder configuration (the preset's, vocabulary of the tokenizer)
///     DIR/model.safetensors      the encoder, deberta.* keys
///     DIR/spm.model              the tokenizer
///     DIR/generator.safetensors  the generator with its MLM head (DebertaV2ForMaskedLM key names), rtd only
///     DIR/pretrain.json          options, corpus (lines, SHA-256), tokenizer size, the loss curve; written last
///
/// Example:
///
///     grpo::train::PretrainOptions o;
///     o.corpus = {"wordnet.txt"};               // scripts/pretrain-corpus
///     o.synthetic_dir = "models/default/data";  // its sft and grpo turns join the corpus
///     o.out_dir = "models/pretrained";
///     o.steps = 4000;
///     auto result = grpo::train::run_pretrain(o);  // result.curve.back().held_out_rtd_accuracy

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace grpo::train {

struct PretrainOptions {
  std::vector<std::string> corpus;   ///< text files, one text per line (blank lines skipped)
  std::string synthetic_dir;         ///< optional data directory: its sft and grpo turns join the corpus (never test)
  std::string out_dir;               ///< the snapshot directory to write
  std::string preset = "tiny";       ///< encoder shape (grpo/train/presets.hpp); the vocabulary is the tokenizer's
  std::string objective = "rtd";     ///< "rtd" (replaced-token detection with GDES) or "mlm"
  int tokenizer_vocab = 8000;        ///< SentencePiece target vocabulary (soft limit)
  std::string tokenizer;             ///< an existing spm.model to use instead of training one (tokenizer_vocab is then unused)
  std::int64_t steps = 4000;         ///< optimizer steps
  std::int64_t batch_size = 64;      ///< texts per step
  std::int64_t max_length = 64;      ///< tokens per text, [CLS] and [SEP] included (longer texts are cut)
  double learning_rate = 1e-3;       ///< AdamW peak learning rate
  double weight_decay = 0.01;
  double warmup_fraction = 0.06;     ///< linear warm-up, then linear decay to 0
  double max_grad_norm = 1.0;        ///< 0 disables clipping
  double mask_probability = 0.15;
  std::int64_t generator_layers = 0; ///< 0: half the encoder's layers (at least 1)
  double rtd_weight = 50.0;          ///< lambda of DeBERTa-v3 (and ELECTRA)
  std::uint64_t seed = 1;            ///< initialisation, batch order, masking, sampling, dropout
  std::int64_t eval_every = 500;     ///< held-out evaluation every N steps (and at the end); 0: only at the end
  std::int64_t held_out_every = 100; ///< every N-th corpus line is held out for evaluation (never trained on)
  std::optional<double> max_seconds; ///< stop after this wall time (the steps done are recorded)
  /// Stop after this many steps of the `steps`-step schedule (the learning rate as in the full run):
  /// a prefix of a run, to check a rebuild against a recorded curve.
  std::optional<std::int64_t> stop_after;
  bool float16 = false;              ///< save the encoder's weights in float16 (half the file; SFT loads them as float32)
};

/// One point of the loss curve.
struct PretrainPoint {
  std::int64_t step = 0;
  double seconds = 0;
  double train_mlm_loss = 0;  ///< mean over the steps since the previous point
  double train_rtd_loss = 0;  ///< rtd only
  std::optional<double> held_out_mlm_loss, held_out_mlm_accuracy;  ///< at evaluation steps
  std::optional<double> held_out_rtd_loss, held_out_rtd_accuracy;  ///< rtd only, at evaluation steps
  /// Share of the held-out tokens the generator's samples replaced (the rest are sampled back as the original).
  std::optional<double> held_out_replaced;
};

struct PretrainProgress {
  std::int64_t step = 0, steps = 0;
  double mlm_loss = 0, rtd_loss = 0;  ///< running means since the last curve point
  double eta_seconds = 0;
};

struct PretrainResult {
  std::vector<PretrainPoint> curve;
  std::int64_t steps_done = 0;
  std::size_t train_texts = 0, held_out_texts = 0, synthetic_texts = 0;
  std::int64_t vocab_size = 0, parameters = 0;  ///< the saved encoder's
  double seconds = 0;
  std::string out_dir;
};

/// Runs the job and writes the snapshot. Throws std::invalid_argument for options that cannot work
/// and std::runtime_error naming the file for unreadable input. A failed run leaves no pretrain.json.
PretrainResult run_pretrain(const PretrainOptions& options,
                            const std::function<void(const PretrainProgress&)>& on_progress = {});

// ---------------------------------------------------------------------------------------------
// The pieces (pure functions, tested on their own)

/// Which positions of ids [B, L] to mask: a Bernoulli(probability) draw over the positions whose
/// attention_mask is 1 and whose id is none of `special_ids`; a row where the draw picked none gets
/// its maskable position with the largest draw. Returns [B, L] bool.
at::Tensor choose_masked_positions(const at::Tensor& ids, const at::Tensor& attention_mask,
                                   const std::vector<std::int64_t>& special_ids, double probability,
                                   at::Generator& generator);

/// Replaced-token detection loss: binary cross-entropy of logits [B, L] against replaced [B, L]
/// (bool), averaged over the positions where attention_mask [B, L] is 1.
at::Tensor replaced_token_loss(const at::Tensor& logits, const at::Tensor& replaced, const at::Tensor& attention_mask);

}  // namespace grpo::train
