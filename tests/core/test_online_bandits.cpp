// The linear contextual bandits (peers of the online learner): LinUCB's closed form on a
// hand-computed case, Thompson sampling learning a context-dependent best arm, bad inputs.

#include <grpo/online/bandits.hpp>

#include <doctest/doctest.h>

#include <cmath>

using grpo::online::LinUcb;
using grpo::online::LogisticThompson;

TEST_CASE("bandits: LinUCB's estimate and bonus are the ridge regression's closed form") {
  // One arm, 2 features, ridge 1: after x1 = (1, 0) with reward 1 (offset 0.25) and x2 = (1, 1)
  // with reward 0 (offset 0.25): A = [[3, 1], [1, 2]], b = 0.75 (1, 0) - 0.25 (1, 1) = (0.5, -0.25),
  // A^-1 = [[2, -1], [-1, 3]] / 5, theta = A^-1 b = (1.25, -1.25) / 5 = (0.25, -0.25).
  LinUcb ucb(1, 2, {/*alpha=*/2.0, /*ridge=*/1.0});
  ucb.update({1, 0}, 0, 1.0, 0.25);
  ucb.update({1, 1}, 0, 0.0, 0.25);
  const auto theta = ucb.theta(0);
  CHECK(theta[0] == doctest::Approx(0.25));
  CHECK(theta[1] == doctest::Approx(-0.25));
  // Score at x = (0, 1) with offset 0.1: 0.1 + theta . x + 2 sqrt(x^T A^-1 x) = 0.1 - 0.25 + 2 sqrt(3 / 5).
  CHECK(ucb.scores({0, 1}, {0.1})[0] == doctest::Approx(0.1 - 0.25 + 2 * std::sqrt(0.6)));
}

TEST_CASE("bandits: LinUCB prefers the larger offset until answers say otherwise") {
  LinUcb ucb(2, 1, {0.0, 1.0});
  CHECK(ucb.choose({1}, {0.2, 0.6}) == 1);
  for (int i = 0; i < 20; ++i) ucb.update({1}, 1, 0.0, 0.6);  // arm 1 always refused
  CHECK(ucb.choose({1}, {0.2, 0.6}) == 0);
}

TEST_CASE("bandits: Thompson sampling learns which arm the context wants, from one answer a turn") {
  // Arm 0 is right when x0 > 0, arm 1 otherwise; the offsets mislead (they prefer arm 1 always).
  LogisticThompson ts(2, 2, {/*prior_precision=*/1.0, /*scale=*/1.0, /*newton_steps=*/5});
  std::uint64_t rng = 3, ctx = 11;
  int right_late = 0;
  for (int t = 0; t < 400; ++t) {
    const double u = (static_cast<double>(ctx = ctx * 6364136223846793005ULL + 1442695040888963407ULL) /
                      18446744073709551616.0) * 2 - 1;
    const std::vector<double> x{u, 1.0};
    const std::vector<double> offsets{-0.5, 0.5};
    const int arm = ts.choose(x, offsets, rng);
    const bool right = (arm == 0) == (u > 0);
    if (t >= 300) right_late += right;
    ts.update(x, arm, right, offsets[static_cast<std::size_t>(arm)]);
  }
  CHECK(right_late >= 90);
  CHECK(ts.probability({0.8, 1.0}, 0, -0.5) > 0.5);
  CHECK(ts.probability({-0.8, 1.0}, 0, -0.5) < 0.5);
}

TEST_CASE("bandits: bad inputs are refused with what is wrong") {
  LinUcb ucb(3, 2, {});
  CHECK_THROWS_WITH_AS(ucb.update({1, 2, 3}, 0, 1.0, 0.0), "bandit: features have 3 values, expected 2", std::invalid_argument);
  CHECK_THROWS_WITH_AS(ucb.update({1, 2}, 3, 1.0, 0.0), "bandit: arm 3 out of range", std::invalid_argument);
  CHECK_THROWS_WITH_AS(ucb.choose({1, 2}, {0.0}), "bandit: expected 3 offsets", std::invalid_argument);
  CHECK_THROWS_AS(LinUcb(3, 2, {1.0, 0.0}), std::invalid_argument);
  CHECK_THROWS_AS(LogisticThompson(0, 2, {}), std::invalid_argument);
}
