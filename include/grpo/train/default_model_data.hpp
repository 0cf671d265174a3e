#pragma once
/// \file
/// What the built-in default model is trained on (torch-free): its synthetic set's options, apart
/// from grpo/train/default_model.hpp so that data tools and tests that must not link libtorch (the
/// natural kit's overlap test) read the one definition.

#include "grpo/data/synth.hpp"

namespace grpo::train {

/// The default model's synthetic set: 20,000 interactions, 55% of them from the situation grammar
/// (9,000 of the first grammar; chosen on the natural kit's dev split, docs/training.md), seed 1,
/// no label noise.
inline data::SynthOptions default_model_synth_options() {
  data::SynthOptions o;
  o.count = 20000;
  o.situation_rate = 0.55;
  return o;
}

}  // namespace grpo::train
