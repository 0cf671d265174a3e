// The simulated tutor model: parsing, rules, and noise rates over many seeded turns.

#include "test_util.hpp"

#include <grpo/online/tutor.hpp>

#include <doctest/doctest.h>

#include <cmath>

using grpo::online::TutorModel;

namespace {

grpo::data::DialogueRecord record(const std::string& human, const std::string& robot, int emotion,
                                  const std::string& topic = "") {
  grpo::data::DialogueRecord r;
  r.id = "r";
  r.human = human;
  r.robot = robot;
  r.emotion = emotion;
  r.topic = topic;
  return r;
}

const auto kLabels = grpo::data::LabelSet::paper_default();
const int kAnger = kLabels.index_of("anger_frustration"), kFear = kLabels.index_of("disgust_surprise_alarm_fear"),
          kInterest = kLabels.index_of("interest_desire"), kJoy = kLabels.index_of("joy_hope");

}  // namespace

TEST_CASE("tutor: the first matching rule decides, otherwise the label") {
  const auto t = TutorModel::parse(R"({"version": 1, "name": "t", "rules": [
      {"when": {"keywords": ["Thunder"]}, "accept": ["Disgust/Surprise/Fear"]},
      {"when": {"topic": "Animals", "label": "joy_hope"}, "accept": ["interest_desire", "Joy/Hope"]},
      {"when": {"utterances": ["  Bath time! "]}, "accept": ["joy_hope"]}],
      "otherwise": "label"})", kLabels);
  CHECK(t.name() == "t");
  CHECK(t.accepted(record("I hear THUNDER outside", "Oh!", kJoy)) == std::vector<int>{kFear});
  CHECK(t.accepted(record("thunderous applause", "Yay", kJoy)) == std::vector<int>{kJoy});  // whole words only
  CHECK(t.accepted(record("A cat!", "Cute!", kJoy, "animals")) == std::vector<int>{kInterest, kJoy});
  CHECK(t.accepted(record("A cat!", "Cute!", kAnger, "animals")) == std::vector<int>{kAnger});  // both conditions
  CHECK(t.accepted(record("bath time!", "", kAnger)) == std::vector<int>{kJoy});
  CHECK(t.accepted(record("Hello", "Hi", kAnger)) == std::vector<int>{kAnger});
  std::uint64_t rng = 1;
  const auto a = t.react(record("Hello", "Hi", kAnger), kAnger, rng);
  CHECK(a.truth);
  CHECK(a.approved);
  CHECK_FALSE(a.silent);
  CHECK(a.late_by == 0);
  CHECK_FALSE(t.react(record("Hello", "Hi", kAnger), kJoy, rng).approved);

  const auto fixed = TutorModel::parse(R"({"version": 1, "otherwise": ["joy_hope", "interest_desire"]})", kLabels);
  CHECK(fixed.accepted(record("x", "y", -1)) == std::vector<int>{kInterest, kJoy});
}

TEST_CASE("tutor: noise rates hold over many seeded turns") {
  const auto t = TutorModel::parse(
      R"({"version": 1, "noise": {"flip": 0.1, "silence": 0.2, "late": 0.3, "late_by": [2, 5]}})", kLabels);
  std::uint64_t rng = 42;
  const int n = 20000;
  int silent = 0, answered = 0, flipped = 0, late = 0, wrong = 0;
  int by_min = 100, by_max = 0;
  for (int i = 0; i < n; ++i) {
    const auto a = t.react(record("x", "y", kJoy), i % 3 == 0 ? kJoy : kAnger, rng);
    if (a.silent) {
      ++silent;
      CHECK(a.late_by == 0);
      continue;
    }
    ++answered;
    flipped += a.flipped;
    wrong += a.approved != a.truth;
    if (a.late_by > 0) {
      ++late;
      by_min = std::min(by_min, a.late_by);
      by_max = std::max(by_max, a.late_by);
    }
  }
  CHECK(std::abs(silent / double(n) - 0.2) < 0.01);
  CHECK(std::abs(flipped / double(answered) - 0.1) < 0.01);
  CHECK(wrong == flipped);
  CHECK(std::abs(late / double(answered) - 0.3) < 0.015);
  CHECK(by_min == 2);
  CHECK(by_max == 5);
  // The same seed gives the same answers.
  std::uint64_t r1 = 9, r2 = 9;
  for (int i = 0; i < 100; ++i) CHECK(t.react(record("x", "y", kJoy), kJoy, r1).silent == t.react(record("x", "y", kJoy), kJoy, r2).silent);
}

TEST_CASE("tutor: bad files are one-line errors that say where") {
  auto err = [](const std::string& json) {
    return grpo::test::error_of([&] { TutorModel::parse(json, kLabels, "t.json"); });
  };
  CHECK(err("{").find("t.json: not a valid JSON object") == 0);
  CHECK(err(R"({"name": "x"})").find("\"version\": 1 is required") != std::string::npos);
  CHECK(err(R"({"version": 1, "rulez": []})").find("unknown key 'rulez'") != std::string::npos);
  CHECK(err(R"({"version": 1, "rules": [{"when": {"label": "neutral"}, "accept": ["joy"]}]})").find("t.json: rules[0].when") == 0);
  CHECK(err(R"({"version": 1, "rules": [{"when": {}, "accept": ["joy"]}]})").find("non-empty \"when\"") != std::string::npos);
  CHECK(err(R"({"version": 1, "rules": [{"when": {"topic": "x"}, "accept": []}]})").find("rules[0].accept must be a non-empty list") != std::string::npos);
  CHECK(err(R"({"version": 1, "noise": {"flip": 1.5}})").find("noise.flip must be in [0, 1]") != std::string::npos);
  CHECK(err(R"({"version": 1, "noise": {"late_by": [3, 1]}})").find("late_by must be [min, max]") != std::string::npos);
  for (const char* f : {"consistent.json", "noisy.json", "different-taste.json"}) {
    CAPTURE(f);
    const auto path = (grpo::test::source_dir() / "datasets" / "tutors" / f).string();
    CHECK_NOTHROW(TutorModel::load(path, kLabels));
  }
}
