#pragma once
/// \file
/// The built-in default model: synthetic data set, a pretrained tiny encoder (or one from scratch),
/// SFT, offline GRPO.
///
///     OUT/data/      sft.jsonl, grpo.jsonl, test.jsonl, manifest.json   (grpo synth)
///     OUT/policy/    the policy directory and metrics.json                (grpo sft --base-model BASE,
///                                                                          or --preset tiny from scratch)
///     OUT/grpo/      LoRA adapters after offline GRPO, PEFT layout, metrics.json (grpo train)
///     OUT/build.json what was built from which options; a second call with the same options
///                    finds it and returns at once
///
/// Example:
///
///     auto built = grpo::train::build_default_model({"models/default"});
///     // built.policy_dir == "models/default/policy", built.cached on the second call

#include "grpo/train/default_model_data.hpp"
#include "grpo/train/sft_run.hpp"

#include <string>

namespace grpo::train {

struct DefaultModelOptions {
  std::string out_dir = "models/default";
  data::SynthOptions synth = default_model_synth_options();
  std::string preset = "tiny";
  /// The pretrained encoder SFT starts from (a `grpo pretrain` snapshot of the preset's shape, with
  /// its tokenizer); empty: an encoder of `preset` from random weights, with a tokenizer trained on
  /// the synthetic set. The CLI's default is the committed datasets/pretrained/tiny-wordnet.
  std::string base_model;
  std::optional<SftOptions> sft;     ///< default: the preset's finetune options (pretrained) or sft options (scratch)
  std::int64_t grpo_steps = 500;     ///< offline GRPO updates after SFT (the paper: up to 5,000); 0 skips the stage
  bool force = false;                ///< rebuild even when OUT/build.json matches
};

struct DefaultModel {
  std::string data_dir, policy_dir;
  std::string adapters_dir;          ///< OUT/grpo, empty when the GRPO stage was skipped
  bool cached = false;               ///< found complete from an earlier call with the same options
  double test_accuracy = 0, test_macro_f1 = 0;            ///< after SFT
  double grpo_accuracy = 0, grpo_macro_f1 = 0, grpo_kl = 0; ///< after offline GRPO (kl: mean exact KL to the SFT policy)
  double naive_bayes_accuracy = 0, naive_bayes_macro_f1 = 0;  ///< the bag-of-words baseline, same split
  double seconds = 0;
};

/// The SFT options build_default_model uses: `options.sft`, else the preset's `finetune` options
/// when a base model is given and its from-scratch `sft` options otherwise.
SftOptions default_model_sft_options(const DefaultModelOptions& options);

/// Builds (or finds) the default model. Progress of the SFT stage goes to `on_progress`.
DefaultModel build_default_model(const DefaultModelOptions& options,
                                 const std::function<void(const SftProgress&)>& on_progress = {});

}  // namespace grpo::train
