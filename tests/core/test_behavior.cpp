// GRED's Cozmo behaviour grammar: the notes' examples, malformed behaviours, clamping to the robot's
// ranges, turning back to the person, fallbacks, and the text form round trip.

#include "test_util.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/robot/behavior.hpp>
#include <grpo/robot/behavior_library.hpp>
#include <grpo/robot/executor.hpp>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <map>
#include <set>
#include <sstream>

using grpo::robot::ActionKind;
using grpo::robot::Behavior;
using grpo::robot::BehaviorError;
using grpo::robot::CozmoLimits;
using grpo::robot::parse_behavior;

namespace {

std::string library_path() { return (grpo::test::source_dir() / "datasets" / "behaviors" / "cozmo.jsonl").string(); }

std::string error_of(const std::string& text) {
  try {
    parse_behavior(text);
  } catch (const BehaviorError& e) {
    return e.what();
  }
  return "(parsed)";
}

}  // namespace

TEST_CASE("behaviour: GRED's joy and confusion examples parse, say_text with spaces included") {
  const auto joy = parse_behavior(
      "say_text_woot!_1_1 display_oled_face_image_face17_0.2 turn_in_place_30_500 turn_in_place_-30_500 "
      "set_lift_height_0.5_0.2 display_oled_face_image_face8_1 say_text_oh! oh!_1_1");
  REQUIRE(joy.actions.size() == 7);
  CHECK(joy.actions[0].kind == ActionKind::kSay);
  CHECK(joy.actions[0].text == "woot!");
  CHECK(joy.actions[0].flag_a);
  CHECK(joy.actions[0].flag_b);
  CHECK(joy.actions[1].kind == ActionKind::kFace);
  CHECK(joy.actions[1].face == 17);
  CHECK(joy.actions[1].seconds == 0.2);
  CHECK(joy.actions[3].kind == ActionKind::kTurn);
  CHECK(joy.actions[3].amount == -30);
  CHECK(joy.actions[3].rate == 500);
  CHECK(joy.actions[4].kind == ActionKind::kLift);
  CHECK(joy.actions[4].amount == 0.5);
  CHECK(joy.actions[6].text == "oh! oh!");

  const auto confusion = parse_behavior(
      "display_oled_face_image_face7_1 say_text_oh_1_0 set_head_angle_-30_1 set_lift_height_0.75_0.2 "
      "display_oled_face_image_face6_1 say_text_boo hoo!_1_1");
  REQUIRE(confusion.actions.size() == 6);
  CHECK(confusion.actions[1].text == "oh");
  CHECK(confusion.actions[1].flag_a);
  CHECK_FALSE(confusion.actions[1].flag_b);
  CHECK(confusion.actions[2].kind == ActionKind::kHead);
  CHECK(confusion.actions[2].amount == -30);
  CHECK(confusion.actions[2].seconds == 1);
  CHECK(confusion.actions[5].text == "boo hoo!");

  // Underscores and digits inside speech: the first _{0|1}_{0|1} before whitespace ends it.
  const auto tricky = parse_behavior("say_text_room_101 is here_0_1   drive_straight_-100_150");
  REQUIRE(tricky.actions.size() == 2);
  CHECK(tricky.actions[0].text == "room_101 is here");
  CHECK_FALSE(tricky.actions[0].flag_a);
  CHECK(tricky.actions[0].flag_b);
  CHECK(tricky.actions[1].kind == ActionKind::kDrive);
  CHECK(tricky.actions[1].amount == -100);
}

TEST_CASE("behaviour: the text form reads back to the same behaviour") {
  const std::string text =
      "say_text_oh! oh!_1_1 display_oled_face_image_face17_0.2 turn_in_place_-30.25_500 drive_straight_100_50 "
      "set_head_angle_44.5_1 set_lift_height_0.75_0.2";
  const auto b = parse_behavior(text);
  CHECK(grpo::robot::to_string(b) == text);
  CHECK(parse_behavior(grpo::robot::to_string(b)) == b);
  // Any decimal the parser takes reads back exactly.
  const auto tiny = parse_behavior("turn_in_place_0.00000000001_100 set_head_angle_-12.3456789012345_0.25");
  CHECK(parse_behavior(grpo::robot::to_string(tiny)) == tiny);
  CHECK(grpo::robot::to_string(tiny).find("0.00000000001") != std::string::npos);
  for (std::size_t k = 0; k < 6; ++k) {
    const auto f = grpo::robot::fallback_behavior(k);
    CHECK(parse_behavior(grpo::robot::to_string(f)) == f);
    auto copy = f;
    CHECK(grpo::robot::clamp_behavior(copy, CozmoLimits()).empty());  // fallbacks are in range and face home
  }
  CHECK_THROWS_AS(grpo::robot::fallback_behavior(6), std::out_of_range);
}

