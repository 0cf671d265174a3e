// Emotion label sets: the paper's six clusters, lookup by any spelling, labels.json round trips
// and errors.

#include "test_util.hpp"

#include <grpo/data/labels.hpp>

#include <doctest/doctest.h>

#include <functional>
#include <stdexcept>
#include <string>

using grpo::data::Label;
using grpo::data::LabelSet;
using grpo::test::TempDir;

namespace {

using grpo::test::error_of;

}  // namespace

TEST_SUITE("data") {

TEST_CASE("data labels: the paper default has the six clusters in EMRO's order") {
  const auto labels = LabelSet::paper_default();
  REQUIRE(labels.size() == 6);
  const char* names[] = {"anger_frustration", "confusion_sorrow_boredom", "disgust_surprise_alarm_fear",
                         "interest_desire",   "joy_hope",                 "understanding_gratitude_relief"};
  const char* displays[] = {"Anger/Frustration", "Confusion/Sorrow/Boredom", "Disgust/Surprise/Fear",
                            "Interest/Desire",   "Joy/Hope",                 "Understanding/Gratitude"};
  for (std::size_t i = 0; i < 6; ++i) {
    CHECK(labels.name(i) == names[i]);
    CHECK(labels.display(i) == displays[i]);
    CHECK(labels.index_of(names[i]) == static_cast<int>(i));
    CHECK(labels.index_of(displays[i]) == static_cast<int>(i));
  }
  CHECK_THROWS_AS(labels.name(6), std::out_of_range);
  CHECK_THROWS_AS(labels.display(99), std::out_of_range);
}

TEST_CASE("data labels: lookup ignores case and surrounding whitespace and accepts the aliases") {
  const auto labels = LabelSet::paper_default();
  CHECK(labels.index_of("JOY_HOPE") == 4);
  CHECK(labels.index_of("  joy/hope\t") == 4);
  CHECK(labels.index_of("Anger/frustration") == 0);
  CHECK(labels.index_of("disgust_surprise_fear") == 2);
  CHECK(labels.index_of("Disgust_Surprise_Alarm_Fear") == 2);
  CHECK(labels.index_of("understanding_gratitude") == 5);
  CHECK(labels.index_of(" UNDERSTANDING_GRATITUDE_RELIEF ") == 5);
  CHECK(labels.index_of("understanding/gratitude") == 5);
  CHECK_FALSE(labels.find("joy hope").has_value());
  CHECK_FALSE(labels.find("").has_value());
}

TEST_CASE("data labels: an unknown label names itself and lists the valid ones") {
  const auto labels = LabelSet::paper_default();
  CHECK_THROWS_AS(labels.index_of("neutral"), std::invalid_argument);
  const std::string msg = error_of([&] { labels.index_of("neutral"); });
  CHECK(msg.find("'neutral'") != std::string::npos);
  CHECK(msg.find("anger_frustration") != std::string::npos);
  CHECK(msg.find("Joy/Hope") != std::string::npos);
  CHECK(msg.find("understanding_gratitude_relief") != std::string::npos);
  CHECK_THROWS_AS(LabelSet().index_of("joy_hope"), std::invalid_argument);
}

TEST_CASE("data labels: labels.json round trip, in memory and through a file") {
  const auto labels = LabelSet::paper_default();
  const std::string text = labels.to_json();
  CHECK(text.find("\"version\": 1") != std::string::npos);
  CHECK(text.find("\"disgust_surprise_fear\"") != std::string::npos);
  const auto back = LabelSet::parse(text);
  CHECK(back == labels);
  CHECK(back.index_of("understanding_gratitude") == 5);

  TempDir dir;
  const auto path = (dir / "labels.json").string();
  labels.save(path);
  CHECK(LabelSet::load(path) == labels);

  // A custom set with a Neutral class; display and aliases optional.
  const auto custom = LabelSet::parse(R"({"version": 1, "labels": [
      {"name": "joy_hope", "display": "Joy/Hope", "aliases": ["joy", "happy"]},
      {"name": "neutral"}]})",
                                      "custom.json");
  REQUIRE(custom.size() == 2);
  CHECK(custom.display(1) == "neutral");
  CHECK(custom.index_of("Happy") == 0);
  CHECK(custom.index_of("NEUTRAL") == 1);
  CHECK(LabelSet::parse(custom.to_json()) == custom);
}

TEST_CASE("data labels: labels.json errors name the file and the problem") {
  auto parse_error = [](const std::string& text) {
    return error_of([&] { LabelSet::parse(text, "my_labels.json"); });
  };
  auto check_has = [](const std::string& msg, const std::string& a, const std::string& b) {
    INFO(msg);
    CHECK(msg.find(a) != std::string::npos);
    CHECK(msg.find(b) != std::string::npos);
  };
  check_has(parse_error("{\"version\": 1, \"labels\": ["), "my_labels.json", "not valid JSON");
  check_has(parse_error("[1, 2]"), "my_labels.json", "expected a JSON object");
  check_has(parse_error(R"({"labels": [{"name": "a"}, {"name": "b"}]})"), "my_labels.json", "missing 'version'");
  check_has(parse_error(R"({"version": 2, "labels": [{"name": "a"}, {"name": "b"}]})"), "unsupported version 2",
            "expected 1");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a"}, {"name": "a"}]})"), "my_labels.json",
            "'a' is already used by label 0");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a", "display": "Joy"}, {"name": "b", "aliases": ["JOY"]}]})"),
            "label 1 ('b')", "spelling 'JOY' is already used by label 0 ('a')");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": ""}, {"name": "b"}]})"), "label 0", "empty name");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "  "}, {"name": "b"}]})"), "label 0", "empty name");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a", "display": ""}, {"name": "b"}]})"), "labels[0]",
            "empty display name");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a", "aliases": [""]}, {"name": "b"}]})"), "a",
            "empty alias");
  check_has(parse_error(R"({"version": 1, "labels": [{"display": "A"}, {"name": "b"}]})"), "labels[0]",
            "missing 'name'");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a", "colour": "red"}, {"name": "b"}]})"),
            "labels[0]", "unexpected key 'colour'");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a", "aliases": "x"}, {"name": "b"}]})"),
            "labels[0]", "'aliases' must be an array");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": 3}, {"name": "b"}]})"), "labels[0]",
            "'name' must be a string");
  check_has(parse_error(R"({"version": 1, "labels": [{"name": "a"}]})"), "my_labels.json", "at least two classes");
  check_has(parse_error(R"({"version": 1, "labels": {}})"), "my_labels.json", "'labels' must be an array");
  check_has(parse_error(R"({"version": 1, "labels": [], "extra": 1})"), "my_labels.json", "unexpected key 'extra'");

  TempDir dir;
  const auto missing = (dir / "nope.json").string();
  check_has(error_of([&] { LabelSet::load(missing); }), missing, "cannot read");
}

TEST_CASE("data labels: the constructor validates like the parser") {
  CHECK_THROWS_AS(LabelSet(std::vector<Label>{{"a", "", {}}}), std::invalid_argument);
  CHECK_THROWS_AS(LabelSet({{" a", "", {}}, {"b", "", {}}}), std::invalid_argument);
  const LabelSet two({{"a", "", {}}, {"b", "B", {}}});
  CHECK(two.display(0) == "a");
  CHECK(two.index_of("b") == 1);
  CHECK(two.names() == std::vector<std::string>{"a", "b"});
}

}  // TEST_SUITE
