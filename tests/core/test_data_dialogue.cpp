// Dialogue records: the classifier input text, JSONL and CSV readers (good files and every
// error naming its line), and the atomic JSONL writer.

#include "test_util.hpp"

#include <grpo/data/dialogue.hpp>

#include <doctest/doctest.h>

#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>

using namespace grpo::data;
using grpo::test::TempDir;

namespace {

using grpo::test::error_of;

void check_error(const std::function<void()>& f, const std::string& where, const std::string& what) {
  const std::string msg = error_of(f);
  INFO("message: " << msg);
  CHECK(msg.rfind(where, 0) == 0);  // starts with FILE:LINE:
  CHECK(msg.find(what) != std::string::npos);
}

const LabelSet& labels() {
  static const LabelSet l = LabelSet::paper_default();
  return l;
}

}  // namespace

TEST_SUITE("data") {

TEST_CASE("data dialogue: format_text is the paper's HUMAN/ROBOT template") {
  const DialogueRecord r{"x", "Should we draw a circle?", "Together? Yes! Let's color them!", 4, "drawing shapes",
                         "question"};
  CHECK(format_text(r) == "HUMAN: Should we draw a circle? ROBOT: Together? Yes! Let's color them!");
  CHECK(format_text("hi", "yay") == "HUMAN: hi ROBOT: yay");
}

TEST_CASE("data dialogue: a good JSONL file with every label spelling") {
  const std::string text =
      "\xEF\xBB\xBF{\"id\": \"a\", \"human\": \"Should we draw a circle?\", \"robot\": \"Yay!\", \"emotion\": \"joy_hope\", "
      "\"topic\": \"drawing shapes\", \"style\": \"question\"}\r\n"
      "\n"
      "   \n"
      "{\"human\": \" Look! \", \"robot\": \"Eek!\", \"emotion\": \" Disgust/Surprise/Fear \", \"extra\": 7}\n"
      "{\"id\": \"c\", \"human\": \"Thanks\", \"robot\": \"Okay.\", \"emotion\": \"UNDERSTANDING_GRATITUDE\", "
      "\"topic\": null}";
  const auto recs = parse_jsonl(text, labels(), "dir/my_data.jsonl");
  REQUIRE(recs.size() == 3);
  CHECK(recs[0] == DialogueRecord{"a", "Should we draw a circle?", "Yay!", 4, "drawing shapes", "question"});
  CHECK(recs[1].id == "my_data:4");  // default id: file stem and line
  CHECK(recs[1].human == "Look!");   // surrounding whitespace trimmed
  CHECK(recs[1].emotion == 2);
  CHECK(recs[1].topic.empty());
  CHECK(recs[2].emotion == 5);
}

TEST_CASE("data dialogue: each bad JSONL record is an error naming file:line") {
  const std::string good = R"({"human": "hi", "robot": "yay", "emotion": "joy_hope"})";
  auto parse = [&](const std::string& bad_line) {
    return [=] { parse_jsonl(good + "\n\n" + bad_line + "\n" + good, labels(), "d.jsonl"); };
  };
  check_error(parse(R"({"human": "hi", "robot": "yay", "emotion": "joy_hope")"), "d.jsonl:3:", "malformed JSON");
  check_error(parse(R"({"human": "hi", "emotion": "joy_hope"})"), "d.jsonl:3:", "missing field 'robot'");
  check_error(parse(R"({"robot": "hi", "emotion": "joy_hope"})"), "d.jsonl:3:", "missing field 'human'");
  check_error(parse(R"({"human": "hi", "robot": "yay"})"), "d.jsonl:3:", "missing field 'emotion'");
  check_error(parse(R"({"human": "   ", "robot": "yay", "emotion": "joy_hope"})"), "d.jsonl:3:", "empty human utterance");
  check_error(parse(R"({"human": "hi", "robot": "", "emotion": "joy_hope"})"), "d.jsonl:3:", "empty robot utterance");
  check_error(parse(R"({"human": "hi", "robot": "yay", "emotion": "happy"})"), "d.jsonl:3:",
              "unknown emotion label 'happy'; valid labels: 'anger_frustration'");
  check_error(parse(R"({"human": "hi", "robot": "yay", "emotion": 4})"), "d.jsonl:3:",
              "field 'emotion' must be a string, got 4");
  check_error(parse(R"(["hi", "yay"])"), "d.jsonl:3:", "expected a JSON object");
  check_error([&] { parse_jsonl(R"({"id": "x", "human": "a", "robot": "b", "emotion": "joy_hope"})"
                                "\n"
                                R"({"id": "x", "human": "c", "robot": "d", "emotion": "joy_hope"})",
                                labels(), "d.jsonl"); },
              "d.jsonl:2:", "duplicate id 'x' (first used on line 1)");
}

TEST_CASE("data dialogue: a good CSV file with RFC 4180 quoting") {
  const std::string text =
      "\xEF\xBB\xBF" "emotion,Human,robot,note,id\r\n"
      "joy_hope,\"Should we draw a circle, now?\",\"Together? Yes! Let's color them!\",x,a\r\n"
      "Anger/Frustration,\"She said \"\"no\"\"\",\"Grr!\nMine!\",,b\n"
      "\n"
      "interest_desire,What is that?,Ooh!,\"\",c";
  const auto recs = parse_csv(text, labels(), "d.csv");
  REQUIRE(recs.size() == 3);
  CHECK(recs[0] == DialogueRecord{"a", "Should we draw a circle, now?", "Together? Yes! Let's color them!", 4, "", ""});
  CHECK(recs[1].human == "She said \"no\"");
  CHECK(recs[1].robot == "Grr!\nMine!");
  CHECK(recs[1].emotion == 0);
  CHECK(recs[2].id == "c");
  CHECK(recs[2].emotion == 3);

  // Without an id column, ids come from the physical line where each row starts.
  const auto no_ids = parse_csv("human,robot,emotion,topic,style\n\"a\nb\",c,joy_hope,food,game\nd,e,joy_hope,,\n",
                                labels(), "data/x.csv");
  REQUIRE(no_ids.size() == 2);
  CHECK(no_ids[0].id == "x:2");
  CHECK(no_ids[0].topic == "food");
  CHECK(no_ids[0].style == "game");
  CHECK(no_ids[1].id == "x:4");
}

TEST_CASE("data dialogue: each bad CSV row is an error naming file:line") {
  const std::string header = "id,human,robot,emotion\n";
  check_error([&] { parse_csv("id,human,emotion\n1,hi,joy_hope\n", labels(), "d.csv"); }, "d.csv:1:",
              "no 'robot' column");
  check_error([&] { parse_csv("human,robot,emotion,Human\n", labels(), "d.csv"); }, "d.csv:1:",
              "column 'human' appears twice");
  check_error([&] { parse_csv("", labels(), "d.csv"); }, "d.csv:1:", "empty CSV file");
  check_error([&] { parse_csv(header + "1,hi,yay,joy_hope\n2,hi,yay\n", labels(), "d.csv"); }, "d.csv:3:",
              "row has 3 fields, the header has 4");
  check_error([&] { parse_csv(header + "1,\"a\nb\",yay,joy_hope\n2,hi,yay,sad\n", labels(), "d.csv"); }, "d.csv:4:",
              "unknown emotion label 'sad'");
  check_error([&] { parse_csv(header + "1,hi,yay,joy_hope\n2,\"hi,yay,joy_hope\n3,a,b,joy_hope\n", labels(), "d.csv"); },
              "d.csv:3:", "unterminated quoted field");
  check_error([&] { parse_csv(header + "1,\"hi\"x,yay,joy_hope\n", labels(), "d.csv"); }, "d.csv:2:",
              "after a closing quote");
  check_error([&] { parse_csv(header + "1,h\"i,yay,joy_hope\n", labels(), "d.csv"); }, "d.csv:2:",
              "inside an unquoted field");
  check_error([&] { parse_csv(header + "1, ,yay,joy_hope\n", labels(), "d.csv"); }, "d.csv:2:", "empty human utterance");
  check_error([&] { parse_csv(header + "1,hi,yay,\n", labels(), "d.csv"); }, "d.csv:2:", "empty emotion label");
  check_error([&] { parse_csv(header + "1,hi,yay,joy_hope\n1,ho,yay,joy_hope\n", labels(), "d.csv"); }, "d.csv:3:",
              "duplicate id '1'");
}

TEST_CASE("data dialogue: files are read by extension; write_jsonl round-trips atomically") {
  TempDir dir;
  const std::vector<DialogueRecord> recs{
      {"r1", "Should we draw a circle?", "Together? Yes! Let's color them!", 4, "drawing shapes", "question"},
      {"r2", "Héllo \"friend\"", "Eek!\tNo!", 2, "", ""},
  };
  const auto path = (dir / "out.jsonl").string();
  write_jsonl(path, recs, labels());
  CHECK(read_dialogues(path, labels()) == recs);
  const std::string text = grpo::test::read_file(path);
  CHECK(text.rfind(R"({"id":"r1","human":"Should we draw a circle?","robot":"Together? Yes! Let's color them!",)"
                   R"("emotion":"joy_hope","topic":"drawing shapes","style":"question"})" "\n", 0) == 0);
  CHECK(text.find("\"disgust_surprise_alarm_fear\"") != std::string::npos);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++files;
  CHECK(files == 1);  // no temporary file left behind

  grpo::test::write_file(dir / "in.CSV", "human,robot,emotion\nhi,yay,Joy/Hope\n");
  const auto from_csv = read_dialogues((dir / "in.CSV").string(), labels());
  REQUIRE(from_csv.size() == 1);
  CHECK(from_csv[0].emotion == 4);

  grpo::test::write_file(dir / "in.txt", "x");
  check_error([&] { read_dialogues((dir / "in.txt").string(), labels()); }, (dir / "in.txt").string(),
              "unknown data file extension '.txt'");
  check_error([&] { read_jsonl((dir / "missing.jsonl").string(), labels()); }, "cannot read", "missing.jsonl");

  std::vector<DialogueRecord> bad{{"z", "a", "b", 6, "", ""}};
  CHECK_THROWS_AS(write_jsonl(path, bad, labels()), std::invalid_argument);
  CHECK(read_dialogues(path, labels()) == recs);  // the old file is untouched
}

}  // TEST_SUITE
