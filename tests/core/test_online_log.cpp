// The append-only JSONL interaction log: appends, reopening, torn-line repair, damage, threads.

#include "test_util.hpp"

#include <grpo/online/interaction_log.hpp>

#include <doctest/doctest.h>

#include <set>
#include <thread>
#include <utility>

using namespace grpo::online;
using grpo::test::error_of;
using grpo::test::read_file;
using grpo::test::TempDir;
using grpo::test::write_file;
using nlohmann::json;

namespace {

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    REQUIRE(nl != std::string::npos);  // every line ends in '\n'
    lines.push_back(text.substr(pos, nl - pos));
    pos = nl + 1;
  }
  return lines;
}

}  // namespace

TEST_SUITE("online") {

TEST_CASE("online log: appends are single lines; reopening reads them back") {
  TempDir tmp;
  const std::string path = (tmp / "state/sub/log.jsonl").string();  // parents are created
  {
    InteractionLog log(path);
    CHECK(log.path() == path);
    CHECK(log.existing_records().empty());
    CHECK(log.repaired_bytes() == 0);
    log.append({{"type", "turn"}, {"id", "t1"}, {"human", "Hi"}});
    log.append({{"type", "feedback"}, {"id", "t1"}, {"approved", true}});
    log.append({{"text", "two\nlines"}});  // an escaped newline stays on its line
  }
  CHECK(read_file(path) ==
        "{\"human\":\"Hi\",\"id\":\"t1\",\"type\":\"turn\"}\n"
        "{\"approved\":true,\"id\":\"t1\",\"type\":\"feedback\"}\n"
        "{\"text\":\"two\\nlines\"}\n");
  InteractionLog log(path);
  CHECK(log.repaired_bytes() == 0);
  REQUIRE(log.existing_records().size() == 3);
  CHECK(log.existing_records()[0]["human"] == "Hi");
  CHECK(log.existing_records()[1]["approved"] == true);
  CHECK(log.existing_records()[2]["text"] == "two\nlines");
  log.append({{"n", 4}});
  CHECK(log.existing_records().size() == 3);  // records appended later are not included
  const auto all = read_log(path);
  REQUIRE(all.size() == 4);
  CHECK(all[3] == json{{"n", 4}});
}

TEST_CASE("online log: sync_through syncs once for everything appended before it") {
  TempDir tmp;
  const std::string path = (tmp / "log.jsonl").string();
  InteractionLog log(path);
  CHECK(log.syncs() == 0);
  const auto a = log.append({{"n", 1}});
  const auto b = log.append({{"n", 2}});
  CHECK(a == 8);  // {"n":1} and its newline
  CHECK(b == 16);
  log.sync_through(a);  // covers b too: one sync for the records appended together
  CHECK(log.syncs() == 1);
  log.sync_through(b);
  log.sync_through(a);
  CHECK(log.syncs() == 1);
  log.sync();  // nothing new
  CHECK(log.syncs() == 1);
  const auto c = log.append({{"n", 3}});
  log.sync_through(c);
  CHECK(log.syncs() == 2);
  CHECK(read_file(path) == "{\"n\":1}\n{\"n\":2}\n{\"n\":3}\n");
  InteractionLog reopened(path);  // positions continue from the size found
  CHECK(reopened.append({{"n", 4}}) == 32);
}

TEST_CASE("online log: threads that append and sync together share syncs and lose nothing") {
  TempDir tmp;
  const std::string path = (tmp / "log.jsonl").string();
  InteractionLog log(path);
  constexpr int kThreads = 4, kEach = 50;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&log, t] {
      for (int i = 0; i < kEach; ++i) log.sync_through(log.append({{"t", t}, {"i", i}}));
    });
  for (auto& th : threads) th.join();
  const auto all = read_log(path);
  CHECK(all.size() == static_cast<std::size_t>(kThreads * kEach));
  CHECK(log.syncs() >= 1);
  CHECK(log.syncs() <= static_cast<std::uint64_t>(kThreads * kEach));
}

