// grpo study: init writes a counterbalanced plan, run drives blind, evaluation-only sessions with
// the questionnaire after each, and grpo report reads the study directory.

#include "online/online_test_util.hpp"

#include <doctest/doctest.h>

using grpo::test::quote;
using grpo::test::TempDir;
using nlohmann::json;

namespace {

// Valid answers to every item of the study's questionnaire, one line each.
std::string questionnaire_answers(const json& study, int likert) {
  std::string out;
  for (const auto& item : study.at("questionnaire").at("items")) {
    const auto scale = item.at("scale").get<std::string>();
    out += scale == "likert5" ? std::to_string(likert) + "\n" : scale == "and" ? std::string("a\n") : std::string("it was fine\n");
  }
  return out;
}

}  // namespace

TEST_CASE("grpo study: counterbalanced, blind, evaluation-only sessions with questionnaires, then the report") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  // A learned state as the second condition (it must not change).
  auto o = grpo::test::model_options(tmp / "learned");
  o.sync_updates = true;
  {
    grpo::online::EmotionManager m(o);
    const auto records = grpo::test::split_records("grpo");
    for (int i = 0; i < 8; ++i) {
      const auto d = m.decide(records[static_cast<std::size_t>(i)].at("human").get<std::string>());
      m.feedback(d.id, i % 2 == 0);
    }
    m.finish();
  }
  const auto state_before = grpo::test::snapshot_dir(tmp / "learned");

  const auto study = tmp / "study";
  const auto init = grpo::test::cli() + " study init --dir " + quote(study) + " --condition " +
                    quote("cond_alpha=" + (model / "policy").string()) + " --condition " +
                    quote("cond_beta=" + (model / "policy").string() + ",state=" + (tmp / "learned").string()) +
                    " --participants P01,P02,P03 > " + quote(tmp / "init.txt") + " 2>&1";
  REQUIRE(grpo::test::run_shell(init).exit_code == 0);
  const auto plan = json::parse(grpo::test::read_file(study / "study.json"));
  REQUIRE(plan.at("participants").size() == 3);
  CHECK(plan.at("participants")[0].at("order") == json::array({0, 1}));
  CHECK(plan.at("participants")[1].at("order") == json::array({1, 0}));
  CHECK_FALSE(plan.at("imbalance").get<std::string>().empty());  // 3 participants over 2 sequences

  for (const std::string p : {"P01", "P02"}) {
    CAPTURE(p);
    std::string script;
    for (int s = 0; s < 2; ++s) {
      script += "Look, a rainbow!\nPretty!\ny\nMy tower fell down.\n\nn\nCan we sing?\nYes!\n\n/end\n";
      script += questionnaire_answers(plan, p == "P01" ? 4 - s : 3 + s);
    }
    grpo::test::write_file(tmp / "script.txt", script);
    const auto rc = grpo::test::run_shell(grpo::test::cli() + " study run --dir " + quote(study) + " --participant " + p +
                                          " --threads 1 < " + quote(tmp / "script.txt") + " > " + quote(tmp / "out.txt") +
                                          " 2>&1");
    const auto out = grpo::test::read_file(tmp / "out.txt");
    INFO(out);
    REQUIRE(rc.exit_code == 0);
    // Blind: neither the condition names nor the policy or state paths are shown.
    CHECK(out.find("cond_alpha") == std::string::npos);
    CHECK(out.find("cond_beta") == std::string::npos);
    CHECK(out.find(model.string()) == std::string::npos);
    CHECK(out.find((tmp / "learned").string()) == std::string::npos);
    CHECK(out.find("robot A") != std::string::npos);
    CHECK(out.find("robot B") != std::string::npos);
    CHECK(out.find("In your first session you said") != std::string::npos);
    for (int s = 1; s <= 2; ++s) {
      const auto session = json::parse(grpo::test::read_file(study / p / ("session-" + std::to_string(s) + ".json")));
      CHECK(session.at("turns") == 3);
      CHECK(session.at("answered") == 2);
      CHECK(session.at("approved") == 1);
      CHECK(session.at("answers").size() == plan.at("questionnaire").at("items").size());
      CHECK(grpo::test::of_type(grpo::test::read_jsonl(study / p / ("session-" + std::to_string(s) + ".log.jsonl")), "turn").size() == 3);
    }
  }
  // Evaluation only: the learned state is byte for byte what it was.
  CHECK(grpo::test::snapshot_dir(tmp / "learned") == state_before);

  const auto rc = grpo::test::run_shell(grpo::test::cli() + " report " + quote(study) + " --format json --output " +
                                        quote(tmp / "study.json") + " > /dev/null 2> " + quote(tmp / "err.txt"));
  INFO(grpo::test::read_file(tmp / "err.txt"));
  REQUIRE(rc.exit_code == 0);
  const auto report = grpo::test::read_file(tmp / "study.json");
  CHECK(report.find("cond_alpha") != std::string::npos);
  CHECK(report.find("cond_beta") != std::string::npos);
  CHECK(report.find("P03") != std::string::npos);  // reported as missing, not a crash
}

