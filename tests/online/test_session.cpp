// The protocol without its transport (grpo/online/session.hpp): one manager's requests served as
// replies in their one JSON form, every refusal an error reply with its code and line.

#include "online/online_test_util.hpp"

#include <grpo/online/session.hpp>

#include <doctest/doctest.h>

#include <stdexcept>

using grpo::online::NumberedRequest;
using grpo::online::ProtocolSession;
using grpo::test::TempDir;
using nlohmann::json;

TEST_CASE("protocol session: decisions, answers batched, save, stats and errors, as replies") {
  TempDir tmp;
  auto o = grpo::test::model_options(tmp / "state");
  o.batch_turns = 100;  // no update: the replies alone
  grpo::online::EmotionManager manager(o);
  ProtocolSession session(manager);

  const auto ready = grpo::online::ready_event(manager);
  CHECK(ready.at("type") == "ready");
  CHECK(ready.at("protocol") == grpo::online::kProtocolVersion);
  CHECK(ready.at("labels").size() == manager.labels().size());

  const auto d = session.serve_line(R"({"type": "turn", "id": "t1", "human": "Look, a rainbow!"})", 1);
  REQUIRE(d.at("type") == "decision");
  CHECK(d.at("id") == "t1");
  CHECK(d.at("probs").size() == manager.labels().size());
  CHECK_FALSE(d.contains("batch"));
  session.serve_line(R"({"type": "turn", "id": "t2", "human": "I lost my kite."})", 2);

  // Two answers and one for a turn that never was: one batch, replies in order, the refusal with
  // its own code and line.
  std::vector<NumberedRequest> answers;
  answers.push_back({grpo::online::parse_request(R"({"type": "feedback", "id": "t1", "answer": "yes"})"), 3});
  answers.push_back({grpo::online::parse_request(R"({"type": "feedback", "id": "nope", "approved": false})"), 4});
  answers.push_back({grpo::online::parse_request(R"({"type": "feedback", "id": "t2", "approved": false})"), 5});
  const auto replies = session.answer(answers);
  REQUIRE(replies.size() == 3);
  CHECK(replies[0].at("type") == "ack");
  CHECK(replies[0].at("approved") == true);
  CHECK(replies[0].at("rewards").size() == static_cast<std::size_t>(o.group_size));
  CHECK(replies[1] == json{{"type", "error"}, {"code", "unknown_turn"}, {"message", "no turn 'nope' in this session"},
                           {"line", 4}, {"id", "nope"}});
  CHECK(replies[2].at("buffered") == 2);
  CHECK(session.serve_line(R"({"type": "feedback", "id": "t1", "approved": true})", 6).at("code") == "already_answered");

  const auto stats = session.serve_line(R"({"type": "stats", "id": "q"})", 7);
  CHECK(stats.at("type") == "stats");
  CHECK(stats.at("id") == "q");
  CHECK(stats.at("this_session").at("answered") == 2);
  const auto saved = session.serve_line(R"({"type": "save"})", 8);
  CHECK(saved == json{{"type", "ack"}, {"saved", true}, {"updates", 0}});

  CHECK(session.serve_line("{not json", 9).at("code") == "bad_request");
  CHECK(session.serve_line("{not json", 9).at("line") == 9);
  const auto empty = session.serve_line(R"({"type": "turn", "id": "t3", "human": "  "})", 10);
  CHECK(empty.at("id") == "t3");  // the id is read first: the error carries it
  CHECK(empty.at("code") == "bad_request");
  const auto internal = grpo::online::error_reply_for(std::runtime_error("disk full\nbacktrace..."), "t4", 0);
  CHECK(internal == json{{"type", "error"}, {"code", "internal"}, {"message", "disk full"}, {"id", "t4"}});
}
