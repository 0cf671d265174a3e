// Retico's ZeroMQ wire format, byte for byte as Retico's own bridge writes it (the exact frames of
// ../shared/notes/ecosystem.md), spoken yes/no answers told apart from dialogue turns, and the
// robot's reply responders.

#include <grpo/robot/responder.hpp>
#include <grpo/robot/retico_wire.hpp>
#include <grpo/robot/spoken_feedback.hpp>

#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <sstream>

using grpo::robot::format_retico_frame;
using grpo::robot::parse_retico_frame;
using grpo::robot::ReticoMessage;
using grpo::robot::UpdateType;

namespace {

std::string parse_error(const std::string& frame) {
  try {
    parse_retico_frame(frame);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(parsed)";
}

}  // namespace

TEST_CASE("retico: Retico's exact frames parse and are written back byte for byte") {
  const std::string frame =
      R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", "message": "hello", "update_type": "UpdateType.ADD"})";
  const auto m = parse_retico_frame(frame);
  CHECK(m.topic == "asr");
  CHECK(m.originating_time == "2026-12-13T00:14:51.697636");
  CHECK(m.message == "hello");
  CHECK(m.update_type == UpdateType::kAdd);
  CHECK(format_retico_frame(m) == frame);

  // Non-ASCII is escaped as Python's json.dumps does.
  ReticoMessage h{"asr", "2026-12-13T00:14:51.697636", "h\xc3\xa9llo", UpdateType::kCommit};
  CHECK(format_retico_frame(h) ==
        R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", "message": "h\u00e9llo", "update_type": "UpdateType.COMMIT"})");
  CHECK(parse_retico_frame(format_retico_frame(h)).message == "h\xc3\xa9llo");

  // A rich payload keeps its key order and Python's separators; floats are written as Python does.
  ReticoMessage rich{"emotion", "2026-12-13T00:14:52.000001",
                     nlohmann::ordered_json{{"id", "t7"}, {"emotion", "Joy/Hope"}, {"p", 1.0}, {"c", {1, 2}}},
                     UpdateType::kAdd};
  const auto text = format_retico_frame(rich);
  CHECK(text ==
        R"(emotion_!_{"originatingTime": "2026-12-13T00:14:52.000001", "message": {"id": "t7", "emotion": "Joy/Hope", "p": 1.0, "c": [1, 2]}, "update_type": "UpdateType.ADD"})");
  CHECK(format_retico_frame(parse_retico_frame(text)) == text);
  CHECK(grpo::robot::python_json_dumps(nlohmann::ordered_json{{"a", "line\nbreak \"q\""}}) == R"({"a": "line\nbreak \"q\""})");
  // Floats as Python's repr writes them: fixed from 1e-4 up to 1e16, exponent form outside.
  const std::vector<std::pair<double, std::string>> floats = {
      {1.0, "1.0"}, {0.1, "0.1"}, {-2.5, "-2.5"}, {1e15, "1000000000000000.0"}, {1e16, "1e+16"},
      {1.5e-5, "1.5e-05"}, {0.0001, "0.0001"}, {123456.789, "123456.789"}, {1e22, "1e+22"}, {-1e-7, "-1e-07"}};
  for (const auto& [v, text] : floats) {
    CAPTURE(text);
    CHECK(grpo::robot::python_json_dumps(nlohmann::ordered_json(v)) == text);
  }

  // Split on the first _!_ only (what Retico's reader does); topics match by prefix, not here.
  CHECK(parse_retico_frame(R"(refer_!_{"message": "a_!_b", "update_type": "UpdateType.REVOKE"})").message == "a_!_b");
  CHECK(parse_retico_frame(R"(refer_!_{"message": "x", "update_type": "UpdateType.UPDATE"})").update_type == UpdateType::kUpdate);
  const auto now = grpo::robot::retico_time_now();
  CHECK(now.size() == 26);
  CHECK(now[10] == 'T');
  CHECK(now[19] == '.');
}

TEST_CASE("retico: malformed frames are refused with the reason, and unsafe frames are never written") {
  CHECK(parse_error("no separator") == "Retico frame without the '_!_' separator");
  CHECK(parse_error(R"(_!_{"message": "x", "update_type": "UpdateType.ADD"})") == "Retico frame with an empty topic");
  CHECK(parse_error("asr_!_{oops") == "Retico frame on topic 'asr': the part after '_!_' is not JSON");
  CHECK(parse_error("asr_!_[1, 2]") == "Retico frame on topic 'asr': not a JSON object");
  CHECK(parse_error(R"(asr_!_{"message": "x"})") == "Retico frame on topic 'asr': no update_type");
  CHECK(parse_error(R"(asr_!_{"update_type": "UpdateType.ADD"})") == "Retico frame on topic 'asr': no message");
  CHECK(parse_error(R"(asr_!_{"message": "x", "update_type": "ADD"})").find("unknown update_type 'ADD'") == 0);
  CHECK(parse_error("asr_!_{\"message\": \"\xff\", \"update_type\": \"UpdateType.ADD\"}").find("is not JSON") != std::string::npos);

  ReticoMessage bad{"asr", "2026-12-13T00:14:51.697636", "a_!_b", UpdateType::kAdd};
  CHECK_THROWS_WITH_AS(format_retico_frame(bad), "a Retico payload must not hold '_!_' (Retico's reader splits on it and dies)",
                       std::invalid_argument);
  bad.message = "fine";
  bad.topic = "a_!_b";
  CHECK_THROWS_AS(format_retico_frame(bad), std::invalid_argument);
  bad.topic = "x_!";  // with the separator it would read x_!_!_{...}: split after "x"
  CHECK_THROWS_AS(format_retico_frame(bad), std::invalid_argument);
  bad.topic = "";
  CHECK_THROWS_AS(format_retico_frame(bad), std::invalid_argument);
  bad.topic = "asr";
  bad.message = "\xff";
  CHECK_THROWS_WITH_AS(format_retico_frame(bad), "a Retico frame's text is not valid UTF-8", std::invalid_argument);
  bad.message = std::nan("");
  CHECK_THROWS_AS(format_retico_frame(bad), std::invalid_argument);
}