TEST_CASE("online log: a torn last line is cut off and later appends start on a clean line") {
  TempDir tmp;
  const auto path = tmp / "log.jsonl";
  const std::string good = "{\"n\":1}\n{\"n\":2}\n";

  SUBCASE("a partial record") {
    write_file(path, good + "{\"n\":3,\"te");
    CHECK(read_log(path.string()).size() == 2);   // read_log ignores it...
    CHECK(read_file(path) == good + "{\"n\":3,\"te");  // ...and changes nothing
    InteractionLog log(path.string());
    CHECK(log.repaired_bytes() == 10);
    CHECK(log.existing_records().size() == 2);
    CHECK(read_file(path) == good);
    log.append({{"n", 3}});
    CHECK(read_file(path) == good + "{\"n\":3}\n");
  }
  SUBCASE("a whole record without its newline") {
    write_file(path, good + "{\"n\":3}");
    InteractionLog log(path.string());
    CHECK(log.repaired_bytes() == 7);
    CHECK(log.existing_records().size() == 2);
    log.append({{"n", 4}});
    CHECK(read_file(path) == good + "{\"n\":4}\n");
  }
  SUBCASE("a complete last line that is not a JSON object, and blank lines after it") {
    write_file(path, good + "{\"n\":3,\n\n");
    CHECK(read_log(path.string()).size() == 2);
    InteractionLog log(path.string());
    CHECK(log.repaired_bytes() == 9);
    CHECK(read_file(path) == good);
  }
  SUBCASE("a file that is only a torn line") {
    write_file(path, "{\"n\"");
    InteractionLog log(path.string());
    CHECK(log.repaired_bytes() == 4);
    CHECK(log.existing_records().empty());
    log.append({{"n", 1}});
    CHECK(read_file(path) == "{\"n\":1}\n");
  }
}

TEST_CASE("online log: blank lines are skipped, not errors") {
  TempDir tmp;
  const auto path = tmp / "log.jsonl";
  write_file(path, "{\"n\":1}\n\n  \n{\"n\":2}\n\n");
  InteractionLog log(path.string());
  CHECK(log.repaired_bytes() == 0);
  REQUIRE(log.existing_records().size() == 2);
  CHECK(log.existing_records()[1]["n"] == 2);
  CHECK(read_file(path) == "{\"n\":1}\n\n  \n{\"n\":2}\n\n");
}

TEST_CASE("online log: a malformed line before the last is an error naming path:line, nothing changed") {
  TempDir tmp;
  const auto path = tmp / "log.jsonl";
  struct Case {
    std::string text;
    std::string fragment;
  };
  for (const auto& c : std::vector<Case>{
           {"{\"n\":1}\nnot json\n{\"n\":3}\n", ":2: not a JSON object (column"},
           {"{\"n\":1}\n[1,2]\n{\"n\":3}\n", ":2: not a JSON object (got an array)"},
           {"{\"n\":1}\n\n\"text\"\n\n{\"n\":3}\n", ":3: not a JSON object (got a string)"},
           {"{\"n\":1}\n{\"n\":2\n{\"n\":3", ":2: not a JSON object"},  // damage, then a torn tail
       }) {
    CAPTURE(c.text);
    write_file(path, c.text);
    const std::string expected = path.string() + c.fragment;
    const std::string opened = error_of([&] { InteractionLog log(path.string()); });
    CHECK(opened.rfind(expected, 0) == 0);
    CHECK(opened.find('\n') == std::string::npos);
    CHECK(read_file(path) == c.text);  // byte for byte
    CHECK(error_of([&] { read_log(path.string()); }).rfind(expected, 0) == 0);
  }
}

