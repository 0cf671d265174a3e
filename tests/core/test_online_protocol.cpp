// The JSONL requests of `grpo online --mode jsonl` and the interactive answer parser.

#include "test_util.hpp"

#include <grpo/online/protocol.hpp>

#include <doctest/doctest.h>

using namespace grpo::online;

namespace {

// The message and id of the ProtocolError that parse_request(line) throws.
struct Failure {
  std::string message;
  std::string id;
};
Failure failure_of(const std::string& line) {
  try {
    parse_request(line);
  } catch (const ProtocolError& e) {
    return {e.what(), e.id()};
  }
  return {"(no ProtocolError)", ""};
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

}  // namespace

TEST_SUITE("online") {

TEST_CASE("online protocol: a turn with and without a robot reply") {
  auto r = parse_request(R"({"type": "turn", "id": "t1", "human": "  Should we draw a circle?  ", "robot": " Yes! "})");
  CHECK(r.type == RequestType::kTurn);
  CHECK(r.id == "t1");
  CHECK(r.human == "Should we draw a circle?");
  CHECK(r.has_robot);
  CHECK(r.robot == "Yes!");

  r = parse_request(R"({"type": "turn", "human": "Hello"})");
  CHECK(r.type == RequestType::kTurn);
  CHECK(r.id == "");
  CHECK(r.human == "Hello");
  CHECK_FALSE(r.has_robot);
  CHECK(r.robot == "");

  // An empty robot and a null one count as absent.
  CHECK_FALSE(parse_request(R"({"type": "turn", "human": "Hi", "robot": "   "})").has_robot);
  CHECK_FALSE(parse_request(R"({"type": "turn", "human": "Hi", "robot": null})").has_robot);
}

TEST_CASE("online protocol: feedback, save and stats") {
  auto r = parse_request(R"({"type": "feedback", "id": "t1", "approved": true})");
  CHECK(r.type == RequestType::kFeedback);
  CHECK(r.id == "t1");
  CHECK(r.approved);
  CHECK_FALSE(parse_request(R"({"type": "feedback", "id": "t1", "approved": false})").approved);

  r = parse_request(R"({"type": "save", "id": "s1"})");
  CHECK(r.type == RequestType::kSave);
  CHECK(r.id == "s1");
  r = parse_request(R"({"type": "stats"})");
  CHECK(r.type == RequestType::kStats);
  CHECK(r.id == "");
}

TEST_CASE("online protocol: every answer spelling, any case") {
  for (const char* yes : {"yes", "y", "YES", "Yes", "Y", " yEs "}) {
    CAPTURE(yes);
    const auto r = parse_request(std::string(R"({"type": "feedback", "id": "t", "answer": ")") + yes + "\"}");
    CHECK(r.approved);
  }
  for (const char* no : {"no", "n", "NO", "No", "N", "nO"}) {
    CAPTURE(no);
    const auto r = parse_request(std::string(R"({"type": "feedback", "id": "t", "answer": ")") + no + "\"}");
    CHECK_FALSE(r.approved);
  }
}

TEST_CASE("online protocol: integer ids become their decimal string, other ids are errors") {
  CHECK(parse_request(R"({"type": "feedback", "id": 42, "approved": true})").id == "42");
  CHECK(parse_request(R"({"type": "stats", "id": -7})").id == "-7");
  CHECK(parse_request(R"({"type": "stats", "id": 18446744073709551615})").id == "18446744073709551615");
  for (const char* bad : {R"({"type": "stats", "id": 1.5})", R"({"type": "stats", "id": true})",
                          R"({"type": "stats", "id": ["a"]})", R"({"type": "stats", "id": {"a": 1}})"}) {
    CAPTURE(bad);
    const auto f = failure_of(bad);
    CHECK(contains(f.message, "\"id\" must be a string or an integer, got "));
    CHECK(f.id == "");
  }
}

TEST_CASE("online protocol: unknown keys are ignored") {
  const auto r = parse_request(R"({"type": "turn", "id": "t", "human": "Hi", "mood": 3, "v": 2, "extra": {"x": []}})");
  CHECK(r.type == RequestType::kTurn);
  CHECK(r.human == "Hi");
}

TEST_CASE("online protocol: malformed lines and bad types") {
  auto f = failure_of("{\"type\": \"turn\"");
  CHECK(contains(f.message, "not valid JSON: column"));
  CHECK(f.message.find('\n') == std::string::npos);
  CHECK(f.id == "");
  CHECK(contains(failure_of("").message, "not valid JSON: "));
  CHECK(contains(failure_of("hello").message, "not valid JSON: "));

  CHECK(failure_of(R"(["turn"])").message == R"(request must be a JSON object, got ["turn"])");
  CHECK(failure_of("17").message == "request must be a JSON object, got 17");

  f = failure_of(R"({"id": "x1", "human": "Hi"})");
  CHECK(f.message == "missing \"type\" (expected turn, feedback, save or stats)");
  CHECK(f.id == "x1");
  f = failure_of(R"({"type": 3, "id": "x2"})");
  CHECK(f.message == "\"type\" must be a string, got 3");
  CHECK(f.id == "x2");
  f = failure_of(R"({"type": "foo", "id": "x3"})");
  CHECK(f.message == "unknown request type \"foo\" (expected turn, feedback, save or stats)");
  CHECK(f.id == "x3");
  // The type is case-sensitive.
  CHECK(contains(failure_of(R"({"type": "Turn"})").message, "unknown request type \"Turn\""));
}

TEST_CASE("online protocol: turn errors carry the id") {
  auto f = failure_of(R"({"type": "turn", "id": "t9"})");
  CHECK(contains(f.message, "turn needs \"human\""));
  CHECK(f.id == "t9");
  f = failure_of(R"({"type": "turn", "id": "t9", "human": null})");
  CHECK(contains(f.message, "turn needs \"human\""));
  f = failure_of(R"({"type": "turn", "id": 9, "human": 5})");
  CHECK(f.message == "\"human\" must be a string, got 5");
  CHECK(f.id == "9");
  for (const char* empty : {R"("")", R"("   ")", R"(" \t\n ")"}) {
    CAPTURE(empty);
    f = failure_of(std::string(R"({"type": "turn", "id": "t9", "human": )") + empty + "}");
    CHECK(f.message == "empty utterance");
    CHECK(f.id == "t9");
  }
  f = failure_of(R"({"type": "turn", "id": "t9", "human": "Hi", "robot": ["Yes"]})");
  CHECK(f.message == R"("robot" must be a string, got ["Yes"])");
  CHECK(f.id == "t9");
}

TEST_CASE("online protocol: feedback errors") {
  auto f = failure_of(R"({"type": "feedback", "approved": true})");
  CHECK(f.message == "feedback needs the id of its turn");
  CHECK(f.id == "");
  CHECK(failure_of(R"({"type": "feedback", "id": "", "approved": true})").message == "feedback needs the id of its turn");

  f = failure_of(R"({"type": "feedback", "id": "t3"})");
  CHECK(contains(f.message, "feedback needs \"approved\""));
  CHECK(f.id == "t3");
  f = failure_of(R"({"type": "feedback", "id": "t3", "approved": true, "answer": "yes"})");
  CHECK(contains(f.message, "feedback has both \"approved\" and \"answer\""));
  CHECK(f.id == "t3");
  f = failure_of(R"({"type": "feedback", "id": "t3", "approved": "yes"})");
  CHECK(f.message == R"("approved" must be true or false, got "yes")");
  CHECK(f.id == "t3");
  f = failure_of(R"({"type": "feedback", "id": "t3", "answer": true})");
  CHECK(contains(f.message, "\"answer\" must be a string"));
  CHECK(f.id == "t3");
  f = failure_of(R"({"type": "feedback", "id": "t3", "answer": "maybe"})");
  CHECK(f.message == "unknown answer \"maybe\" (expected yes, no, y or n)");
  CHECK(f.id == "t3");
  CHECK(contains(failure_of(R"({"type": "feedback", "id": "t3", "answer": ""})").message, "unknown answer \"\""));
}

TEST_CASE("online protocol: long or odd values in messages stay short and on one line") {
  const std::string long_type(500, 'x');
  const auto f = failure_of(R"({"type": ")" + long_type + "\"}");
  CHECK(f.message.size() < 150);
  CHECK(f.message.rfind("unknown request type \"xxxxxxxx", 0) == 0);
  CHECK(contains(f.message, "(expected turn, feedback, save or stats)"));
  const auto g = failure_of("{\"type\": \"a\\nb\"}");
  CHECK(g.message.find('\n') == std::string::npos);
  CHECK(contains(g.message, R"("a\nb")"));
}

TEST_CASE("online protocol: request type names") {
  CHECK(request_type_name(RequestType::kTurn) == "turn");
  CHECK(request_type_name(RequestType::kFeedback) == "feedback");
  CHECK(request_type_name(RequestType::kSave) == "save");
  CHECK(request_type_name(RequestType::kStats) == "stats");
  CHECK(kProtocolVersion == 1);
}

TEST_CASE("online protocol: interactive answers") {
  for (const char* yes : {"y", "yes", "Y", "YES", "  yes\n", "\tY "}) {
    CAPTURE(yes);
    CHECK(parse_answer(yes) == std::optional<bool>(true));
  }
  for (const char* no : {"n", "no", "N", "No", " no \r\n"}) {
    CAPTURE(no);
    CHECK(parse_answer(no) == std::optional<bool>(false));
  }
  CHECK(parse_answer("") == std::nullopt);
  CHECK(parse_answer("   \n") == std::nullopt);
  for (const char* bad : {"maybe", "yess", "ye", "nope", "1", "y y"}) {
    CAPTURE(bad);
    CHECK_THROWS_AS(parse_answer(bad), std::invalid_argument);
  }
  CHECK(grpo::test::error_of([] { parse_answer(" maybe "); }) ==
        "unknown answer \"maybe\" (expected y, yes, n or no; empty to skip)");
}

}  // TEST_SUITE