TEST_CASE("spoken feedback: whole-utterance answers are recognised, everything else is a turn") {
  using grpo::robot::spoken_feedback;
  for (const char* yes : {"yes", "Yes!", "yeah", "That was right.", "that's right", "THAT'S RIGHT, robot", "um, yes",
                          "correct", "Good job!", "you got it", "Well done!", "well done, robot", "well, yes"}) {
    CAPTURE(yes);
    CHECK(spoken_feedback(yes) == std::optional<bool>(true));
  }
  for (const char* no : {"no", "No.", "nope", "wrong", "That was wrong!", "that's not right", "oh no, that was wrong",
                         "not really", "Wrong, Cozmo"}) {
    CAPTURE(no);
    CHECK(spoken_feedback(no) == std::optional<bool>(false));
  }
  for (const char* turn : {"no I want the red one", "yes let's play again", "is that right?x", "", "   ", "what?",
                           "right now I am sad", "robot"}) {
    CAPTURE(turn);
    CHECK_FALSE(spoken_feedback(turn).has_value());
  }
  CHECK(grpo::robot::normalize_utterance("  That's   RIGHT!! ") == "thats right");
}

TEST_CASE("responders: toddler replies are short and fit the utterance; a command's first line is the reply") {
  grpo::robot::ToddlerResponder toddler(3);
  for (const char* human : {"Should we draw a circle?", "I lost my red crayon", "Look at the big dog", "Hi!",
                            "Can we play with the ball together today, please, robot, can we, can we?"}) {
    CAPTURE(human);
    const auto r = toddler.reply(human);
    std::istringstream words(r);
    std::size_t n = 0;
    for (std::string w; words >> w;) ++n;
    CHECK(n >= 1);
    CHECK(n <= 10);
  }
  grpo::robot::ToddlerResponder a(9), b(9);
  CHECK(a.reply("Look at the big dog") == b.reply("Look at the big dog"));  // seeded
  const auto sad = grpo::robot::ToddlerResponder(1).reply("I lost my red crayon");
  CHECK((sad == "Oh no... Hug?" || sad == "Sad? Me help!" || sad == "Oh no. Poor you." || sad == "Aww. Me sad too."));
  CHECK(grpo::robot::ToddlerResponder(1).reply("the big dog").find("Dog") != std::string::npos);
  CHECK(grpo::robot::ToddlerResponder(1).reply("un café crème").find("Crème") != std::string::npos);  // accents kept
  CHECK(grpo::robot::ToddlerResponder(1).reply("ein Käsebrot").find("Käsebrot") != std::string::npos);
  // Typographic punctuation breaks words as ASCII does: "it’s" is a stop word, "ball…" is "ball".
  CHECK(grpo::robot::ToddlerResponder(1).reply("it’s my ball…").find("Ball") != std::string::npos);
  CHECK(grpo::robot::ToddlerResponder(1).reply("it’s my ball…").find("…") == std::string::npos);
  CHECK(grpo::robot::ToddlerResponder(1).reply("the\u00a0dog").find("Dog") != std::string::npos);
  CHECK(grpo::robot::first_words("  one two   three four ", 3) == "one two three");

  // An external command (ChildLM's place): the utterance on stdin, the first output line back.
  grpo::robot::CommandResponder echo({"sh", "-c", "read line; echo \"Yes! $line and more words than ten here now ok cut\""});
  CHECK(echo.reply("Ball?") == "Yes! Ball? and more words than ten here now ok");  // ten words
  grpo::robot::CommandResponder failing({"sh", "-c", "exit 3"});
  CHECK_THROWS_WITH_AS(failing.reply("hi"), "reply command 'sh': exited with status 3", std::runtime_error);
  grpo::robot::CommandResponder silent({"sh", "-c", "echo"});
  CHECK_THROWS_WITH_AS(silent.reply("hi"), "reply command 'sh': printed no reply", std::runtime_error);
  grpo::robot::CommandResponder slow({"sh", "-c", "sleep 5"}, 200);
  CHECK_THROWS_WITH_AS(slow.reply("hi"), "reply command 'sh': no reply within 200 ms", std::runtime_error);
  // A command that prints its line and then hangs is killed at the deadline; the line still counts.
  grpo::robot::CommandResponder lingering({"sh", "-c", "echo Hi there; sleep 30"}, 300);
  const auto t0 = std::chrono::steady_clock::now();
  CHECK(lingering.reply("hi") == "Hi there");
  CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5));
  // One that never reads its input is no problem either.
  grpo::robot::CommandResponder deaf({"sh", "-c", "exec 0<&-; echo Ok"});
  CHECK(deaf.reply(std::string(100000, 'a')) == "Ok");
  grpo::robot::CommandResponder missing({"/nonexistent/childlm"});
  CHECK_THROWS_WITH_AS(missing.reply("hi"), "reply command '/nonexistent/childlm': cannot start: No such file or directory", std::runtime_error);
}