TEST_CASE("behaviour: malformed behaviours are refused with the token and what was expected") {
  CHECK(error_of("") == "the behaviour is empty");
  CHECK(error_of("   \n ") == "the behaviour is empty");
  CHECK(error_of("wave_hand_1_2") ==
        "behaviour token 1 'wave_hand_1_2': not one of the six actions (display_oled_face_image_face, say_text, "
        "turn_in_place, drive_straight, set_head_angle, set_lift_height)");
  CHECK(error_of("say_text_hi_1_1 turn_in_place_30") ==
        "behaviour token 2 'turn_in_place_30': turn_in_place needs two decimal numbers {degrees}_{speed}");
  CHECK(error_of("turn_in_place_30_500_1").find("needs two decimal numbers") != std::string::npos);
  CHECK(error_of("set_head_angle_abc_1").find("token 1") != std::string::npos);
  CHECK(error_of("set_head_angle_1e3_1").find("needs two decimal numbers") != std::string::npos);  // no exponents
  CHECK(error_of("set_lift_height_nan_1").find("needs two decimal numbers") != std::string::npos);
  CHECK(error_of("display_oled_face_image_face2.5_1") ==
        "behaviour token 1 'display_oled_face_image_face2.5_1': the face image is not a whole number");
  CHECK(error_of("say_text_hello there") ==
        "behaviour token 1 'say_text_hello': say_text needs {text}_{a}_{b} with a and b 0 or 1 (the token is incomplete)");
  CHECK(error_of("say_text_hi_2_1").find("incomplete") != std::string::npos);
  CHECK(error_of("say_text__1_1") == "behaviour token 1 'say_text__1_1': say_text has no text");
  CHECK(error_of("say_text_a\x01" "b_1_1").find("control character") != std::string::npos);
  // The token number counts from 1 over the whole behaviour.
  try {
    parse_behavior("say_text_hi_1_1 set_lift_height_0_1 drive_straight_x_1");
    FAIL("parsed");
  } catch (const BehaviorError& e) {
    CHECK(e.token() == 3);
  }
}

TEST_CASE("behaviour: values are clamped to Cozmo's ranges, each change noted, and the robot turns back") {
  auto b = parse_behavior(
      "set_head_angle_60_1 set_lift_height_1.5_0 display_oled_face_image_face13_9 turn_in_place_720_900 "
      "drive_straight_500_-300 turn_in_place_90_-100");
  const auto notes = grpo::robot::clamp_behavior(b, CozmoLimits());
  REQUIRE(b.actions.size() == 7);  // + the turn back
  CHECK(b.actions[0].amount == 44.5);
  CHECK(b.actions[1].amount == 1);
  CHECK(b.actions[1].seconds == doctest::Approx(0.1));
  CHECK(b.actions[2].face == 13);  // in range (the data has no face 13, the robot has one)
  CHECK(b.actions[2].seconds == 5);
  CHECK(b.actions[3].amount == 360);
  CHECK(b.actions[3].rate == 500);
  CHECK(b.actions[4].amount == 300);
  CHECK(b.actions[4].rate == 200);
  CHECK(b.actions[5].rate == 100);
  // Net rotation 360 + 90 = 450 = +90: a final -90 degree turn at the last turn's speed.
  CHECK(b.actions[6].kind == ActionKind::kTurn);
  CHECK(b.actions[6].amount == -90);
  CHECK(b.actions[6].rate == 100);
  REQUIRE(notes.size() == 11);
  CHECK(notes[0] == "action 1 set_head_angle: 60 degrees -> 44.5");
  CHECK(notes.back() == "turned back -90 degrees at the end to face the person again");

  // Too long: speech cut at a word, the tail of a long behaviour dropped (room kept for the turn back).
  CozmoLimits lim;
  lim.text_max_chars = 12;
  lim.actions_max = 3;
  auto c = parse_behavior("say_text_hello there my friend_1_1 turn_in_place_30_100 set_lift_height_0_1 set_head_angle_0_1");
  grpo::robot::clamp_behavior(c, lim);
  REQUIRE(c.actions.size() == 3);
  CHECK(c.actions[0].text == "hello there");
  auto spaced = parse_behavior("say_text_hi    there you_1_1");
  lim.text_max_chars = 5;
  grpo::robot::clamp_behavior(spaced, lim);
  CHECK(spaced.actions[0].text == "hi");  // no trailing spaces: it reads back the same
  CHECK(parse_behavior(grpo::robot::to_string(spaced)) == spaced);
  CHECK(c.actions[1].amount == 30);
  CHECK(c.actions[2].amount == -30);  // turned back

  // Nothing to change: no notes, no turn.
  auto ok = parse_behavior("turn_in_place_90_100 turn_in_place_-90_100 say_text_hi_1_1");
  CHECK(grpo::robot::clamp_behavior(ok, CozmoLimits()).empty());
  CHECK(ok.actions.size() == 3);
}

