// GRPO's pure functions against numbers worked out by hand.

#include "torch_test_util.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/rl/loss.hpp>
#include <grpo/rl/rewards.hpp>
#include <grpo/rl/sampler.hpp>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <cmath>

using namespace grpo;
using namespace grpo::rl;
using grpo::test::max_abs_diff;

namespace {

at::Tensor longs(std::vector<std::int64_t> v, std::vector<std::int64_t> shape) {
  return at::tensor(v, at::kLong).view(shape);
}
at::Tensor floats(std::vector<float> v, std::vector<std::int64_t> shape) { return at::tensor(v, at::kFloat).view(shape); }

}  // namespace

TEST_CASE("similarity-aware reward: 3/2/0 on YES, 0/1/2 on NO, duplicates included") {
  const auto config = SimilarityRewardConfig::paper_default();
  auto cand = longs({4, 3, 0, 4, 1, 0, 2, 5}, {2, 4});
  auto shown = longs({4, 1}, {2});
  auto yes = at::tensor(std::vector<std::int64_t>{1, 1}).to(at::kBool);
  auto no = at::tensor(std::vector<std::int64_t>{0, 0}).to(at::kBool);
  CHECK(at::equal(similarity_rewards(cand, shown, yes, config), floats({3, 2, 0, 3, 3, 2, 0, 0}, {2, 4})));
  CHECK(at::equal(similarity_rewards(cand, shown, no, config), floats({0, 1, 2, 0, 0, 1, 2, 2}, {2, 4})));
  const auto all = similarity_rewards_all(shown, yes, config);
  CHECK(at::equal(all[0], floats({0, 0, 0, 2, 3, 2}, {6})));  // Joy: Interest and Understanding similar
}

TEST_CASE("reward config JSON: values, pairs by any label spelling, round trip, errors") {
  const auto labels = data::LabelSet::paper_default();
  const auto c = SimilarityRewardConfig::parse(
      R"({"version": 1, "yes": {"same": 5}, "no": {"other": 4}, "similar": [["Joy/Hope", "anger_frustration"]]})", labels);
  CHECK(c.yes_same == 5);
  CHECK(c.yes_similar == 2);
  CHECK(c.no_other == 4);
  CHECK(c.similar[4][0]);
  CHECK(c.similar[0][4]);
  CHECK_FALSE(c.similar[3][4]);
  const auto d = SimilarityRewardConfig::parse(c.to_json(labels), labels);
  CHECK(d.similar == c.similar);
  CHECK(d.yes_same == 5);
  CHECK_THROWS_WITH_AS(SimilarityRewardConfig::parse(R"({"similar": [["joy_hope", "elation"]]})", labels, "r.json"),
                       doctest::Contains("r.json"), std::runtime_error);
  CHECK_THROWS_AS(SimilarityRewardConfig::parse("{", labels), std::runtime_error);
  CHECK_THROWS_AS(SimilarityRewardConfig::parse(R"({"similar": [["joy_hope", "Joy/Hope"]]})", labels), std::runtime_error);
}

TEST_CASE("proxy reward terms by hand") {
  const auto sim = SimilarityRewardConfig::paper_default();
  auto probs = floats({0.1f, 0.1f, 0.1f, 0.4f, 0.2f, 0.1f}, {1, 6});
  auto label = longs({3}, {1});
  const auto R = proxy_rewards(longs({3, 4, 0}, {1, 3}), label, probs, sim, {});
  const double lnK = std::log(6.0);
  const double r3 = 1 + 0.02 * 0.2 + 0.3 + 0.6 * (-0.4 * std::log(0.4) / lnK);
  const double r4 = 0 + 0.02 * -0.2 + 0.3 + 0.6 * (-0.2 * std::log(0.2) / lnK);
  const double r0 = 0 + 0.02 * -0.3 + 0.0 + 0.6 * (-0.1 * std::log(0.1) / lnK);
  CHECK(R[0][0].item<double>() == doctest::Approx(r3).epsilon(1e-5));
  CHECK(R[0][1].item<double>() == doctest::Approx(r4).epsilon(1e-5));
  CHECK(R[0][2].item<double>() == doctest::Approx(r0).epsilon(1e-5));

  // Each term alone depends on the candidate's class, so each alone changes the advantages.
  auto cand = longs({3, 4, 0, 1}, {1, 4});
  for (int term = 0; term < 4; ++term) {
    ProxyRewardOptions o{0, 0, 0, 0};
    (term == 0 ? o.agreement_weight : term == 1 ? o.margin_weight : term == 2 ? o.consistency_weight : o.entropy_weight) = 1;
    const auto adv = group_advantages(proxy_rewards(cand, label, probs, sim, o));
    CAPTURE(term);
    CHECK(adv.values.abs().max().item<double>() > 0.1);
    CHECK(adv.zero_std_groups == 0);
  }
}

