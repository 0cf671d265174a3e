#include "grpo/train/grpo_step.hpp"

#include "detail/text_util.hpp"
#include "train/adamw_state.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/utils/clip_grad.h>

#include <cmath>
#include <stdexcept>
#include <utility>

namespace grpo::train {
namespace {

using grpo::detail::first_line;

// A deep copy of the trainable tensors and of AdamW's state for each of them: what a discarded
// update restores.
class Snapshot {
 public:
  Snapshot(torch::optim::AdamW& optimizer, const std::map<std::string, at::Tensor>& named) : named_(named) {
    for (const auto& [key, p] : named) {
      values_[key] = p.detach().clone();
      if (const auto* s = detail::adamw_state(optimizer, p))
        moments_[key] = {s->step(), {s->exp_avg().clone(), s->exp_avg_sq().clone()}};
    }
  }

  void restore(torch::optim::AdamW& optimizer) const {
    at::NoGradGuard no_grad;
    for (const auto& [key, p] : named_) {
      auto t = p;
      t.copy_(values_.at(key));
      const auto it = moments_.find(key);
      if (it == moments_.end()) {
        optimizer.state().erase(detail::adamw_state_key(p));
        continue;
      }
      auto s = std::make_unique<torch::optim::AdamWParamState>();
      s->step(it->second.first);
      s->exp_avg(it->second.second.first.clone());
      s->exp_avg_sq(it->second.second.second.clone());
      optimizer.state()[detail::adamw_state_key(p)] = std::move(s);
    }
  }

 private:
  const std::map<std::string, at::Tensor>& named_;
  std::map<std::string, at::Tensor> values_;
  std::map<std::string, std::pair<std::int64_t, std::pair<at::Tensor, at::Tensor>>> moments_;
};

}  // namespace

GrpoTargets GrpoTargets::rows(std::int64_t begin, std::int64_t end) const {
  auto cut = [&](const at::Tensor& t) { return t.defined() ? t.slice(0, begin, end) : t; };
  return {cut(logp_ref), cut(candidates), cut(logp_old), cut(advantages), cut(logp_old_all), cut(rewards_all)};
}

rl::LossTerms grpo_objective_loss(rl::GrpoObjective objective, const at::Tensor& logp, const GrpoTargets& t,
                                  const rl::LossOptions& options, rl::AdvantageScaling scaling) {
  return objective == rl::GrpoObjective::kAllClasses
             ? rl::grpo_loss_all_classes(logp, t.logp_old_all, t.rewards_all, t.logp_ref, options, scaling)
             : rl::grpo_loss(logp, t.logp_old, t.candidates, t.advantages, t.logp_ref, options);
}

GrpoStepResult grpo_step(torch::optim::AdamW& optimizer, const std::vector<at::Tensor>& params,
                         const std::map<std::string, at::Tensor>& named, const GrpoStepOptions& options,
                         const GrpoPassLoss& loss, const GrpoStepHooks& hooks) {
  if (options.passes < 1) throw std::invalid_argument("grpo_step: passes must be at least 1, got " + std::to_string(options.passes));
  const Snapshot before(optimizer, named);
  GrpoStepResult result;
  const auto discard = [&](const std::string& why) {
    before.restore(optimizer);
    result.discarded = true;
    result.reason = why;
  };
  try {
    for (int pass = 0; pass < options.passes; ++pass) {
      optimizer.zero_grad();
      auto terms = loss(pass);
      const double loss_value = terms ? terms->loss.item<double>() : 0.0;
      const bool finite_everywhere = hooks.agree ? hooks.agree(std::isfinite(loss_value)) : std::isfinite(loss_value);
      if (!finite_everywhere) {
        discard(std::isfinite(loss_value) ? "the loss is not finite on another rank"
                                          : "the loss is not finite (" + std::to_string(loss_value) + ")");
        return result;
      }
      if (terms) (options.loss_weight == 1.0 ? terms->loss : terms->loss * options.loss_weight).backward();
      if (hooks.sum_gradients) hooks.sum_gradients();
      const double norm = torch::nn::utils::clip_grad_norm_(params, options.max_grad_norm > 0 ? options.max_grad_norm : 1e30);
      if (!std::isfinite(norm)) {  // of the summed gradients: the same on every rank
        discard("a gradient is not finite");
        return result;
      }
      optimizer.step();
      result.passes_done = pass + 1;
      result.grad_norm = norm;
      result.last = terms;
      if (hooks.after_pass) hooks.after_pass(pass, terms, norm);
    }
    bool finite = true;
    {
      at::NoGradGuard no_grad;
      for (const auto& [key, t] : named) finite = finite && at::isfinite(t).all().item<bool>();
    }
    if (!finite) discard("an adapter weight became non-finite");  // the same weights on every rank
  } catch (const std::exception& e) {  // e.g. out of memory in backward: nothing of it stays
    discard("update failed: " + first_line(e.what()));
  }
  return result;
}

}  // namespace grpo::train
