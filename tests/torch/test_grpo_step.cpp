// One GRPO update (grpo/train/grpo_step.hpp): the same numbers as the loop written out by hand, and
// a rollback that leaves the tensors and AdamW's state to the bit as they were.

#include "torch_test_util.hpp"

#include <grpo/rl/loss.hpp>
#include <grpo/train/grpo_step.hpp>

#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/utils/clip_grad.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

using namespace grpo;

namespace {

// A linear policy over K = 3 classes of B = 2 inputs of H = 4 features, with the sampled
// objective's targets for G = 2 candidates.
struct Toy {
  at::Tensor w = at::tensor(std::vector<float>{0.1f, -0.2f, 0.3f, 0.0f, 0.5f, 0.1f, -0.4f, 0.2f, -0.1f, 0.3f, 0.2f, -0.5f})
                     .view({3, 4})
                     .set_requires_grad(true);
  at::Tensor x = at::tensor(std::vector<float>{1.0f, 0.5f, -1.0f, 2.0f, -0.5f, 1.5f, 0.25f, -1.0f}).view({2, 4});
  train::GrpoTargets targets;
  rl::LossOptions loss;

  Toy() {
    at::NoGradGuard no_grad;
    const auto logp = at::log_softmax(at::matmul(x, w.t()), -1);
    targets.logp_ref = logp.detach().clone();
    targets.candidates = at::tensor(std::vector<std::int64_t>{0, 2, 1, 1}, at::kLong).view({2, 2});
    targets.logp_old = logp.gather(1, targets.candidates).clone();
    targets.advantages = at::tensor(std::vector<float>{1.0f, -1.0f, 0.7f, -0.7f}).view({2, 2});
    targets.logp_old_all = logp.clone();
    targets.rewards_all = at::tensor(std::vector<float>{3, 0, 2, 0, 1, 2}).view({2, 3});
  }
  std::map<std::string, at::Tensor> named() const { return {{"w", w}}; }
  rl::LossTerms terms(rl::GrpoObjective objective = rl::GrpoObjective::kSampledGroups) const {
    return train::grpo_objective_loss(objective, at::log_softmax(at::matmul(x, w.t()), -1), targets, loss,
                                      rl::AdvantageScaling::kGroup);
  }
};

torch::optim::AdamW adamw(const at::Tensor& w, double lr = 0.05) {
  return torch::optim::AdamW(std::vector<at::Tensor>{w}, torch::optim::AdamWOptions(lr));
}

// AdamW's moments and step count of w ("none" before its first step).
std::string moments_of(torch::optim::AdamW& optimizer, const at::Tensor& w) {
  auto it = optimizer.state().find(c10::guts::to_string(w.unsafeGetTensorImpl()));
  if (it == optimizer.state().end()) return "none";
  const auto& s = static_cast<torch::optim::AdamWParamState&>(*it->second);
  std::ostringstream out;
  out << s.step() << " " << s.exp_avg() << " " << s.exp_avg_sq();
  return out.str();
}

}  // namespace

TEST_CASE("grpo_objective_loss: the objective picks the loss; rows cut every target") {
  Toy toy;
  const auto logp = at::log_softmax(at::matmul(toy.x, toy.w.t()), -1);
  const auto t = toy.targets;
  const auto sampled = train::grpo_objective_loss(rl::GrpoObjective::kSampledGroups, logp, t, toy.loss, rl::AdvantageScaling::kGroup);
  const auto expect = rl::grpo_loss(logp, t.logp_old, t.candidates, t.advantages, t.logp_ref, toy.loss);
  CHECK(sampled.loss.item<double>() == expect.loss.item<double>());
  const auto all = train::grpo_objective_loss(rl::GrpoObjective::kAllClasses, logp, t, toy.loss, rl::AdvantageScaling::kGroup);
  const auto expect_all = rl::grpo_loss_all_classes(logp, t.logp_old_all, t.rewards_all, t.logp_ref, toy.loss);
  CHECK(all.loss.item<double>() == expect_all.loss.item<double>());
  const auto second = t.rows(1, 2);
  CHECK(at::equal(second.candidates, t.candidates.slice(0, 1, 2)));
  CHECK(at::equal(second.rewards_all, t.rewards_all.slice(0, 1, 2)));
  train::GrpoTargets partial;
  partial.logp_ref = t.logp_ref;
  CHECK_FALSE(partial.rows(0, 1).candidates.defined());  // an unset target stays unset
}