TEST_CASE("group advantages: sample std (n - 1), eps 1e-4, three scalings, zero-std groups") {
  auto R = floats({3, 2, 0, 3, 2, 2, 2, 2}, {2, 4});
  const auto g = group_advantages(R, AdvantageScaling::kGroup);
  const double s = std::sqrt(2.0) + 1e-4;  // deviations 1, 0, -2, 1: variance 6 / 3
  CHECK(max_abs_diff(g.values[0], floats({float(1 / s), 0, float(-2 / s), float(1 / s)}, {4})) <= 1e-6);
  CHECK(at::equal(g.values[1], at::zeros({4})));
  CHECK(g.zero_std_groups == 1);

  const auto b = group_advantages(R, AdvantageScaling::kBatch);
  const double sb = std::sqrt(6.0 / 7.0) + 1e-4;  // over all eight values: mean 2, squares sum 6
  CHECK(max_abs_diff(b.values[0], floats({float(1 / sb), 0, float(-2 / sb), float(1 / sb)}, {4})) <= 1e-6);
  const auto n = group_advantages(R, AdvantageScaling::kNone);
  CHECK(at::equal(n.values[0], floats({1, 0, -2, 1}, {4})));
  CHECK(group_advantages(floats({1, 5}, {2, 1})).zero_std_groups == 2);  // G = 1
}

TEST_CASE("clipped surrogate, exact and k3 KL, total loss by hand") {
  auto logp = at::log(floats({0.7f, 0.1f, 0.2f}, {1, 3}));
  auto logp_old = at::log(floats({0.5f, 0.2f}, {1, 2}));  // of candidates 0 and 1
  auto logp_ref = at::log(floats({0.4f, 0.4f, 0.2f}, {1, 3}));
  auto cand = longs({0, 1}, {1, 2});
  auto adv = floats({1, -1}, {1, 2});
  LossOptions o;  // eps 0.2, beta 0.04
  const auto t = grpo_loss(logp, logp_old, cand, adv, logp_ref, o);
  // r = 1.4 (A = 1): min(1.4, 1.2) = 1.2; r = 0.5 (A = -1): min(-0.5, -0.8) = -0.8.
  CHECK(t.surrogate.item<double>() == doctest::Approx(0.2).epsilon(1e-5));
  CHECK(t.clip_fraction == doctest::Approx(1.0));
  const double kl = 0.7 * std::log(0.7 / 0.4) + 0.1 * std::log(0.1 / 0.4);
  CHECK(t.kl.item<double>() == doctest::Approx(kl).epsilon(1e-5));
  CHECK(t.kl_max == doctest::Approx(kl).epsilon(1e-5));
  CHECK(t.loss.item<double>() == doctest::Approx(-0.2 + 0.04 * kl).epsilon(1e-5));
  CHECK(t.entropy == doctest::Approx(-(0.7 * std::log(0.7) + 0.1 * std::log(0.1) + 0.2 * std::log(0.2))).epsilon(1e-5));

  o.kl = KlMode::kK3;
  const auto k = grpo_loss(logp, logp_old, cand, adv, logp_ref, o);
  const double x0 = std::log(0.4 / 0.7), x1 = std::log(0.4 / 0.1);
  CHECK(k.kl.item<double>() == doctest::Approx(((std::exp(x0) - x0 - 1) + (std::exp(x1) - x1 - 1)) / 2).epsilon(1e-5));
  // The k3 exponent is clamped: no overflow for a huge log-ratio.
  CHECK(std::isfinite(k3_kl(floats({-200}, {1}), floats({0}, {1})).item<double>()));

  // Unclipped when the ratio stays inside [0.8, 1.2].
  const auto u = grpo_loss(logp, at::log(floats({0.65f, 0.11f}, {1, 2})), cand, adv, logp_ref, LossOptions{});
  CHECK(u.clip_fraction == 0.0);
  CHECK(u.surrogate.item<double>() == doctest::Approx((0.7 / 0.65 - 0.1 / 0.11) / 2).epsilon(1e-5));
}

