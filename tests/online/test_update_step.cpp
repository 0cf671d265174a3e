// The learner's half of an update (src/online/update_step.hpp) on a small random policy: each
// turn's reference log-probabilities are computed once, as the frozen policy gives them for that
// turn alone, and kept with the turn; an update with kept references is the one that computes them.

#include "online/update_step.hpp"
#include "torch/small_policy.hpp"
#include "torch/torch_test_util.hpp"

#include <grpo/policy/adapters.hpp>
#include <grpo/rl/rewards.hpp>

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <doctest/doctest.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/optim/adamw.h>

#include <algorithm>
#include <map>
#include <string>
#include <vector>

using grpo::online::detail::Turn;
using grpo::test::max_abs_diff;

namespace {

constexpr double kTemperature = 1.5;  // the reference is taken at the sampling temperature

at::Tensor full_mask(std::int64_t length) { return at::ones({1, length}, at::kLong); }

// Turns whose frozen-layer outputs are random rows of the given lengths, decided by `policy` as it
// is now (their decision-time probabilities), four distinct candidates each, every second approved.
std::vector<Turn> decided_turns(grpo::policy::EmotionPolicyImpl& policy, std::int64_t first,
                                const std::vector<std::int64_t>& lengths, std::uint64_t seed) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto H = policy.config().hidden_size;
  std::vector<Turn> turns;
  for (std::size_t i = 0; i < lengths.size(); ++i) {
    Turn t;
    t.id = "t" + std::to_string(i);
    t.hidden = at::normal(0.0, 1.0, {lengths[i], H}, gen);
    {
      torch::NoGradGuard no_grad;
      t.logp_old = at::log_softmax(policy.logits_from(t.hidden.unsqueeze(0), full_mask(lengths[i]), first)[0] / kTemperature, -1);
    }
    const auto k = static_cast<std::int64_t>(i);
    t.candidates = {k % 6, (k + 1) % 6, (k + 2) % 6, (k + 3) % 6};
    t.approved = i % 2 == 0;
    turns.push_back(t);
  }
  return turns;
}

// The frozen policy's log-probabilities of one turn, computed for it alone.
at::Tensor reference_alone(grpo::policy::EmotionPolicyImpl& policy, std::int64_t first, const Turn& t) {
  torch::NoGradGuard no_grad;
  grpo::policy::AdaptersOff reference(policy);
  return at::log_softmax(policy.logits_from(t.hidden.unsqueeze(0), full_mask(t.hidden.size(0)), first)[0] / kTemperature, -1);
}

std::vector<Turn*> pointers(std::vector<Turn>& turns) {
  std::vector<Turn*> out;
  for (auto& t : turns) out.push_back(&t);
  return out;
}

struct Learner {
  grpo::policy::EmotionPolicy policy = grpo::test::adapted_policy(7);
  std::int64_t first = grpo::policy::first_adapted_layer(*policy);
  torch::optim::AdamW optimizer{grpo::policy::adapter_parameters(*policy), torch::optim::AdamWOptions(1e-2)};
  grpo::online::OnlineOptions options = [] {
    grpo::online::OnlineOptions o;
    o.temperature = kTemperature;
    return o;
  }();
  grpo::rl::SimilarityRewardConfig similar = grpo::rl::SimilarityRewardConfig::paper_default();

  grpo::online::UpdateReport update(std::vector<Turn>& turns, std::int64_t new_turns) {
    grpo::online::UpdateReport rep;
    grpo::online::detail::update_on_turns(*policy, optimizer, first, options, similar, pointers(turns), new_turns, rep);
    REQUIRE_MESSAGE(!rep.discarded, rep.error);
    return rep;
  }
};

}  // namespace

TEST_CASE("an update computes each turn's reference once, as the frozen policy gives it alone, and keeps it") {
  Learner learner;
  auto turns = decided_turns(*learner.policy, learner.first, {5, 9, 3, 7}, 11);
  std::vector<at::Tensor> expected;
  for (const auto& t : turns) expected.push_back(reference_alone(*learner.policy, learner.first, t));

  learner.update(turns, 2);  // two new turns, two replayed ones without a reference yet
  for (std::size_t i = 0; i < turns.size(); ++i) {
    CAPTURE(i);
    REQUIRE(turns[i].logp_ref.defined());
    CHECK(max_abs_diff(turns[i].logp_ref, expected[i]) < 1e-5);
  }
  // The adapters moved, so the policy's own probabilities are not the reference's.
  {
    torch::NoGradGuard no_grad;
    const auto& t = turns[1];
    const auto now = at::log_softmax(learner.policy->logits_from(t.hidden.unsqueeze(0), full_mask(t.hidden.size(0)), learner.first)[0] / kTemperature, -1);
    CHECK(max_abs_diff(now, expected[1]) > 1e-4);
  }

  // A second update keeps them: the same tensors, still the frozen policy's.
  std::vector<const void*> kept;
  for (const auto& t : turns) kept.push_back(t.logp_ref.data_ptr());
  learner.update(turns, 2);
  for (std::size_t i = 0; i < turns.size(); ++i) {
    CAPTURE(i);
    CHECK(turns[i].logp_ref.data_ptr() == kept[i]);
    CHECK(max_abs_diff(turns[i].logp_ref, reference_alone(*learner.policy, learner.first, turns[i])) < 1e-5);
  }
}

TEST_CASE("an update with kept references is the update that computes them") {
  for (const auto objective : {grpo::rl::GrpoObjective::kAllClasses, grpo::rl::GrpoObjective::kSampledGroups}) {
    CAPTURE(static_cast<int>(objective));
    Learner computing, keeping;
    computing.options.objective = keeping.options.objective = objective;
    auto fresh = decided_turns(*computing.policy, computing.first, {6, 4, 8, 5, 3}, 21);
    auto kept = fresh;
    for (auto& t : kept) t.logp_ref = reference_alone(*keeping.policy, keeping.first, t);

    const auto a = computing.update(fresh, 3);
    const auto b = keeping.update(kept, 3);
    CHECK(a.loss == doctest::Approx(b.loss).epsilon(1e-5));
    CHECK(a.kl == doctest::Approx(b.kl).epsilon(1e-4));
    const auto wa = grpo::policy::adapter_state(*computing.policy);
    const auto wb = grpo::policy::adapter_state(*keeping.policy);
    for (const auto& [name, w] : wa) {
      CAPTURE(name);
      CHECK(max_abs_diff(w, wb.at(name)) < 1e-5);
    }
  }
}

TEST_CASE("the learner's advantage scaling reaches the all-classes update: none and group train differently") {
  // The same turns and the same start; only --scale-rewards differs, so the adapters must too.
  std::vector<std::map<std::string, at::Tensor>> after;
  for (const auto scaling : {grpo::rl::AdvantageScaling::kNone, grpo::rl::AdvantageScaling::kGroup}) {
    Learner learner;
    learner.options.objective = grpo::rl::GrpoObjective::kAllClasses;
    learner.options.scale_rewards = scaling;
    auto turns = decided_turns(*learner.policy, learner.first, {6, 4, 8, 5}, 31);
    learner.update(turns, 4);
    std::map<std::string, at::Tensor> w;
    for (const auto& [name, t] : grpo::policy::adapter_state(*learner.policy)) w[name] = t.detach().clone();
    after.push_back(std::move(w));
  }
  double largest = 0;
  for (const auto& [name, w] : after[0]) largest = std::max(largest, max_abs_diff(w, after[1].at(name)));
  CHECK(largest > 1e-4);
}
