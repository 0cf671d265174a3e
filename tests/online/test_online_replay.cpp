// The learner's gradient from every answer: distinct candidates, replay of earlier answered turns
// (bounded, deterministic, rebuilt from the log when a state is reopened), and what updates report.

#include "online/online_test_util.hpp"

#include <doctest/doctest.h>

#include <set>

using grpo::test::TempDir;
using nlohmann::json;

namespace {

// Decides and answers `turns` synthetic turns (approving every second one); returns the updates.
std::vector<grpo::online::UpdateReport> drive(grpo::online::EmotionManager& manager, int turns, int offset = 0) {
  std::vector<grpo::online::UpdateReport> updates;
  manager.on_update([&](const grpo::online::UpdateReport& r) { updates.push_back(r); });
  const auto records = grpo::test::split_records("grpo");
  for (int t = 0; t < turns; ++t) {
    const auto& r = records[static_cast<std::size_t>(offset + t) % records.size()];
    const auto d = manager.decide(r.at("human").get<std::string>(), r.at("robot").get<std::string>());
    manager.feedback(d.id, t % 2 == 0);
  }
  manager.on_update({});
  return updates;
}

}  // namespace

TEST_CASE("online: distinct candidates are G different classes; more than the classes is refused") {
  TempDir tmp;
  auto options = grpo::test::model_options(tmp / "state");
  options.candidates = grpo::rl::CandidateDraw::kDistinct;
  options.no_update = true;
  options.state_dir.clear();
  grpo::online::EmotionManager manager(options);
  const auto records = grpo::test::split_records("test");
  for (int t = 0; t < 20; ++t) {
    const auto& r = records[static_cast<std::size_t>(t)];
    const auto d = manager.decide(r.at("human").get<std::string>(), r.at("robot").get<std::string>());
    CHECK(std::set<int>(d.candidate_ids.begin(), d.candidate_ids.end()).size() == d.candidate_ids.size());
  }
  options.group_size = 7;
  CHECK_THROWS_WITH_AS(grpo::online::EmotionManager{options},
                       "online: distinct candidates need a group size of at most 6 (the classes), got 7",
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(grpo::rl::parse_candidate_draw("unique"),
                       "unknown candidates 'unique' (expected sampled or distinct)", std::invalid_argument);
}

TEST_CASE("online: replay adds earlier answered turns to each update, bounded by the memory") {
  TempDir tmp;
  auto options = grpo::test::model_options(tmp / "state");
  options.sync_updates = true;
  options.batch_turns = 2;
  options.replay_turns = 3;
  options.replay_memory = 4;
  options.objective = grpo::rl::GrpoObjective::kAllClasses;
  options.candidates = grpo::rl::CandidateDraw::kDistinct;
  std::vector<grpo::online::UpdateReport> first;
  {
    grpo::online::EmotionManager manager(options);
    first = drive(manager, 10);
    manager.finish();
  }
  REQUIRE(first.size() == 5);
  // Memory before each update: 0, 2, 4, 4, 4 turns; replayed: min(3, memory).
  const std::vector<std::int64_t> expected{0, 2, 3, 3, 3};
  for (std::size_t i = 0; i < first.size(); ++i) {
    CAPTURE(i);
    CHECK_FALSE(first[i].discarded);
    CHECK(first[i].batch == 2);
    CHECK(first[i].replayed == expected[i]);
    // Distinct candidates under the all-classes objective: every answer scores the classes apart.
    CHECK(first[i].gradient_turns == first[i].batch + first[i].replayed);
  }
  // The log says so too (grpo report reads it).
  std::vector<std::int64_t> logged;
  for (const auto& u : grpo::test::of_type(grpo::test::read_jsonl(tmp / "state" / "log.jsonl"), "update"))
    logged.push_back(u.at("replayed").get<std::int64_t>());
  CHECK(logged == expected);

  // A new session rebuilds the memory from the log: its first update already replays.
  grpo::online::EmotionManager again(options);
  bool noted = false;
  for (const auto& n : again.open_report().notes) noted = noted || n == "4 applied turn(s) rebuilt from the log for replay";
  CHECK(noted);
  const auto second = drive(again, 2, 10);
  REQUIRE(second.size() == 1);
  CHECK(second[0].replayed == 3);
}

TEST_CASE("online: a replaying run is reproducible, and differs from one without replay") {
  auto run = [](int replay) {
    TempDir tmp;
    auto options = grpo::test::model_options(tmp / "state");
    options.sync_updates = true;
    options.batch_turns = 4;
    options.replay_turns = replay;
    grpo::online::EmotionManager manager(options);
    std::vector<double> losses;
    for (const auto& u : drive(manager, 16)) losses.push_back(u.loss);
    return losses;
  };
  const auto a = run(4), b = run(4), none = run(0);
  CHECK(a == b);
  REQUIRE(a.size() == 4);
  CHECK(a[0] == none[0]);  // nothing to replay at the first update
  CHECK(a[3] != none[3]);
}
