#pragma once
/// \file
/// One GRPO update of a set of trainable tensors (torch-level): the loss the objective chooses, the
/// optimizer passes over one batch with gradient clipping, and a rollback that leaves the tensors
/// and the optimizer exactly as they were when the update cannot be trusted. The one update loop of
/// offline GRPO (grpo/train/grpo_offline.hpp) and of the online learner (grpo/online/emotion_manager.hpp).
///
/// An update is discarded, and nothing of it stays, when a pass's loss or gradient norm is not
/// finite, when a weight is not finite after the passes, or when a pass throws (out of memory in
/// backward, say). Data-parallel ranks keep or drop the same update: the loss is each rank's own, so
/// its verdict goes through GrpoStepHooks::agree; the gradient norm and the weights come from the
/// summed gradients, the same on every rank, so theirs need no agreement.
///
/// Example (one process, the objective's targets made by the caller):
///
///     grpo::train::GrpoStepOptions step;
///     step.passes = 4;
///     auto result = grpo::train::grpo_step(optimizer, params, named, step, [&](int) {
///       auto logp = at::log_softmax(policy.logits_from(hidden, mask, first) / temperature, -1);
///       return grpo::train::grpo_objective_loss(rl::GrpoObjective::kAllClasses, logp, targets, loss_options,
///                                               rl::AdvantageScaling::kNone);
///     });
///     if (result.discarded) std::cerr << result.reason << "\n";

#include "grpo/rl/choices.hpp"
#include "grpo/rl/loss.hpp"

#include <ATen/core/Tensor.h>
#include <torch/optim/adamw.h>

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace grpo::train {

/// What the objective scores one input's row against; rows are inputs. The sampled objective reads
/// candidates, logp_old and advantages; the all-classes objective logp_old_all and rewards_all.
struct GrpoTargets {
  at::Tensor logp_ref;      ///< [B, K] the frozen reference's log-probabilities
  at::Tensor candidates;    ///< [B, G] int64 class ids of the sampled candidates
  at::Tensor logp_old;      ///< [B, G] their log-probabilities under the sampling policy
  at::Tensor advantages;    ///< [B, G]
  at::Tensor logp_old_all;  ///< [B, K] the sampling policy
  at::Tensor rewards_all;   ///< [B, K] every class's reward

  /// Rows [begin, end) of every tensor that is set.
  GrpoTargets rows(std::int64_t begin, std::int64_t end) const;
};

/// The loss of log-probabilities `logp` [B, K] under `objective`: rl::grpo_loss over the sampled
/// candidates (whose advantages the targets carry), or rl::grpo_loss_all_classes over every class
/// with its advantages scaled by `scaling`.
rl::LossTerms grpo_objective_loss(rl::GrpoObjective objective, const at::Tensor& logp, const GrpoTargets& targets,
                                  const rl::LossOptions& options, rl::AdvantageScaling scaling);

struct GrpoStepOptions {
  int passes = 1;              ///< optimizer passes over the batch (>= 1)
  double max_grad_norm = 1.0;  ///< clip the gradients' global norm to this; <= 0: no clipping
  /// Backward runs on loss x weight: a data-parallel rank's share of the global mean (its rows over
  /// the global batch's), whose gradients the ranks then sum. 1 alone.
  double loss_weight = 1.0;
};

/// The loss of pass `pass` (0-based), with gradients; nullopt when this rank holds no rows of the
/// batch (it still takes part in the gradient sum and the optimizer step).
using GrpoPassLoss = std::function<std::optional<rl::LossTerms>(int pass)>;

/// What a data-parallel update adds; empty members are skipped (one process).
struct GrpoStepHooks {
  /// After each backward, before clipping: sum the gradients over the ranks.
  std::function<void()> sum_gradients;
  /// Every rank's verdict on its loss (true: finite here) -> true when it is finite on every rank.
  std::function<bool(bool)> agree;
  /// After each kept pass's optimizer step, with that pass's loss terms and clipped-from norm.
  std::function<void(int pass, const std::optional<rl::LossTerms>& terms, double grad_norm)> after_pass;
};

struct GrpoStepResult {
  bool discarded = false;  ///< rolled back: the tensors and the optimizer are as before the update
  std::string reason;      ///< why, when discarded (one line)
  int passes_done = 0;     ///< passes whose optimizer step was taken (and then undone when discarded)
  std::optional<rl::LossTerms> last;  ///< the last kept pass's terms
  double grad_norm = 0;               ///< the last kept pass's gradient norm before clipping
};

/// Runs options.passes optimizer passes of `loss` on `params` (named: the same tensors by name,
/// which the rollback restores and checks). Never throws for a failed pass: it is rolled back and
/// reported. Throws std::invalid_argument for passes < 1.
GrpoStepResult grpo_step(torch::optim::AdamW& optimizer, const std::vector<at::Tensor>& params,
                         const std::map<std::string, at::Tensor>& named, const GrpoStepOptions& options,
                         const GrpoPassLoss& loss, const GrpoStepHooks& hooks = {});

}  // namespace grpo::train
