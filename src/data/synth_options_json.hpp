#pragma once
// The synthetic set's options as JSON (private to the library): what manifest.json records under
// "options" and what keys a cached default model (src/train/default_model.cpp). The rates that
// default to 0 are named only when used, so that a set or key made without them is unchanged.

#include "grpo/data/synth.hpp"

#include <nlohmann/json.hpp>

namespace grpo::data::detail {

nlohmann::ordered_json synth_options_json(const SynthOptions& options);

}  // namespace grpo::data::detail
