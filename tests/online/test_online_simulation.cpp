// grpo simulate's engine on the shared model: a tutor whose taste differs from the synthetic labels
// is learned; the same run without adaptation stays where it started.

#include "online/online_test_util.hpp"

#include <grpo/online/simulation.hpp>

#include <doctest/doctest.h>

using grpo::test::TempDir;

TEST_CASE("simulate: adaptation beats the same classifier without it by at least 15 points in the last bin") {
  TempDir tmp;
  const auto tutors = grpo::test::source_dir() / "datasets" / "tutors";
  grpo::online::SimulationOptions sim;
  sim.online = grpo::test::model_options(tmp / "state");
  sim.online.sync_updates = true;
  sim.tutor_path = (tutors / "different-taste.json").string();
  sim.data_path = (grpo::test::test_model_dir() / "data" / "grpo.jsonl").string();
  sim.turns = 150;
  sim.sessions = 2;
  sim.seed = 3;
  const auto adapted = grpo::online::simulate(sim);

  auto baseline_options = sim;
  baseline_options.online.state_dir.clear();
  baseline_options.online.no_update = true;
  baseline_options.online.log_path = (tmp / "baseline.jsonl").string();
  const auto baseline = grpo::online::simulate(baseline_options);

  REQUIRE(adapted.outcomes.size() == 300);
  REQUIRE(baseline.outcomes.size() == 300);
  REQUIRE(adapted.sessions.size() == 2);
  CHECK(adapted.sessions[1].session == 2);
  CHECK(adapted.sessions[1].updates > 10);
  CHECK(baseline.sessions[1].updates == 0);
  // The same dialogue in both runs.
  for (std::size_t i = 0; i < 300; i += 25) CHECK(adapted.outcomes[i].id == baseline.outcomes[i].id);
  const double last = adapted.approval(250, 300), last_baseline = baseline.approval(250, 300);
  MESSAGE("last 50 turns: approval " << last << " with adaptation, " << last_baseline << " without; first 50: "
                                     << adapted.approval(0, 50) << " / " << baseline.approval(0, 50));
  CHECK(last >= last_baseline + 0.15);

  // The log has one tutor record per turn, with the truth and the answer.
  const auto log = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");
  const auto tutor = grpo::test::of_type(log, "tutor");
  REQUIRE(tutor.size() == 300);
  CHECK(tutor[0].contains("truth"));
  CHECK(tutor[0].contains("accepted"));
  CHECK(grpo::test::of_type(log, "session").size() == 2);
  CHECK(grpo::test::of_type(grpo::test::read_jsonl(tmp / "baseline.jsonl"), "turn").size() == 300);
}

TEST_CASE("simulate: a natural tutor over the natural kit's dev split; every trained turn carries a gradient") {
  TempDir tmp;
  const auto natural = grpo::test::source_dir() / "datasets" / "natural";
  grpo::online::SimulationOptions sim;
  sim.online = grpo::test::model_options(tmp / "state");  // the default learner
  sim.online.sync_updates = true;
  sim.tutor_path = (natural / "tutors" / "gentle.json").string();
  sim.data_path = (natural / "dev.jsonl").string();
  sim.turns = 60;
  sim.seed = 11;
  const auto result = grpo::online::simulate(sim);
  REQUIRE(result.outcomes.size() == 60);
  // The order is dialogue_order's, and the tutor's 20% silence shows.
  const auto order = grpo::online::dialogue_order(66, 11);
  for (std::size_t t = 0; t < 60; ++t) CHECK(result.outcomes[t].record == order[t]);
  CHECK(result.sessions[0].silent >= 5);
  CHECK(result.sessions[0].silent <= 20);

  const auto updates = grpo::test::of_type(grpo::test::read_jsonl(tmp / "state" / "log.jsonl"), "update");
  REQUIRE(updates.size() >= 4);
  CHECK(updates[0].at("replayed") == 0);
  for (std::size_t i = 1; i < updates.size(); ++i) CHECK(updates[i].at("replayed").get<int>() > 0);
  for (const auto& u : updates)  // distinct candidates, all-classes objective: no zero-variance group
    CHECK(u.at("gradient_turns").get<int>() == u.at("batch").get<int>() + u.at("replayed").get<int>());
}
