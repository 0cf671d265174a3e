// What an online state's log says when it is opened (online/log_scan.hpp): counts, where the turn
// numbers go on, and which answered turns go back into the buffer or the replay memory.

#include "online/log_scan.hpp"

#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include <string>
#include <utility>
#include <vector>

using grpo::online::detail::scan_log;
using grpo::online::detail::turn_key;
using nlohmann::json;

namespace {

json turn(std::int64_t session, const std::string& id, std::int64_t seq) {
  return {{"type", "turn"}, {"session", session}, {"id", id}, {"seq", seq}, {"text", "HUMAN: hi ROBOT:"},
          {"emotion", "Joy/Hope"}, {"latency_ms", 30.0}};
}
json answer(std::int64_t session, const std::string& id, bool approved, bool no_update = false) {
  json j = {{"type", "feedback"}, {"session", session}, {"id", id}, {"approved", approved}};
  if (no_update) j["no_update"] = true;
  return j;
}
using Answers = std::vector<std::pair<std::string, bool>>;

}  // namespace

TEST_CASE("log scan: counts, sessions and turn numbers of every session") {
  const std::vector<json> log = {turn(1, "a", 0), answer(1, "a", true), turn(1, "b", 1), turn(2, "c", 7),
                                 answer(2, "c", false), {{"type", "end"}, {"session", 3}}};
  const auto scan = scan_log(log, {}, 0, "log");
  CHECK(scan.counts.turns == 3);
  CHECK(scan.counts.answered == 2);
  CHECK(scan.counts.approved == 1);
  CHECK(scan.max_session == 3);
  CHECK(scan.next_seq == 8);
  CHECK(scan.orphans == 0);
  CHECK(scan.turns.size() == 3);
  CHECK(scan.turns.at("s2/c").seq == 7);
  CHECK(scan.unapplied == Answers{{"s1/a", true}, {"s2/c", false}});
  CHECK(scan.applied.empty());
  CHECK(scan_log({}, {}, 5, "log").max_session == 5);  // the checkpoint's session when the log is empty
  CHECK(scan_log({}, {}, 0, "log").next_seq == 0);
  CHECK(turn_key(3, "t1") == "s3/t1");
}

TEST_CASE("log scan: applied, discarded, evaluation and orphaned answers") {
  const std::vector<json> log = {
      turn(1, "a", 0), answer(1, "a", true),           // applied by the checkpoint: replay
      turn(1, "b", 1), answer(1, "b", false),          // dropped by a discarded update
      {{"type", "update"}, {"session", 1}, {"discarded", true}, {"turn_keys", {"s1/b"}}},
      turn(1, "c", 2), answer(1, "c", true, true),     // an evaluation's answer: counted, never learned
      answer(1, "lost", true),                         // its turn's record lost in a crash: not counted
      turn(2, "d", 3), answer(2, "d", false)};         // not applied yet: back into the buffer
  const auto scan = scan_log(log, {"s1/a"}, 1, "log");
  CHECK(scan.orphans == 1);
  CHECK(scan.counts.answered == 4);  // a, b, c, d
  CHECK(scan.counts.approved == 2);  // a, c
  CHECK(scan.applied == Answers{{"s1/a", true}});
  CHECK(scan.unapplied == Answers{{"s2/d", false}});
  // An applied answer whose turn record is gone is no orphan (the checkpoint learned from it).
  const auto gone = scan_log({answer(1, "a", true)}, {"s1/a"}, 1, "log");
  CHECK(gone.orphans == 0);
  CHECK(gone.counts.answered == 1);
  CHECK(gone.applied == Answers{{"s1/a", true}});
}

TEST_CASE("log scan: a log record that lacks what it needs is an error naming the log and the record") {
  const std::vector<json> log = {turn(1, "a", 0), {{"type", "feedback"}, {"session", 1}, {"id", "a"}}};
  CHECK_THROWS_WITH_AS(scan_log(log, {}, 0, "state/log.jsonl"),
                       "state/log.jsonl record 2 (feedback): missing \"approved\"", std::runtime_error);
  // Another tool's records are skipped.
  CHECK(scan_log({turn(1, "a", 0), {{"type", "robot_turn"}, {"words", 3}}}, {}, 0, "log").counts.turns == 1);
}
