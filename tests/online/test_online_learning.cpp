// Online adaptation at the default settings: a scripted tutor whose taste differs from the synthetic
// labels for one kind of utterance teaches the policy within ten updates, without unbounded drift.

#include "online/online_test_util.hpp"

#include <grpo/data/labels.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <random>

using grpo::test::TempDir;
using nlohmann::json;

namespace {

int argmax(const std::vector<double>& p) {
  return static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin());
}

}  // namespace

TEST_CASE("online: a tutor who calls Joy/Hope turns Interest/Desire is learned within 10 updates") {
  TempDir tmp;
  auto options = grpo::test::model_options(tmp / "state");
  options.sync_updates = true;  // reproducible: each update runs before the next decision
  grpo::online::EmotionManager manager(options);
  const auto labels = grpo::data::LabelSet::paper_default();
  const int kind = labels.index_of("joy_hope");
  const int wanted = labels.index_of("interest_desire");
  REQUIRE(manager.labels()[static_cast<std::size_t>(wanted)] == "Interest/Desire");

  // Dialogue: utterances of the kind from the grpo split. Held out: those of the sft and test splits,
  // and the other kinds there (which the tutor never talks about).
  std::vector<json> of_kind, held_kind, held_others;
  for (const auto& r : grpo::test::split_records("grpo"))
    if (labels.index_of(r.at("emotion").get<std::string>()) == kind) of_kind.push_back(r);
  for (const char* split : {"sft", "test"})
    for (const auto& r : grpo::test::split_records(split))
      (labels.index_of(r.at("emotion").get<std::string>()) == kind ? held_kind : held_others).push_back(r);
  REQUIRE(held_kind.size() >= 20);
  held_others.resize(std::min<std::size_t>(held_others.size(), 120));

  auto share = [&](const std::vector<json>& records, bool of_kind_records) {
    int hits = 0;
    for (const auto& r : records) {
      const auto p = manager.probabilities(r.at("human").get<std::string>(), r.at("robot").get<std::string>());
      const int expected = of_kind_records ? wanted : labels.index_of(r.at("emotion").get<std::string>());
      hits += argmax(p) == expected;
    }
    return static_cast<double>(hits) / static_cast<double>(records.size());
  };
  const double before = share(held_kind, true);
  const double others_before = share(held_others, false);
  CHECK(before < 0.2);  // the SFT model says Joy/Hope for these

  std::vector<grpo::online::UpdateReport> updates;
  manager.on_update([&](const grpo::online::UpdateReport& r) { updates.push_back(r); });
  std::mt19937 rng(7);
  double reached = 0, others_at_reached = 0;
  std::size_t reached_at = 0;
  while (updates.size() < 10 && reached_at == 0) {
    const auto& r = of_kind[rng() % of_kind.size()];
    const auto d = manager.decide(r.at("human").get<std::string>(), r.at("robot").get<std::string>());
    const int accepted = wanted;  // whatever the synthetic label says
    const auto before_updates = updates.size();
    manager.feedback(d.id, d.emotion_index == accepted);
    if (updates.size() > before_updates) {
      const auto& u = updates.back();
      INFO("update " << u.step << " kl " << u.kl << " loss " << u.loss);
      CHECK_FALSE(u.discarded);
      CHECK(u.kl < 3.0);  // bounded drift from the reference
      const double now = share(held_kind, true);
      MESSAGE("update " << u.step << ": held-out " << now << " (KL " << u.kl << ", clip " << u.clip_frac << ")");
      if (now >= 0.8) {
        reached = now;
        reached_at = updates.size();
        others_at_reached = share(held_others, false);
      }
    }
  }
  MESSAGE("held-out share of Interest/Desire: " << before << " -> " << reached << " after " << reached_at
          << " updates; other kinds keep their label: " << others_before << " -> " << others_at_reached);
  REQUIRE(reached_at > 0);
  CHECK(reached_at <= 10);
  CHECK(reached >= 0.8);
  // What the tutor never talked about is not wiped out (the KL penalty at work); the sweep in
  // docs/online.md saw 0.53 to 0.83 of the other kinds keep their label at this point.
  CHECK(others_at_reached >= 0.4);
  const auto s = manager.finish();
  CHECK(s.updates == static_cast<std::int64_t>(reached_at));
}
