#pragma once
/// \file
/// GRPO's advantages, clipped surrogate, KL and total loss (torch-level, pure functions).
///
/// Dimensions: B inputs, G candidates per input, K classes. With `logp` the current policy's
/// log-probabilities [B, K], `logp_old` those stored at sampling time for the candidates [B, G],
/// `A` the advantages [B, G] and `logp_ref` the frozen reference's [B, K]:
///
///     r      = exp(logp[b, c_bg] - logp_old[b, g])
///     L_clip = mean_bg min(r A, clip(r, 1 - eps, 1 + eps) A)
///     L      = -L_clip + beta * KL(pi || pi_ref)                 (the paper's equation 1)
///
/// with the exact categorical KL  sum_c p(c) (log p(c) - log p_ref(c))  per input, averaged over
/// the batch (default), or the k3 estimator at the candidates  exp(x) - x - 1, x = logp_ref - logp
/// clamped to [-20, 20] (DeepSeekMath's; always >= 0).
///
/// Example:
///
///     auto adv = grpo::rl::group_advantages(rewards, grpo::rl::AdvantageScaling::kGroup);
///     auto terms = grpo::rl::grpo_loss(logp, logp_old, candidates, adv.values, logp_ref, {});
///     terms.loss.backward();

#include "grpo/rl/choices.hpp"

#include <ATen/core/Tensor.h>

namespace grpo::rl {

struct Advantages {
  at::Tensor values;                 ///< [B, G]
  std::int64_t zero_std_groups = 0;  ///< groups whose rewards are all equal (they carry no gradient)
};

/// Group-normalised advantages of rewards [B, G], with the sample standard deviation (n - 1, as
/// TRL) and eps = 1e-4. A group of one (G = 1) has std 0.
Advantages group_advantages(const at::Tensor& rewards, AdvantageScaling scaling = AdvantageScaling::kGroup,
                            double eps = 1e-4);

/// KL estimator.
enum class KlMode { kExact, kK3 };

struct LossOptions {
  double clip_epsilon = 0.2;   ///< PPO/GRPO clipping range
  double kl_coef = 0.04;       ///< beta (the paper: 0.04 online, 0.4 offline)
  KlMode kl = KlMode::kExact;
  double k3_clamp = 20.0;      ///< |x| bound of the k3 estimator's exponent
};

/// The loss and what an update reports.
struct LossTerms {
  at::Tensor loss;         ///< scalar, differentiable: -surrogate + kl_coef * kl
  at::Tensor surrogate;    ///< scalar, differentiable: L_clip
  at::Tensor kl;           ///< scalar, differentiable: the KL term (mean over inputs)
  double kl_max = 0;       ///< largest per-input exact KL
  double clip_fraction = 0;///< share of (b, g) where clipping changed the objective
  double entropy = 0;      ///< mean entropy of the current policy (nats)
  double ratio_mean = 1;   ///< mean importance ratio
};

/// The paper's loss over sampled groups.
LossTerms grpo_loss(const at::Tensor& logp, const at::Tensor& logp_old, const at::Tensor& candidates,
                    const at::Tensor& advantages, const at::Tensor& logp_ref, const LossOptions& options);

/// The exact expectation of the sampled-group surrogate under the sampling policy, every class
/// scored (one answer scores them all):
///     sum_c p_old(c) min(r_c A_c, clip(r_c) A_c),  r_c = p(c) / p_old(c),
///     A_c = (R_c - sum_c' p_old(c') R_c') / (std_{p_old}(R) + eps)
/// with `scaling` kGroup; kBatch divides by sqrt(mean over the inputs of var_{p_old}(R)) + eps
/// instead, kNone by nothing (then a confident policy gets small advantages, not ever larger
/// ones: docs/online.md "Advantage scaling"). logp and logp_old_all are [B, K]; rewards_all
/// [B, K]. Same reporting and KL as grpo_loss.
LossTerms grpo_loss_all_classes(const at::Tensor& logp, const at::Tensor& logp_old_all, const at::Tensor& rewards_all,
                                const at::Tensor& logp_ref, const LossOptions& options,
                                AdvantageScaling scaling = AdvantageScaling::kGroup, double eps = 1e-4);

/// Exact KL(p || q) per row of log-probabilities [B, K] -> [B].
at::Tensor categorical_kl(const at::Tensor& logp, const at::Tensor& logq);

/// The k3 estimator at given points: x = logq - logp (any shape), exp(x) - x - 1 with x clamped.
at::Tensor k3_kl(const at::Tensor& logp_at, const at::Tensor& logq_at, double clamp = 20.0);

}  // namespace grpo::rl
