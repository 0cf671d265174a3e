#pragma once
// Private: the learner's half of an online update. The buffered turns (new ones first, then the
// replayed ones) become one batch of frozen-layer outputs, their answers the similarity-aware
// rewards, and one train::grpo_step runs on the trainer's adapters against the frozen reference.

#include "grpo/online/emotion_manager.hpp"
#include "grpo/policy/emotion_policy.hpp"
#include "grpo/rl/rewards.hpp"
#include "online/turn.hpp"

#include <torch/optim/adamw.h>

#include <cstdint>
#include <vector>

namespace grpo::online::detail {

/// Updates `trainer`'s adapters (layers from `first` up) on `batch`, whose first `new_turns` turns
/// are new and the rest replayed: the new turns' loss plus the replayed turns' loss, each the mean
/// over its own turns. A turn without its reference log-probabilities (Turn::logp_ref) gets them
/// here, once. Fills `rep`'s figures and part times; a discarded update (rolled back) sets
/// rep.discarded and rep.error. Throws only for a batch it cannot assemble.
void update_on_turns(policy::EmotionPolicyImpl& trainer, torch::optim::AdamW& optimizer, std::int64_t first,
                     const OnlineOptions& options, const rl::SimilarityRewardConfig& similar,
                     const std::vector<Turn*>& batch, std::int64_t new_turns, UpdateReport& rep);

}  // namespace grpo::online::detail