TEST_CASE("grpo online --questionnaire: asked during an interactive run, logged, and shown by grpo report") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  grpo::test::write_file(tmp / "q.json", R"({"version": 1, "name": "mini", "items": [
      {"id": "clear", "text": "How clear?", "scale": "likert5", "anchors": ["Confusing", "Clear"]},
      {"id": "fit", "text": "Did it fit?", "scale": "and"}]})");
  grpo::test::write_file(tmp / "in.txt", "Hello!\nHi!\ny\n9\n4\na\nBye!\n\nn\n5\nd\n");
  const auto rc = grpo::test::run_shell(grpo::test::cli() + " online --policy " + quote(model / "policy") + " --state " +
                                        quote(tmp / "state") + " --mode interactive --threads 1 --questionnaire " +
                                        quote(tmp / "q.json") + " --every-turns 1 < " + quote(tmp / "in.txt") + " > " +
                                        quote(tmp / "out.txt") + " 2>&1");
  INFO(grpo::test::read_file(tmp / "out.txt"));
  REQUIRE(rc.exit_code == 0);
  const auto log = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");
  const auto rounds = grpo::test::of_type(log, "questionnaire");
  REQUIRE(rounds.size() == 2);
  CHECK(rounds[0].at("answers") == json({{"clear", 4}, {"fit", "agree"}}));  // 9 was refused and asked again
  CHECK(rounds[1].at("answers") == json({{"clear", 5}, {"fit", "disagree"}}));
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " report " + quote(tmp / "state" / "log.jsonl") + " --format json --output " +
                                quote(tmp / "r.json") + " > /dev/null 2>&1").exit_code == 0);
  CHECK(json::parse(grpo::test::read_file(tmp / "r.json")).at("questionnaires").size() == 2);
}

TEST_CASE("grpo study run --mode jsonl: a robot stack drives the sessions over the protocol") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  const auto study = tmp / "study";
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " study init --dir " + quote(study) + " --condition " +
                                quote("cond_alpha=" + (model / "policy").string()) + " --condition " +
                                quote("cond_beta=" + (model / "policy").string() + ",adapters=" + (model / "grpo").string()) +
                                " --participants P01 > /dev/null 2>&1").exit_code == 0);
  std::string in;
  for (int s = 0; s < 2; ++s) {
    in += R"({"type": "turn", "id": "a", "human": "Look, a rainbow!", "robot": "Pretty!"})" "\n";
    in += R"({"type": "feedback", "id": "a", "answer": "yes"})" "\n";
    in += R"({"type": "turn", "id": "b", "human": "My tower fell."})" "\n";
    in += R"({"type": "feedback", "id": "b", "approved": false})" "\n";
    in += R"({"type": "dance"})" "\n";
    in += R"({"type": "end"})" "\n";
    in += R"({"type": "answers", "answers": {"clear_emotions": 9}})" "\n";   // refused: out of range
    in += R"({"type": "answers", "answers": {"clear_emotions": 4, "matched_speech": "agree"}})" "\n";
  }
  grpo::test::write_file(tmp / "in.jsonl", in);
  const auto rc = grpo::test::run_shell(grpo::test::cli() + " study run --dir " + quote(study) +
                                        " --participant P01 --mode jsonl --threads 1 < " + quote(tmp / "in.jsonl") + " > " +
                                        quote(tmp / "out.jsonl") + " 2> " + quote(tmp / "err.txt"));
  INFO(grpo::test::read_file(tmp / "err.txt"));
  REQUIRE(rc.exit_code == 0);
  const auto out_text = grpo::test::read_file(tmp / "out.jsonl");
  CHECK(out_text.find("cond_") == std::string::npos);  // blind
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  const auto sessions = grpo::test::of_type(out, "session");
  REQUIRE(sessions.size() == 2);
  CHECK(sessions[0].at("label") == "robot A");
  CHECK(sessions[1].at("label") == "robot B");
  CHECK(sessions[1].at("first_utterances") == json::array({"Look, a rainbow!", "My tower fell."}));
  CHECK(grpo::test::of_type(out, "decision").size() == 4);
  CHECK(grpo::test::of_type(out, "questionnaire").size() == 2);
  const auto errors = grpo::test::of_type(out, "error");
  REQUIRE(errors.size() == 4);  // the unknown type and the out-of-range answer, twice
  CHECK(errors[1].at("code") == "bad_answer");
  CHECK(out.back().at("type") == "done");
  const auto s1 = json::parse(grpo::test::read_file(study / "P01" / "session-1.json"));
  CHECK(s1.at("turns") == 2);
  CHECK(s1.at("answered") == 2);
  CHECK(s1.at("approved") == 1);
  CHECK(s1.at("answers") == json({{"clear_emotions", 4}, {"matched_speech", "agree"}}));
  CHECK(s1.at("complete") == true);
}

