#include "grpo/rl/loss.hpp"

#include "detail/shape_string.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <stdexcept>

namespace grpo::rl {
namespace {

std::string shape(const at::Tensor& t) { return detail::shape_string(t.sizes()); }

void check_2d(const at::Tensor& t, const char* name) {
  if (t.dim() != 2) throw std::invalid_argument(std::string(name) + " must be 2-D, got " + shape(t));
}

void check_same(const at::Tensor& a, const char* an, const at::Tensor& b, const char* bn) {
  if (a.sizes() != b.sizes())
    throw std::invalid_argument(std::string(an) + " is " + shape(a) + " but " + bn + " is " + shape(b));
}

// min(r A, clip(r) A) and whether clipping is what bound it (TRL's is_clipped rule).
std::pair<at::Tensor, at::Tensor> clipped(const at::Tensor& ratio, const at::Tensor& adv, double eps) {
  auto unclipped = ratio * adv;
  auto bounded = ratio.clamp(1.0 - eps, 1.0 + eps) * adv;
  auto is_clipped = (ratio.lt(1.0 - eps) & adv.lt(0)) | (ratio.gt(1.0 + eps) & adv.gt(0));
  return {at::min(unclipped, bounded), is_clipped};
}

void finish(LossTerms& t, const at::Tensor& logp, const at::Tensor& logp_ref, const at::Tensor& kl_term,
            const LossOptions& o) {
  t.kl = kl_term;
  t.loss = -t.surrogate + o.kl_coef * t.kl;
  at::NoGradGuard no_grad;
  t.kl_max = categorical_kl(logp, logp_ref).max().item<double>();
  t.entropy = (-(logp.exp() * logp).sum(-1)).mean().item<double>();
}

}  // namespace

Advantages group_advantages(const at::Tensor& rewards, AdvantageScaling scaling, double eps) {
  check_2d(rewards, "rewards");
  const auto G = rewards.size(1);
  auto r = rewards.to(at::kFloat);
  auto mean = r.mean(1, /*keepdim=*/true);
  auto std = G > 1 ? r.std(1, /*unbiased=*/true, /*keepdim=*/true) : at::zeros_like(mean);
  Advantages a;
  a.zero_std_groups = at::isclose(std, at::zeros_like(std)).sum().item<std::int64_t>();
  switch (scaling) {
    case AdvantageScaling::kGroup: a.values = (r - mean) / (std + eps); break;
    case AdvantageScaling::kBatch: {
      auto batch_std = r.numel() > 1 ? r.std() : at::zeros({}, r.options());
      a.values = (r - mean) / (batch_std + eps);
      break;
    }
    case AdvantageScaling::kNone: a.values = r - mean; break;
  }
  return a;
}

at::Tensor categorical_kl(const at::Tensor& logp, const at::Tensor& logq) {
  return (logp.exp() * (logp - logq)).sum(-1);
}

at::Tensor k3_kl(const at::Tensor& logp_at, const at::Tensor& logq_at, double clamp) {
  auto x = (logq_at - logp_at).clamp(-clamp, clamp);
  return x.exp() - x - 1;
}

LossTerms grpo_loss(const at::Tensor& logp, const at::Tensor& logp_old, const at::Tensor& candidates,
                    const at::Tensor& advantages, const at::Tensor& logp_ref, const LossOptions& o) {
  check_2d(logp, "logp");
  check_2d(logp_old, "logp_old");
  check_same(candidates, "candidates", logp_old, "logp_old");
  check_same(advantages, "advantages", logp_old, "logp_old");
  check_same(logp_ref, "logp_ref", logp, "logp");
  if (logp.size(0) != logp_old.size(0))
    throw std::invalid_argument("logp is " + shape(logp) + " but logp_old is " + shape(logp_old) + ": batch sizes differ");
  auto logp_c = logp.gather(1, candidates);                          // [B, G]
  auto ratio = (logp_c - logp_old.detach()).exp();
  auto [objective, is_clipped] = clipped(ratio, advantages.detach(), o.clip_epsilon);
  LossTerms t;
  t.surrogate = objective.mean();
  at::Tensor kl = o.kl == KlMode::kExact ? categorical_kl(logp, logp_ref.detach()).mean()
                                         : k3_kl(logp_c, logp_ref.detach().gather(1, candidates), o.k3_clamp).mean();
  {
    at::NoGradGuard no_grad;
    t.clip_fraction = is_clipped.to(at::kFloat).mean().item<double>();
    t.ratio_mean = ratio.mean().item<double>();
  }
  finish(t, logp, logp_ref, kl, o);
  return t;
}

LossTerms grpo_loss_all_classes(const at::Tensor& logp, const at::Tensor& logp_old_all, const at::Tensor& rewards_all,
                                const at::Tensor& logp_ref, const LossOptions& o, AdvantageScaling scaling, double eps) {
  check_2d(logp, "logp");
  check_same(logp_old_all, "logp_old_all", logp, "logp");
  check_same(rewards_all, "rewards_all", logp, "logp");
  check_same(logp_ref, "logp_ref", logp, "logp");
  auto p_old = logp_old_all.detach().exp();
  auto R = rewards_all.to(at::kFloat);
  auto mean = (p_old * R).sum(1, true);
  const auto var = (p_old * (R - mean).pow(2)).sum(1, true);
  at::Tensor adv;
  switch (scaling) {
    case AdvantageScaling::kGroup: adv = (R - mean) / (var.sqrt() + eps); break;
    case AdvantageScaling::kBatch: adv = (R - mean) / (var.mean().sqrt() + eps); break;
    case AdvantageScaling::kNone: adv = R - mean; break;
  }
  auto ratio = (logp - logp_old_all.detach()).exp();
  auto [objective, is_clipped] = clipped(ratio, adv, o.clip_epsilon);
  LossTerms t;
  t.surrogate = (p_old * objective).sum(1).mean();
  at::Tensor kl = o.kl == KlMode::kExact ? categorical_kl(logp, logp_ref.detach()).mean()
                                         : (p_old * k3_kl(logp, logp_ref.detach(), o.k3_clamp)).sum(1).mean();
  {
    at::NoGradGuard no_grad;
    t.clip_fraction = (p_old * is_clipped.to(at::kFloat)).sum(1).mean().item<double>();
    t.ratio_mean = (p_old * ratio).sum(1).mean().item<double>();
  }
  finish(t, logp, logp_ref, kl, o);
  return t;
}

}  // namespace grpo::rl
