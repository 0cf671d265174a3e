#pragma once
// Private: opening an online state. The newest checkpoint whose files all load (its adapters into
// the deciding policy, AdamW's moments, learner.json), and the checks that it belongs to this
// policy and to these options; damaged checkpoints are skipped, and moved aside when newer than
// the one loaded.

#include "grpo/online/checkpoint_store.hpp"
#include "grpo/online/emotion_manager.hpp"
#include "grpo/policy/adapters.hpp"
#include "online/learner_state.hpp"

#include <ATen/core/Tensor.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace grpo::online::detail {

/// The options that must not change between the sessions of one state (a different group size or
/// adapter shape would make the saved optimizer and adapters meaningless): learner.json's "options".
nlohmann::json state_options(const OnlineOptions& o, const policy::AdapterOptions& a, std::int64_t num_layers);

/// A checkpoint as restore_state() loaded it.
struct RestoredState {
  LearnerState learner;
  std::map<std::string, at::Tensor> moments;  ///< AdamW's, for detail::apply_optimizer
  policy::AdapterOptions adapters;            ///< the adapters now in the deciding policy
  std::string dir;                            ///< the checkpoint's directory
};

/// The newest loadable checkpoint of `store` (options.state_dir), its adapters injected into
/// `serving`; nullopt while no checkpoint was ever committed. What was skipped, ignored or moved
/// aside goes to `notes`. Throws std::runtime_error (naming the state) for a state made for another
/// policy, a committed state none of whose checkpoints loads, another group size, or init adapters
/// (options.init_adapters) that differ from the state's.
std::optional<RestoredState> restore_state(CheckpointStore& store, const OnlineOptions& options,
                                           policy::EmotionPolicyImpl& serving, const std::string& fingerprint,
                                           std::vector<std::string>& notes);

}  // namespace grpo::online::detail