TEST_CASE("all-classes surrogate by hand") {
  auto logp = at::log(floats({0.7f, 0.1f, 0.2f}, {1, 3}));
  auto logp_old = at::log(floats({0.5f, 0.2f, 0.3f}, {1, 3}));
  auto R = floats({3, 0, 2}, {1, 3});
  const auto t = grpo_loss_all_classes(logp, logp_old, R, logp, LossOptions{});
  const double p[3] = {0.5, 0.2, 0.3}, q[3] = {0.7, 0.1, 0.2}, r[3] = {3, 0, 2};
  double mean = 0, var = 0, expect = 0;
  for (int c = 0; c < 3; ++c) mean += p[c] * r[c];
  for (int c = 0; c < 3; ++c) var += p[c] * (r[c] - mean) * (r[c] - mean);
  for (int c = 0; c < 3; ++c) {
    const double a = (r[c] - mean) / (std::sqrt(var) + 1e-4), ratio = q[c] / p[c];
    expect += p[c] * std::min(ratio * a, std::clamp(ratio, 0.8, 1.2) * a);
  }
  CHECK(t.surrogate.item<double>() == doctest::Approx(expect).epsilon(1e-5));
  CHECK(t.kl.item<double>() == doctest::Approx(0.0).epsilon(1e-7));  // reference == policy here
}

TEST_CASE("all-classes surrogate by hand: batch and no advantage scaling") {
  // Two inputs: the batch scaling divides both by one pooled std, none by nothing.
  auto logp = at::log(floats({0.7f, 0.1f, 0.2f, 0.2f, 0.5f, 0.3f}, {2, 3}));
  auto logp_old = at::log(floats({0.5f, 0.2f, 0.3f, 0.25f, 0.45f, 0.3f}, {2, 3}));
  auto R = floats({3, 0, 2, 1, 3, 0}, {2, 3});
  const double p[2][3] = {{0.5, 0.2, 0.3}, {0.25, 0.45, 0.3}}, q[2][3] = {{0.7, 0.1, 0.2}, {0.2, 0.5, 0.3}};
  const double r[2][3] = {{3, 0, 2}, {1, 3, 0}};
  double mean[2] = {0, 0}, var[2] = {0, 0};
  for (int b = 0; b < 2; ++b) {
    for (int c = 0; c < 3; ++c) mean[b] += p[b][c] * r[b][c];
    for (int c = 0; c < 3; ++c) var[b] += p[b][c] * (r[b][c] - mean[b]) * (r[b][c] - mean[b]);
  }
  const double pooled = std::sqrt((var[0] + var[1]) / 2);
  for (const auto scaling : {AdvantageScaling::kBatch, AdvantageScaling::kNone}) {
    CAPTURE(static_cast<int>(scaling));
    double expect = 0;
    for (int b = 0; b < 2; ++b)
      for (int c = 0; c < 3; ++c) {
        const double centred = r[b][c] - mean[b];
        const double a = scaling == AdvantageScaling::kNone ? centred : centred / (pooled + 1e-4);
        const double ratio = q[b][c] / p[b][c];
        expect += p[b][c] * std::min(ratio * a, std::clamp(ratio, 0.8, 1.2) * a) / 2;
      }
    const auto t = grpo_loss_all_classes(logp, logp_old, R, logp, LossOptions{}, scaling);
    CHECK(t.surrogate.item<double>() == doctest::Approx(expect).epsilon(1e-5));
  }
}