TEST_CASE("behaviour: an unparsable behaviour (a GRED model's broken output) becomes the emotion's fallback") {
  std::vector<std::string> notes;
  const auto b = grpo::robot::parse_or_fallback("say_text_yay!_1_1 turn_in_place_30", 4, CozmoLimits(), &notes);
  CHECK(b == grpo::robot::fallback_behavior(4));
  REQUIRE(notes.size() == 1);
  CHECK(notes[0].find("behaviour token 2") == 0);
  CHECK(notes[0].find("the fallback behaviour is used") != std::string::npos);
  notes.clear();
  const auto good = grpo::robot::parse_or_fallback("set_head_angle_50_1", 0, CozmoLimits(), &notes);
  CHECK(good.actions[0].amount == 44.5);
  CHECK(notes.size() == 1);
}

TEST_CASE("behaviour: the shipped library has at least 20 distinct, in-range behaviours per emotion") {
  const auto labels = grpo::data::LabelSet::paper_default();
  std::istringstream in(grpo::test::read_file(library_path()));
  std::map<int, int> per_emotion;
  std::set<std::string> seen;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    CAPTURE(line_no);
    const auto j = nlohmann::json::parse(line);
    CHECK(j.size() == 2);
    const int k = labels.index_of(j.at("emotion").get<std::string>());
    const auto text = j.at("behavior").get<std::string>();
    auto b = parse_behavior(text);
    CHECK(grpo::robot::to_string(b) == text);       // written in the canonical form
    CHECK(grpo::robot::clamp_behavior(b, CozmoLimits()).empty());  // in range, ends facing the person
    CHECK(seen.insert(text).second);
    ++per_emotion[k];
  }
  REQUIRE(per_emotion.size() == 6);
  for (const auto& [k, n] : per_emotion) {
    CAPTURE(k);
    CHECK(n >= 20);
  }
}

