// One blinded study session without its transport (grpo/study/blind_session.hpp): the replies to
// each line, blinded; the turn and time limits; the questionnaire after "end"; answers checked; the
// tally.

#include "online/online_test_util.hpp"

#include <grpo/study/blind_session.hpp>

#include <doctest/doctest.h>

using grpo::study::BlindSession;
using grpo::test::TempDir;
using nlohmann::json;

namespace {

// An evaluation-only manager on the test model, as `grpo study run` opens one.
grpo::online::OnlineOptions evaluation_options(const TempDir& tmp) {
  auto o = grpo::test::model_options(tmp / "unused");
  o.state_dir.clear();
  o.no_update = true;
  o.log_path = (tmp / "session.log.jsonl").string();
  return o;
}

grpo::study::Questionnaire two_items() {
  return grpo::study::Questionnaire(
      "mini", {{"clear", "The robot's emotions were clear.", grpo::study::Scale::Likert5, {"Confusing", "Clear"}},
               {"notes", "Anything else?", grpo::study::Scale::Text, {}}});
}

}  // namespace

TEST_CASE("blind session: blinded decisions, answers, stats, limits, the questionnaire, the tally") {
  TempDir tmp;
  grpo::online::EmotionManager manager(evaluation_options(tmp));
  const auto q = two_items();
  grpo::study::BlindSessionOptions so;
  so.session = 2;
  so.sessions = 3;
  so.label = "robot B";
  so.first_utterances = {"hello"};
  so.max_turns = 2;
  BlindSession s(manager, q, so);

  const auto open = s.opening();
  CHECK(open == json{{"type", "session"}, {"session", 2}, {"of", 3}, {"label", "robot B"},
                     {"first_utterances", {"hello"}}, {"labels", manager.labels()}});

  auto r = s.serve_line(R"({"type": "turn", "id": "a", "human": "Look, a rainbow!"})", 1);
  REQUIRE(r.size() == 1);
  CHECK(r[0].at("type") == "decision");
  CHECK(r[0].at("label") == "robot B");
  CHECK_FALSE(r[0].contains("candidates"));  // blinded: nothing about the condition's policy
  CHECK_FALSE(r[0].contains("policy_step"));
  CHECK(r[0].at("probs").size() == manager.labels().size());
  CHECK(s.serve_line("   ", 2).empty());
  CHECK(s.serve_line(R"({"type": "feedback", "id": "a", "answer": "yes"})", 3) ==
        std::vector<json>{{{"type", "ack"}, {"id", "a"}, {"approved", true}}});
  CHECK(s.serve_line(R"({"type": "feedback", "id": "a", "approved": false})", 4)[0].at("code") == "already_answered");
  s.serve_line(R"({"type": "turn", "id": "b", "human": "I lost my kite."})", 5);
  CHECK(s.serve_line(R"({"type": "turn", "id": "c", "human": "one more"})", 6)[0] ==
        json{{"type", "error"}, {"line", 6}, {"code", "session_full"},
             {"message", "this session has its 2 turns; send {\"type\": \"end\"}"}, {"id", "c"}});
  CHECK(s.serve_line(R"({"type": "save"})", 7)[0].at("code") == "bad_request");
  CHECK(s.serve_line("{not json", 8)[0].at("line") == 8);
  CHECK(s.serve_line(R"({"type": "stats", "id": "q"})", 9)[0] ==
        json{{"type", "stats"}, {"session", 2}, {"label", "robot B"}, {"turns", 2}, {"answered", 1}, {"approved", 1}, {"id", "q"}});

  r = s.serve_line(R"({"type": "end"})", 10);
  REQUIRE(r.size() == 1);
  CHECK(r[0].at("type") == "questionnaire");
  CHECK(r[0].at("items").size() == 2);
  CHECK(r[0].at("items")[0].at("anchors") == json{"Confusing", "Clear"});
  CHECK_FALSE(s.done());
  CHECK(s.serve_line(R"({"type": "turn", "id": "d", "human": "hi"})", 11)[0].at("code") == "bad_request");
  CHECK(s.serve_line(R"({"type": "answers", "answers": {"clear": 7}})", 12)[0].at("code") == "bad_answer");
  CHECK(s.serve_line(R"({"type": "answers", "answers": {"nope": 1}})", 13)[0].at("message") ==
        "no item \"nope\" in the questionnaire");
  CHECK(s.serve_line(R"({"type": "answers", "answers": {"clear": 4, "notes": "fun"}})", 14) ==
        std::vector<json>{{{"type", "ack"}, {"session", 2}, {"saved", true}}});
  CHECK(s.done());
  CHECK(s.serve_line(R"({"type": "end"})", 15).empty());

  const auto& t = s.tally();
  CHECK(t.turns == 2);
  CHECK(t.answered == 1);
  CHECK(t.approved == 1);
  CHECK(t.utterances == std::vector<std::string>{"Look, a rainbow!", "I lost my kite."});
  CHECK(t.answers == json{{"clear", 4}, {"notes", "fun"}});
}

TEST_CASE("blind session: past max_minutes a turn is refused with time_up, as a line and typed") {
  TempDir tmp;
  grpo::online::EmotionManager manager(evaluation_options(tmp));
  const auto q = two_items();
  grpo::study::BlindSessionOptions so;
  so.label = "robot A";
  so.max_minutes = 1e-9;  // over at once
  BlindSession s(manager, q, so);
  const auto r = s.serve_line(R"({"type": "turn", "id": "a", "human": "hi"})", 1);
  CHECK(r[0].at("code") == "time_up");
  REQUIRE(s.limit_reached());  // typed, the same limit
  CHECK(s.limit_reached()->code() == "time_up");
  CHECK_THROWS_AS(s.turn("Hello?", std::nullopt), grpo::online::OnlineError);
  CHECK(s.tally().turns == 0);
}

TEST_CASE("blind session typed (the prompt's way): turn and answer counted, the turn limit, the questionnaire's answers") {
  TempDir tmp;
  grpo::online::EmotionManager manager(evaluation_options(tmp));
  const auto q = two_items();
  grpo::study::BlindSessionOptions so;
  so.label = "robot A";
  so.max_turns = 2;
  BlindSession s(manager, q, so);
  CHECK_FALSE(s.limit_reached());
  const auto a = s.turn("  Look, a rainbow!  ", std::string("   "));  // a blank reply is none
  CHECK(manager.labels().size() == a.probs.size());
  s.answer(a.id, false);
  const auto b = s.turn("My tower fell down.", std::nullopt, "mine");
  CHECK(b.id == "mine");
  REQUIRE(s.limit_reached());
  CHECK(s.limit_reached()->code() == "session_full");
  try {
    s.turn("One more?", std::nullopt);
    FAIL("a third turn was decided");
  } catch (const grpo::online::OnlineError& e) {
    CHECK(e.code() == "session_full");
  }
  CHECK_THROWS_AS(s.answer(a.id, true), grpo::online::OnlineError);  // already answered: not counted
  CHECK_FALSE(s.done());
  s.finish_with(json{{"clear", 4}});
  CHECK(s.done());
  const auto& t = s.tally();
  CHECK(t.turns == 2);
  CHECK(t.answered == 1);
  CHECK(t.approved == 0);
  CHECK(t.utterances == std::vector<std::string>{"Look, a rainbow!", "My tower fell down."});
  CHECK(t.answers == json{{"clear", 4}});
}