TEST_CASE("online log: concurrent appends from 4 threads give intact lines") {
  TempDir tmp;
  const std::string path = (tmp / "log.jsonl").string();
  constexpr int kThreads = 4, kPerThread = 200;
  {
    InteractionLog log(path);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
      threads.emplace_back([&log, t] {
        for (int i = 0; i < kPerThread; ++i)
          log.append({{"thread", t}, {"i", i}, {"pad", std::string(static_cast<std::size_t>(500 + i), 'a' + t)}});
      });
    for (auto& th : threads) th.join();
  }
  const auto lines = split_lines(read_file(path));
  REQUIRE(lines.size() == kThreads * kPerThread);
  std::set<std::pair<int, int>> seen;
  std::vector<int> last(kThreads, -1);
  for (const auto& line : lines) {
    const auto j = json::parse(line);  // throws on a torn or interleaved line
    const int t = j.at("thread"), i = j.at("i");
    CHECK(j.at("pad") == std::string(static_cast<std::size_t>(500 + i), static_cast<char>('a' + t)));
    CHECK(i > last[static_cast<std::size_t>(t)]);  // each thread's records in its order
    last[static_cast<std::size_t>(t)] = i;
    seen.insert({t, i});
  }
  CHECK(seen.size() == kThreads * kPerThread);
  InteractionLog reopened(path);
  CHECK(reopened.existing_records().size() == kThreads * kPerThread);
  CHECK(reopened.repaired_bytes() == 0);
}

TEST_CASE("online log: bad UTF-8 is replaced, never thrown") {
  TempDir tmp;
  const std::string path = (tmp / "log.jsonl").string();
  {
    InteractionLog log(path);
    CHECK_NOTHROW(log.append({{"human", "bad \xff\xfe bytes"}, {"ok", "caf\xc3\xa9"}}));
  }
  CHECK(read_file(path) == "{\"human\":\"bad \xef\xbf\xbd\xef\xbf\xbd bytes\",\"ok\":\"caf\xc3\xa9\"}\n");
  InteractionLog log(path);
  REQUIRE(log.existing_records().size() == 1);
  CHECK(log.existing_records()[0]["human"] == "bad \xef\xbf\xbd\xef\xbf\xbd bytes");
  CHECK(log.existing_records()[0]["ok"] == "caf\xc3\xa9");
}

TEST_CASE("online log: a record must be an object; bad paths name themselves") {
  TempDir tmp;
  const std::string path = (tmp / "log.jsonl").string();
  InteractionLog log(path);
  CHECK_THROWS_AS(log.append(json::array({1, 2})), std::invalid_argument);
  CHECK(error_of([&] { log.append(json("text")); }).find("a record must be a JSON object, got string") !=
        std::string::npos);
  CHECK(read_file(path).empty());

  std::filesystem::create_directory(tmp / "adir");
  const std::string dir_path = (tmp / "adir").string();
  CHECK(error_of([&] { InteractionLog bad(dir_path); }).find(dir_path) != std::string::npos);
  CHECK(read_log((tmp / "missing.jsonl").string()).empty());
}

}  // TEST_SUITE

TEST_CASE("online log: zeros a crash left where records never reached the disk are skipped, whole records after them kept") {
  TempDir tmp;
  const auto path = tmp / "log.jsonl";
  // A record, a hole of zeros, a record torn before zeros, a whole record after them, a last record.
  const std::string text = std::string("{\"n\":1}\n") + std::string(12, '\0') + "{\"n\":2}\n" + "{\"n\":3,\"x\":\"ab" +
                           std::string(5, '\0') + "\n" + "{\"n\":4}\n";
  write_file(path, text);
  const auto records = read_log(path.string());
  REQUIRE(records.size() == 3);
  CHECK(records[0] == json{{"n", 1}});
  CHECK(records[1] == json{{"n", 2}});  // the whole record after the zeros
  CHECK(records[2] == json{{"n", 4}});  // the torn record 3 is gone, nothing else
  InteractionLog log(path.string());
  CHECK(log.debris_lines() == 2);
  CHECK(log.repaired_bytes() == 0);
  CHECK(log.existing_records().size() == 3);
  CHECK(read_file(path) == text);  // left as it is: only a torn tail is ever cut
  // A NUL byte inside a string is written escaped, so a record never looks like debris.
  log.append({{"s", std::string("a\0b", 3)}});
  CHECK(read_log(path.string()).back().at("s").get<std::string>() == std::string("a\0b", 3));
}
