#pragma once
/// \file
/// Built-in encoder presets for training from scratch (no pretrained weights can be downloaded).
///
/// | preset | layers | hidden | heads | intermediate | tokenizer vocabulary | buckets | lr | epochs | trains on |
/// |---|---|---|---|---|---|---|---|---|---|
/// | tiny  | 4  | 64  | 4  | 256  | 1,000   | 32  | 2e-3 | 3 | sft + grpo splits |
/// | small | 6  | 256 | 4  | 1024 | 4,000   | 64  | 5e-4 | 4 | sft + grpo splits |
/// | base  | 12 | 768 | 12 | 3072 | 8,000   | 256 | 1e-4 | 3 | sft + grpo splits |
///
/// A from-scratch encoder does not learn with the paper's fine-tuning defaults (lr 2e-5, 5 epochs
/// on 1,000 examples), so each preset carries its own learning rate, epochs and training splits
/// (docs/training.md has the measurements). The paper's defaults apply when fine-tuning a
/// pretrained snapshot (`grpo sft --base-model DIR`): see `pretrained_sft_options()`.
/// The tiny preset has four layers so that "LoRA on the top two layers" leaves two frozen below.

#include "grpo/model/config.hpp"
#include "grpo/train/sft.hpp"

#include <string>
#include <vector>

namespace grpo::train {

struct Preset {
  std::string name;
  model::DebertaConfig encoder;            ///< vocab_size is replaced by the trained tokenizer's
  std::int64_t tokenizer_vocab = 1000;     ///< SentencePiece vocabulary to train
  SftOptions sft;                          ///< training defaults (from scratch)
  /// Fine-tuning defaults for an encoder of this shape that `grpo pretrain` pretrained: a lower
  /// learning rate, so that SFT on the synthetic set keeps what pretraining learnt, and (tiny, as
  /// measured) the weights' average kept at the end (docs/training.md).
  SftOptions finetune;
  std::vector<std::string> train_splits;   ///< "sft", "grpo"
  std::int64_t max_length = 64;            ///< tokenizer truncation
};

/// The preset called `name` ("tiny", "small", "base"); std::invalid_argument otherwise.
Preset preset(const std::string& name);
/// The names of the presets.
std::vector<std::string> preset_names();
/// The paper's SFT defaults (AdamW lr 2e-5, batch 16, 5 epochs, the SFT split) for pretrained encoders.
SftOptions pretrained_sft_options();

}  // namespace grpo::train
