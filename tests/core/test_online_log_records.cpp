// The interaction log's typed records (grpo/online/log_records.hpp): every type round-trips through
// its one JSON form, logs written before the version field read the same, a newer version and a
// mistyped field are refused naming the record; learner.json reads through the same fields.

#include <grpo/online/log_records.hpp>

#include "online/learner_state.hpp"

#include <doctest/doctest.h>

#include <stdexcept>
#include <string>

using namespace grpo::online;
using nlohmann::json;

namespace {

// What parse_log_record makes of to_json(record), back in JSON: equal to the first JSON.
json round_trip(const LogRecord& record) {
  const auto j = to_json(record);
  const auto back = parse_log_record(j, "test");
  REQUIRE(back.has_value());
  CHECK(back->index() == record.index());
  return to_json(*back);
}

}  // namespace

TEST_CASE("log records: every type round-trips, with the format version and its type") {
  TurnRecord turn;
  turn.session = 3;
  turn.id = "s3-t1";
  turn.seq = 96;
  turn.human = "Look, a rainbow!";
  turn.text = "HUMAN: Look, a rainbow! ROBOT:";
  turn.candidates = {"Joy/Hope", "Interest/Desire"};
  turn.candidate_ids = {0, 1};
  turn.emotion = "Joy/Hope";
  turn.logp = {-0.4, -1.6};
  turn.latency_ms = 31.25;
  turn.batch = 3;
  UpdateRecord update;
  update.session = 3;
  update.step = 13;
  update.turn_keys = {"s3/s3-t1"};
  update.loss = -0.75;
  update.gradient_turns = 5;
  UpdateRecord discarded;
  discarded.discarded = true;
  discarded.reason = "the loss is not finite (nan)";
  discarded.step = 12;
  FeedbackRecord feedback;
  feedback.id = "s3-t1";
  feedback.approved = true;
  feedback.emotion = "Joy/Hope";
  feedback.rewards = {3, 2};
  TutorRecord tutor;
  tutor.id = "s3-t1";
  tutor.answer = "silent";
  tutor.accepted = {"Joy/Hope"};
  QuestionnaireRecord questionnaire;
  questionnaire.answers = {{"likeable", 4}};
  for (const LogRecord& r : std::vector<LogRecord>{SessionRecord{3, "p", "f", 7, 12, 0, true}, turn, feedback, update,
                                                   discarded, EndRecord{3, 20, 19, 14, 2, 3, ""}, tutor, questionnaire}) {
    CAPTURE(log_record_type(r));
    const auto j = to_json(r);
    CHECK(j.at("v") == kLogFormatVersion);
    CHECK(j.at("type") == log_record_type(r));
    CHECK(round_trip(r) == j);
  }
  const auto t = std::get<TurnRecord>(*parse_log_record(to_json(turn), "test"));
  CHECK(t.seq == 96);
  CHECK_FALSE(t.robot.has_value());
  CHECK(t.batch == 3);
  CHECK(to_json(turn).at("robot").is_null());
}

TEST_CASE("log records: version 1 (no \"v\") reads the same; a newer version, bad fields and other types") {
  const json old_turn = {{"type", "turn"}, {"session", 1}, {"id", "t1"}, {"emotion", "Anger/Frustration"},
                         {"latency_ms", 12}, {"human", "No!"}, {"robot", "Sorry."}};
  const auto t = std::get<TurnRecord>(*parse_log_record(old_turn, "log.jsonl:1"));
  CHECK(t.id == "t1");
  CHECK(t.robot == std::optional<std::string>("Sorry."));
  CHECK_FALSE(t.seq.has_value());
  CHECK(t.batch == 1);
  auto newer = old_turn;
  newer["v"] = kLogFormatVersion + 1;
  CHECK_THROWS_WITH_AS(parse_log_record(newer, "log.jsonl:1"),
                       "log.jsonl:1 (turn): log format version 3 (this grpo reads 1 to 2)", std::runtime_error);
  auto bad = old_turn;
  bad["logp"] = {0.1, "x"};
  CHECK_THROWS_WITH_AS(parse_log_record(bad, "log.jsonl:1"), "log.jsonl:1 (turn): \"logp\" must be an array of numbers, got array",
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(parse_log_record({{"type", "feedback"}, {"session", 1}, {"id", "t1"}}, "log.jsonl:2"),
                       "log.jsonl:2 (feedback): missing \"approved\"", std::runtime_error);
  CHECK_THROWS_WITH_AS(parse_log_record({{"session", 1}}, "log.jsonl:3"), "log.jsonl:3: missing \"type\"", std::runtime_error);
  CHECK_FALSE(parse_log_record({{"type", "robot_turn"}, {"words", 3}}, "robot.jsonl:1").has_value());
}

// learner.json (online/learner_state.hpp) reads through the same strict fields.
TEST_CASE("learner state: round trip; a missing or mistyped field is named with the file") {
  grpo::online::detail::LearnerState s;
  s.fingerprint = "44128feaee4c2abb";
  s.session = 2;
  s.checkpoint = 3;
  s.applied = {"s1/t1", "s2/t4"};
  s.rng_hex = "00ff";
  s.options = {{"group_size", 4}};
  const auto back = grpo::online::detail::LearnerState::parse(s.to_json(), "c/learner.json");
  CHECK(back.to_json() == s.to_json());
  auto j = nlohmann::json::parse(s.to_json());
  j["session"] = "2";
  CHECK_THROWS_WITH_AS(grpo::online::detail::LearnerState::parse(j.dump(), "c/learner.json"),
                       "c/learner.json: \"session\" must be an integer, got string", std::runtime_error);
  j = nlohmann::json::parse(s.to_json());
  j.erase("rng");
  CHECK_THROWS_WITH_AS(grpo::online::detail::LearnerState::parse(j.dump(), "c/learner.json"),
                       "c/learner.json: missing \"rng\"", std::runtime_error);
  j = nlohmann::json::parse(s.to_json());
  j["applied"] = {"s1/t1", 7};
  CHECK_THROWS_WITH_AS(grpo::online::detail::LearnerState::parse(j.dump(), "c/learner.json"),
                       "c/learner.json: \"applied\" must be an array of strings, got array", std::runtime_error);
}