TEST_CASE("behaviour library: loading is strict and names the file and line") {
  const auto labels = grpo::data::LabelSet::paper_default();
  const auto lib = grpo::robot::BehaviorLibrary::load(library_path(), labels);
  CHECK(lib.num_emotions() == 6);
  CHECK(lib.behaviors(4).size() == 24);
  CHECK_THROWS_AS(lib.behaviors(6), std::out_of_range);

  grpo::test::TempDir dir;
  const auto load = [&](const std::string& text) -> std::string {
    grpo::test::write_file(dir / "b.jsonl", text);
    try {
      grpo::robot::BehaviorLibrary::load((dir / "b.jsonl").string(), labels);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(loaded)";
  };
  std::string all;  // one valid line per emotion
  for (const auto& name : labels.names()) all += R"({"emotion": ")" + name + R"(", "behavior": "say_text_hi_1_1"})" + "\n";
  CHECK(load(all) == "(loaded)");
  const auto file = (dir / "b.jsonl").string();
  CHECK(load(all + "{oops\n") == file + ":7: not a JSON object");
  CHECK(load(all + R"({"emotion": "neutral", "behavior": "say_text_hi_1_1"})") == file + ":7: unknown emotion 'neutral'");
  CHECK(load(all + R"({"emotion": "Joy/Hope", "behavior": "say_text_hi_1_1", "x": 1})") == file + ":7: unknown key 'x'");
  CHECK(load(all + R"({"emotion": "joy_hope"})") == file + ":7: expected {\"emotion\": LABEL, \"behavior\": TEXT}");
  CHECK(load(all + R"({"emotion": "joy_hope", "behavior": "turn_in_place_30"})").find(file + ":7: behaviour token 1") == 0);
  CHECK(load(R"({"emotion": "joy_hope", "behavior": "say_text_hi_1_1"})") == file + ": no behaviour for emotion 'anger_frustration'");
  CHECK(load("").find("no behaviour for emotion") != std::string::npos);
}

TEST_CASE("behaviour synthesis: new behaviours from the emotion's own segments, never a recent one again") {
  const auto labels = grpo::data::LabelSet::paper_default();
  const auto lib = grpo::robot::BehaviorLibrary::load(library_path(), labels);
  const std::size_t joy = 4;
  std::set<std::string> library_tokens;
  for (const auto& b : lib.behaviors(joy))
    for (const auto& a : b.actions) library_tokens.insert(grpo::robot::to_string(a));
  grpo::robot::BehaviorSynthesizer synth(lib, grpo::robot::SynthesisOptions().seed(5).history(8).max_overlap(0.5));
  std::vector<std::string> made;
  int novel = 0;
  for (int t = 0; t < 60; ++t) {
    auto b = synth.next(joy);
    const auto text = grpo::robot::to_string(b);
    CAPTURE(text);
    CHECK(parse_behavior(text) == b);
    auto copy = b;
    CHECK(grpo::robot::clamp_behavior(copy, CozmoLimits()).empty());  // in range, facing the person
    for (std::size_t k = 0; k < b.actions.size(); ++k) {
      const bool turn_back = k + 1 == b.actions.size() && b.actions[k].kind == ActionKind::kTurn;
      if (!turn_back) CHECK(library_tokens.count(grpo::robot::to_string(b.actions[k])) == 1);
    }
    for (std::size_t back = 1; back <= 8 && back <= made.size(); ++back) CHECK(made[made.size() - back] != text);
    novel += synth.last_overlap() <= 0.5;
    made.push_back(text);
  }
  CHECK(novel >= 55);  // the novelty rule is met nearly always with 24 behaviours to draw from
  // The same seed gives the same behaviours.
  grpo::robot::BehaviorSynthesizer again(lib, grpo::robot::SynthesisOptions().seed(5).history(8).max_overlap(0.5));
  for (int t = 0; t < 5; ++t) CHECK(grpo::robot::to_string(again.next(joy)) == made[static_cast<std::size_t>(t)]);
  CHECK_THROWS_AS(synth.next(9), std::out_of_range);
  CHECK_THROWS_AS(grpo::robot::BehaviorSynthesizer(lib, grpo::robot::SynthesisOptions().attempts(0)), std::invalid_argument);
  // Overlap is a Jaccard index of action tokens.
  const auto a = parse_behavior("say_text_hi_1_1 set_lift_height_1_0.2");
  const auto b = parse_behavior("say_text_hi_1_1 set_head_angle_0_1");
  CHECK(grpo::robot::action_overlap(a, b) == doctest::Approx(1.0 / 3.0));
  CHECK(grpo::robot::action_overlap(a, a) == 1.0);
}

TEST_CASE("dry run: a known behaviour's timeline, with durations from speeds, lengths and seconds") {
  const auto b = parse_behavior(
      "display_oled_face_image_face17_1 say_text_yay!_1_1 turn_in_place_90_180 drive_straight_-100_50 "
      "set_head_angle_-20_0.5 set_lift_height_0.75_0.2");
  std::ostringstream out;
  grpo::robot::DryRunExecutor robot(out);
  const auto steps = robot.execute(b);
  REQUIRE(steps.size() == 6);
  CHECK(steps[1].duration == doctest::Approx(0.4));   // 4 characters: the minimum
  CHECK(steps[2].start == doctest::Approx(1.4));
  CHECK(steps[2].duration == doctest::Approx(0.5));   // 90 degrees at 180/s
  CHECK(steps[3].duration == doctest::Approx(2.0));   // 100 mm at 50 mm/s
  CHECK(steps[5].start == doctest::Approx(4.4));
  CHECK(out.str() ==
        "  0.00 s  +1.00 s  face   image 17\n"
        "  1.00 s  +0.40 s  say    \"yay!\"\n"
        "  1.40 s  +0.50 s  turn   +90 degrees at 180 degrees/s\n"
        "  1.90 s  +2.00 s  drive  -100 mm at 50 mm/s\n"
        "  3.90 s  +0.50 s  head   to -20 degrees\n"
        "  4.40 s  +0.20 s  lift   to 75% of its height\n");
  grpo::robot::TimingOptions slow;
  slow.speech_seconds_per_char = 0.5;
  CHECK(grpo::robot::timeline(b, slow)[1].duration == doctest::Approx(2.0));
}