TEST_CASE("the loss gradient moves probability toward the positive-advantage candidate") {
  auto logits = floats({0.2f, -0.1f, 0.3f, 0.0f}, {1, 4}).requires_grad_(true);
  auto logp0 = at::log_softmax(logits, -1).detach();
  auto cand = longs({1, 2}, {1, 2});
  auto adv = floats({1, -1}, {1, 2});
  auto terms = grpo_loss(at::log_softmax(logits, -1), logp0.gather(1, cand), cand, adv, logp0, LossOptions{});
  terms.loss.backward();
  at::NoGradGuard no_grad;
  auto after = at::softmax(logits - 0.5 * logits.grad(), -1);
  auto before = logp0.exp();
  CHECK(after[0][1].item<float>() > before[0][1].item<float>());
  CHECK(after[0][2].item<float>() < before[0][2].item<float>());
}

TEST_CASE("group sampler: reproducible, log-probabilities, without replacement, display rules") {
  auto logits = floats({2.0f, 0.5f, -1.0f, 0.0f, 0.1f, 0.2f, 0.3f, 0.4f}, {2, 4});
  SamplerOptions o;
  o.group_size = 8;
  auto g1 = at::make_generator<at::CPUGeneratorImpl>(42), g2 = at::make_generator<at::CPUGeneratorImpl>(42);
  const auto a = sample_groups(logits, o, g1), b = sample_groups(logits, o, g2);
  CHECK(at::equal(a.candidates, b.candidates));
  CHECK(at::equal(a.displayed, b.displayed));
  CHECK(a.candidates.sizes() == at::IntArrayRef({2, 8}));
  CHECK(max_abs_diff(a.logp, at::log_softmax(logits, -1).gather(1, a.candidates)) <= 1e-6);
  CHECK(at::equal(a.displayed_class, a.candidates.gather(1, a.displayed.unsqueeze(1)).squeeze(1)));

  o.group_size = 4;
  o.with_replacement = false;
  auto g3 = at::make_generator<at::CPUGeneratorImpl>(1);
  const auto w = sample_groups(logits, o, g3);
  for (int row = 0; row < 2; ++row) CHECK(std::get<0>(at::_unique(w.candidates[row])).numel() == 4);
  o.group_size = 5;
  CHECK_THROWS_AS(sample_groups(logits, o, g3), std::invalid_argument);

  o.group_size = 3;
  o.with_replacement = true;
  o.display = DisplayRule::kMostProbable;
  const auto m = sample_groups(logits, o, g3);
  CHECK(at::equal(m.displayed, m.logp.argmax(1)));

  o.temperature = 2.0;
  const auto t = sample_groups(logits, o, g3);
  CHECK(max_abs_diff(t.log_probs, at::log_softmax(logits / 2.0, -1)) <= 1e-6);
  o.temperature = 0;
  CHECK_THROWS_AS(sample_groups(logits, o, g3), std::invalid_argument);
}

TEST_CASE("reward config JSON: unknown keys and wrong types are errors naming the file") {
  const auto labels = data::LabelSet::paper_default();
  CHECK_THROWS_WITH_AS(SimilarityRewardConfig::parse(R"({"yse": {"same": 3}})", labels, "r.json"),
                       doctest::Contains("r.json: unknown key 'yse'"), std::runtime_error);
  CHECK_THROWS_WITH_AS(SimilarityRewardConfig::parse(R"({"yes": {"similr": 2}})", labels, "r.json"),
                       doctest::Contains("unknown key 'similr'"), std::runtime_error);
  CHECK_THROWS_WITH_AS(SimilarityRewardConfig::parse(R"({"yes": [3, 2, 0]})", labels, "r.json"),
                       doctest::Contains("must be an object"), std::runtime_error);
  CHECK_THROWS_WITH_AS(SimilarityRewardConfig::parse(R"({"no": {"same": "three"}})", labels, "r.json"),
                       doctest::Contains("must be a number"), std::runtime_error);
}