TEST_CASE("grpo online: /end asks the end-of-session questionnaire; grpo study resumes an interrupted session") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  grpo::test::write_file(tmp / "q.json", R"({"version": 1, "name": "mini", "items": [
      {"id": "clear", "text": "How clear?", "scale": "likert5", "anchors": ["Confusing", "Clear"]}]})");
  grpo::test::write_file(tmp / "in.txt", "Hello!\nHi!\ny\n/end\n4\n");
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " online --policy " + quote(model / "policy") + " --state " +
                                quote(tmp / "state") + " --mode interactive --threads 1 --questionnaire " +
                                quote(tmp / "q.json") + " < " + quote(tmp / "in.txt") + " > /dev/null 2>&1").exit_code == 0);
  const auto rounds = grpo::test::of_type(grpo::test::read_jsonl(tmp / "state" / "log.jsonl"), "questionnaire");
  REQUIRE(rounds.size() == 1);  // --every-sessions 1 by default
  CHECK(rounds[0].at("answers") == json({{"clear", 4}}));

  const auto study = tmp / "study";
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " study init --dir " + quote(study) + " --questionnaire " +
                                quote(tmp / "q.json") + " --condition " + quote("a=" + (model / "policy").string()) +
                                " --condition " + quote("b=" + (model / "policy").string()) +
                                " --participants P01 > /dev/null 2>&1").exit_code == 0);
  const auto run = grpo::test::cli() + " study run --dir " + quote(study) + " --participant P01 --mode jsonl --threads 1 < " +
                   quote(tmp / "in.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2>/dev/null";
  grpo::test::write_file(tmp / "in.jsonl", R"({"type": "turn", "id": "x", "human": "Hi"})" "\n");  // then the input ends
  REQUIRE(grpo::test::run_shell(run).exit_code == 0);
  CHECK(json::parse(grpo::test::read_file(study / "P01" / "session-1.json")).at("complete") == false);
  std::string full;
  for (int s = 0; s < 2; ++s)
    full += R"({"type": "turn", "id": "x", "human": "Hi"})" "\n" R"({"type": "bogus"})" "\n" R"({"type": "end"})" "\n"
            R"({"type": "answers", "answers": {"clear": 3}})" "\n";
  grpo::test::write_file(tmp / "in.jsonl", full);
  REQUIRE(grpo::test::run_shell(run).exit_code == 0);
  const auto s1 = json::parse(grpo::test::read_file(study / "P01" / "session-1.json"));
  CHECK(s1.at("complete") == true);
  CHECK(s1.at("answers") == json({{"clear", 3}}));
  const auto errors = grpo::test::of_type(grpo::test::read_jsonl(tmp / "out.jsonl"), "error");
  REQUIRE(errors.size() == 2);
  CHECK(errors[0].at("line") == 2);
  CHECK(errors[1].at("line") == 6);  // line numbers run on across sessions
}
