#include "online/update_step.hpp"

#include "grpo/policy/adapters.hpp"
#include "grpo/rl/loss.hpp"
#include "grpo/rl/rewards.hpp"
#include "grpo/train/grpo_step.hpp"
#include "online/fault_points.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <algorithm>
#include <chrono>
#include <limits>

namespace grpo::online::detail {

void update_on_turns(policy::EmotionPolicyImpl& policy, torch::optim::AdamW& optimizer, std::int64_t first,
                     const OnlineOptions& options, const rl::SimilarityRewardConfig& similar,
                     const std::vector<Turn*>& batch, std::int64_t B_new, UpdateReport& rep) {
  using Clock = std::chrono::steady_clock;
  auto phase_start = Clock::now();
  auto phase_ms = [&phase_start] {  // since the previous call
    const auto now = Clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - phase_start).count();
    phase_start = now;
    return ms;
  };
  const auto device = policy.classifier->weight.device();
  rl::LossOptions loss;
  loss.clip_epsilon = options.clip_epsilon;
  loss.kl_coef = options.kl_coef;
  const auto B = static_cast<std::int64_t>(batch.size());
  std::int64_t L = 0;
  for (const auto* t : batch) L = std::max(L, t->hidden.size(0));
  const auto H = batch.front()->hidden.size(1);
  auto hidden = at::zeros({B, L, H}, batch.front()->hidden.options());
  auto mask = at::zeros({B, L}, at::TensorOptions().dtype(at::kLong).device(device));
  std::vector<at::Tensor> logp_old_rows;
  std::vector<std::int64_t> cand_flat, shown_class;
  std::vector<std::uint8_t> approved;
  for (std::int64_t b = 0; b < B; ++b) {
    const auto& t = *batch[static_cast<std::size_t>(b)];
    hidden[b].slice(0, 0, t.hidden.size(0)).copy_(t.hidden);
    mask[b].slice(0, 0, t.hidden.size(0)).fill_(1);
    logp_old_rows.push_back(t.logp_old.to(device));
    cand_flat.insert(cand_flat.end(), t.candidates.begin(), t.candidates.end());
    shown_class.push_back(t.candidates[static_cast<std::size_t>(t.shown)]);
    approved.push_back(t.approved ? 1 : 0);
  }
  const auto G = static_cast<std::int64_t>(batch.front()->candidates.size());
  auto candidates = at::tensor(cand_flat, at::kLong).view({B, G}).to(device);
  auto logp_old_all = at::stack(logp_old_rows);
  auto logp_old = logp_old_all.gather(1, candidates);
  const auto shown_t = at::tensor(shown_class, at::kLong).to(device);
  const auto approved_t = at::tensor(approved, at::kByte).to(device).to(at::kBool);
  auto rewards = rl::similarity_rewards(candidates, shown_t, approved_t, similar);
  auto adv = rl::group_advantages(rewards, options.scale_rewards);
  const bool all_classes = options.objective == rl::GrpoObjective::kAllClasses;
  const auto rewards_all = all_classes ? rl::similarity_rewards_all(shown_t, approved_t, similar) : at::Tensor();
  rep.times.prepare = phase_ms();
  // The frozen reference never changes: each turn's log-probabilities under it are computed by the
  // first update that trains on the turn and kept with it, so a replayed turn costs no reference pass.
  std::vector<std::int64_t> unreferenced;
  for (std::int64_t b = 0; b < B; ++b)
    if (!batch[static_cast<std::size_t>(b)]->logp_ref.defined()) unreferenced.push_back(b);
  if (!unreferenced.empty()) {
    at::NoGradGuard no_grad;
    policy::AdaptersOff reference(policy);
    auto rows_hidden = hidden, rows_mask = mask;
    if (static_cast<std::int64_t>(unreferenced.size()) < B) {
      const auto rows = at::tensor(unreferenced, at::kLong).to(device);
      rows_hidden = hidden.index_select(0, rows);
      rows_mask = mask.index_select(0, rows);
    }
    const auto ref = at::log_softmax(policy.logits_from(rows_hidden, rows_mask, first) / options.temperature, -1);
    for (std::size_t i = 0; i < unreferenced.size(); ++i)
      batch[static_cast<std::size_t>(unreferenced[i])]->logp_ref = ref[static_cast<std::int64_t>(i)].clone();
  }
  std::vector<at::Tensor> logp_ref_rows;
  for (const auto* t : batch) logp_ref_rows.push_back(t->logp_ref);
  const auto logp_ref = at::stack(logp_ref_rows);
  rep.times.reference = phase_ms();

  rep.reward_mean = rewards.slice(0, 0, B_new).mean().item<double>();
  rep.zero_std_frac = static_cast<double>(adv.zero_std_groups) / static_cast<double>(B);
  {
    // Turns that carry a gradient: some candidate's (all-classes: some class's) reward differs.
    const auto r = all_classes ? rewards_all : rewards;
    rep.gradient_turns = (r.amax(1) - r.amin(1) > 1e-9).sum().item<std::int64_t>();
  }
  rep.times.prepare += phase_ms();
  const train::GrpoTargets targets{logp_ref, candidates, logp_old, adv.values, logp_old_all, rewards_all};
  const auto objective = options.objective;
  train::GrpoStepOptions step;
  step.passes = options.update_epochs;
  step.max_grad_norm = options.max_grad_norm;
  train::GrpoStepHooks hooks;
  hooks.after_pass = [&](int, const std::optional<rl::LossTerms>& terms, double norm) {
    rep.loss = terms->loss.item<double>();
    rep.kl = terms->kl.item<double>();
    rep.kl_max = terms->kl_max;
    rep.clip_frac = terms->clip_fraction;
    rep.entropy = terms->entropy;
    rep.grad_norm = norm;
    rep.times.passes.push_back(phase_ms());
    detail::fault_point("update");
  };
  const auto result = train::grpo_step(
      optimizer, policy::adapter_parameters(policy), policy::adapter_state(policy), step,
      [&](int pass) -> std::optional<rl::LossTerms> {
        const auto logp = at::log_softmax(policy.logits_from(hidden, mask, first) / options.temperature, -1);
        if (pass == 0 && all_classes && B > B_new) {
          // The all-classes objective is an exact expectation over the classes: a replayed turn is
          // scored under the policy as it is now, the first pass's own probabilities (its ratios
          // start at exactly 1), not under the one that decided it.
          at::NoGradGuard no_grad;
          logp_old_all.slice(0, B_new, B).copy_(logp.slice(0, B_new, B));
        }
        auto terms = train::grpo_objective_loss(objective, logp.slice(0, 0, B_new), targets.rows(0, B_new), loss, options.scale_rewards);
        if (B > B_new) {  // the replayed turns' own mean: they add to the new turns, never dilute them
          const auto old = train::grpo_objective_loss(objective, logp.slice(0, B_new, B), targets.rows(B_new, B), loss,
                                                        options.scale_rewards);
          terms.loss = terms.loss + old.loss;
          terms.kl_max = std::max(terms.kl_max, old.kl_max);
        }
        if (detail::poison_update_hook()) terms.loss = terms.loss * std::numeric_limits<float>::quiet_NaN();
        return terms;
      },
      hooks);
  if (result.discarded) {
    rep.discarded = true;
    rep.error = result.reason;
  }
}

}  // namespace grpo::online::detail