TEST_CASE("grpo_step: equals the loop written out, pass by pass, with clipping and a loss weight") {
  for (const double max_norm : {0.0, 0.05}) {
    CAPTURE(max_norm);
    Toy a, b;
    auto opt_a = adamw(a.w), opt_b = adamw(b.w);
    train::GrpoStepOptions options;
    options.passes = 3;
    options.max_grad_norm = max_norm;
    options.loss_weight = 0.5;
    std::vector<double> norms;
    train::GrpoStepHooks hooks;
    hooks.after_pass = [&](int pass, const std::optional<rl::LossTerms>& terms, double norm) {
      CHECK(pass == static_cast<int>(norms.size()));
      CHECK(terms.has_value());
      norms.push_back(norm);
    };
    const auto result = train::grpo_step(opt_a, {a.w}, a.named(), options, [&](int) { return a.terms(); }, hooks);
    CHECK_FALSE(result.discarded);
    CHECK(result.passes_done == 3);
    for (int pass = 0; pass < 3; ++pass) {
      opt_b.zero_grad();
      (b.terms().loss * 0.5).backward();
      const double norm = torch::nn::utils::clip_grad_norm_(std::vector<at::Tensor>{b.w}, max_norm > 0 ? max_norm : 1e30);
      opt_b.step();
      CHECK(norm == norms[static_cast<std::size_t>(pass)]);
    }
    CHECK(at::equal(a.w, b.w));
    CHECK(result.grad_norm == norms.back());
    CHECK(moments_of(opt_a, a.w) == moments_of(opt_b, b.w));
  }
}

TEST_CASE("grpo_step: a pass that cannot be trusted rolls everything back, to the bit") {
  Toy toy;
  auto optimizer = adamw(toy.w);
  // One kept update first, so that AdamW has moments to restore.
  REQUIRE_FALSE(train::grpo_step(optimizer, {toy.w}, toy.named(), {}, [&](int) { return toy.terms(); }).discarded);
  const auto weights = toy.w.detach().clone();
  const auto moments = moments_of(optimizer, toy.w);
  train::GrpoStepOptions options;
  options.passes = 3;
  auto check_restored = [&](const train::GrpoStepResult& r, const std::string& reason) {
    CHECK(r.discarded);
    CHECK(r.reason == reason);
    CHECK(at::equal(toy.w, weights));
    CHECK(moments_of(optimizer, toy.w) == moments);
  };
  SUBCASE("a loss that is not finite in the second pass") {
    const auto r = train::grpo_step(optimizer, {toy.w}, toy.named(), options, [&](int pass) {
      auto t = toy.terms();
      if (pass == 1) t.loss = t.loss * std::numeric_limits<float>::quiet_NaN();
      return std::optional<rl::LossTerms>(t);
    });
    CHECK(r.passes_done == 1);
    check_restored(r, "the loss is not finite (nan)");
  }
  SUBCASE("a finite loss whose gradient is not") {
    const auto r = train::grpo_step(optimizer, {toy.w}, toy.named(), options, [&](int) {
      auto t = toy.terms();
      t.loss = t.loss + at::sqrt((toy.w - toy.w.detach()).sum());  // 0 in value, d/dw = inf
      return std::optional<rl::LossTerms>(t);
    });
    check_restored(r, "a gradient is not finite");
  }
  SUBCASE("a step that makes a weight non-finite") {
    torch::optim::AdamW wild(std::vector<at::Tensor>{toy.w},
                             torch::optim::AdamWOptions(std::numeric_limits<double>::infinity()));
    const auto r = train::grpo_step(wild, {toy.w}, toy.named(), {}, [&](int) { return toy.terms(); });
    CHECK(r.discarded);
    CHECK(r.reason == "an adapter weight became non-finite");
    CHECK(at::equal(toy.w, weights));
    CHECK(moments_of(wild, toy.w) == "none");  // its state before: none
  }
  SUBCASE("a pass that throws") {
    const auto r = train::grpo_step(optimizer, {toy.w}, toy.named(), options, [&](int pass) -> std::optional<rl::LossTerms> {
      if (pass == 2) throw std::runtime_error("out of memory\nsecond line");
      return toy.terms();
    });
    CHECK(r.passes_done == 2);
    check_restored(r, "update failed: out of memory");
  }
  SUBCASE("another rank's verdict") {
    train::GrpoStepHooks hooks;
    hooks.agree = [](bool) { return false; };
    const auto r = train::grpo_step(optimizer, {toy.w}, toy.named(), options, [&](int) { return toy.terms(); }, hooks);
    check_restored(r, "the loss is not finite on another rank");
  }
}

TEST_CASE("grpo_step: a rank without rows still sums gradients and steps; passes must be positive") {
  Toy toy;
  auto optimizer = adamw(toy.w);
  int sums = 0;
  train::GrpoStepHooks hooks;
  hooks.sum_gradients = [&] {
    ++sums;
    toy.w.mutable_grad() = at::full_like(toy.w, 0.1);  // what the other ranks' rows contributed
  };
  train::GrpoStepOptions options;
  options.passes = 2;
  const auto before = toy.w.detach().clone();
  const auto r = train::grpo_step(optimizer, {toy.w}, toy.named(), options, [](int) { return std::nullopt; }, hooks);
  CHECK_FALSE(r.discarded);
  CHECK(sums == 2);
  CHECK_FALSE(r.last.has_value());
  CHECK_FALSE(at::equal(toy.w, before));
  options.passes = 0;
  CHECK_THROWS_WITH_AS(train::grpo_step(optimizer, {toy.w}, toy.named(), options, [](int) { return std::nullopt; }),
                       "grpo_step: passes must be at least 1, got 0", std::invalid_argument);
}
