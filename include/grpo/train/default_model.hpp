#pragma once
/// \file
/// The built-in default model: synthetic data set, tiny tokenizer and encoder, SFT (torch-free header).
///
///     OUT/data/      sft.jsonl, grpo.jsonl, test.jsonl, manifest.json   (grpo synth)
///     OUT/policy/    the policy directory and metrics.json                (grpo sft --preset tiny)
///     OUT/build.json what was built from which options; a second call with the same options
///                    finds it and returns at once
///
/// Example:
///
///     auto built = grpo::train::build_default_model({"models/default"});
///     // built.policy_dir == "models/default/policy", built.cached on the second call

#include "grpo/data/synth.hpp"
#include "grpo/train/sft_run.hpp"

#include <string>

namespace grpo::train {

struct DefaultModelOptions {
  std::string out_dir = "models/default";
  data::SynthOptions synth;          ///< 10,000 interactions, seed 1, no label noise
  std::string preset = "tiny";
  std::optional<SftOptions> sft;     ///< default: the preset's
  bool force = false;                ///< rebuild even when OUT/build.json matches
};

struct DefaultModel {
  std::string data_dir, policy_dir;
  bool cached = false;               ///< found complete from an earlier call with the same options
  double test_accuracy = 0, test_macro_f1 = 0;
  double naive_bayes_accuracy = 0, naive_bayes_macro_f1 = 0;  ///< the bag-of-words baseline, same split
  double seconds = 0;
};

/// Builds (or finds) the default model. Progress of the SFT stage goes to `on_progress`.
DefaultModel build_default_model(const DefaultModelOptions& options,
                                 const std::function<void(const SftProgress&)>& on_progress = {});

}  // namespace grpo::train
