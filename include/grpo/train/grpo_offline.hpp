#pragma once
/// \file
/// Offline GRPO on labelled (synthetic) dialogues with the proxy reward (torch-level).
///
/// The paper's Experiment 1 bootstrap: the SFT policy is both the trainable policy and the frozen
/// reference; LoRA adapters on the top two encoder layers and a trained copy of the head; AdamW
/// lr 5e-5, batch 32, KL coefficient 0.4, G = 10, up to 5,000 steps.
///
/// The reference costs no second model: it is the same policy with adapters switched off. What
/// cannot change is computed once per input and cached: the output of the frozen layers below the
/// adapters (shared by policy and reference) and the reference's log-probabilities. Updates run
/// with dropout off, so cached values are exact and the importance ratios are not noise.
///
/// Example:
///
///     auto loaded = grpo::policy::load_policy("models/default/policy");
///     grpo::train::GrpoOfflineOptions options;   // the paper's values
///     options.steps = 500;
///     auto result = grpo::train::train_grpo_offline(*loaded.policy, loaded.tokenizer, train, test, loaded.labels, options);

#include "grpo/data/dialogue.hpp"
#include "grpo/data/metrics.hpp"
#include "grpo/policy/adapters.hpp"
#include "grpo/rl/loss.hpp"
#include "grpo/rl/rewards.hpp"
#include "grpo/rl/sampler.hpp"
#include "grpo/text/tokenizer.hpp"
#include "grpo/train/distributed.hpp"
#include "grpo/train/grpo_step.hpp"

#include <functional>
#include <vector>

namespace grpo::train {

struct GrpoOfflineOptions {
  std::int64_t steps = 5000;
  int batch_size = 32;                 ///< inputs (turns) per update
  double learning_rate = 5e-5;
  double weight_decay = 0.0;
  double max_grad_norm = 1.0;          ///< <= 0: no clipping
  int update_epochs = 1;               ///< optimizer passes over each batch
  rl::SamplerOptions sampler = [] { rl::SamplerOptions s; s.group_size = 10; return s; }();
  rl::LossOptions loss = [] { rl::LossOptions l; l.kl_coef = 0.4; return l; }();
  rl::AdvantageScaling scaling = rl::AdvantageScaling::kGroup;
  rl::ProxyRewardOptions reward;
  rl::GrpoObjective objective = rl::GrpoObjective::kSampledGroups;
  policy::AdapterOptions adapters;     ///< injected when the policy has none
  int eval_every = 250;                ///< steps between evaluations on the test records (0: only at the end)
  bool cache_frozen = true;            ///< keep the frozen layers' output per input (memory: inputs x L x H floats)
  std::uint64_t seed = 1;
  /// Data-parallel ranks (not owned; null: this process alone). Every rank takes its shard of each
  /// global batch of `batch_size`; the groups are drawn over the global batch on every rank with
  /// the same generator, so the rank count changes neither the samples nor the rewards. Gradients
  /// are summed, rank 0's weights are everyone's at the start, and the evaluations are split over
  /// the ranks (every rank gets the whole report). Every rank must pass the same options and data
  /// (checked: an error on every rank names what differs).
  ProcessGroup* process_group = nullptr;
};

/// One update's report.
struct GrpoStepStats {
  std::int64_t step = 0;
  double loss = 0, surrogate = 0, kl_mean = 0, kl_max = 0, clip_fraction = 0, entropy = 0;
  double zero_std_fraction = 0, grad_norm = 0, reward_mean = 0, seconds = 0;
  /// The step was rolled back (grpo/train/grpo_step.hpp: a loss, gradient or weight not finite, or
  /// a pass that threw): the adapters and the optimizer are as before it; the figures are those of
  /// its passes before the rollback.
  bool discarded = false;
  std::string discard_reason;
};

/// An evaluation on the test records.
struct GrpoEvalStats {
  std::int64_t step = 0;
  double accuracy = 0, macro_f1 = 0, kl_mean = 0;  ///< kl_mean: exact KL to the reference, mean over records
};

struct GrpoProgress {
  std::int64_t step = 0, steps = 0;
  GrpoStepStats last;
  const GrpoEvalStats* eval = nullptr;  ///< the latest evaluation, if any
  double eta_seconds = 0;
};

struct GrpoOfflineResult {
  std::vector<GrpoStepStats> history;
  std::vector<GrpoEvalStats> evals;     ///< evals.front() is step 0 (the SFT policy), evals.back() the end
  data::ClassificationReport final_report;
  double seconds = 0;
};

/// Injects adapters (`options.adapters`) into a policy without adapters and trains them with the
/// proxy reward; the reference is the same policy with adapters off. Throws std::invalid_argument
/// for a policy that already carries adapters. `similar` is the consistency term's relation.
/// Figures of a step's report come from its last optimizer pass.
GrpoOfflineResult train_grpo_offline(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                     const std::vector<data::DialogueRecord>& train,
                                     const std::vector<data::DialogueRecord>& test, const data::LabelSet& labels,
                                     const GrpoOfflineOptions& options,
                                     const rl::SimilarityRewardConfig& similar = rl::SimilarityRewardConfig::paper_default(),
                                     const std::function<void(const GrpoProgress&)>& on_progress = {});

}  // namespace grpo::train
