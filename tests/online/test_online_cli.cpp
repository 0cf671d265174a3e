// `grpo online` as a process: the JSONL protocol through a pipe, --no-update, the interactive
// mode, and fault injection (SIGKILL at named points, then a restart that loses no answer).

#include "online/online_test_util.hpp"

#include <grpo/online/emotion_manager.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <random>
#include <filesystem>
#include <set>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

using grpo::test::quote;
using grpo::test::TempDir;
using nlohmann::json;

namespace {

std::string online_command(const std::filesystem::path& state, const std::string& extra = "") {
  const auto model = grpo::test::test_model_dir();
  return grpo::test::cli() + " online --policy " + quote(model / "policy") + " --init-adapters " +
         quote(model / "grpo") + " --state " + quote(state) + " --threads 1 " + extra;
}

// n turns from the grpo split, each followed by its feedback (approved when the index is even).
std::vector<json> dialogue(int n, const std::string& prefix = "t") {
  const auto records = grpo::test::split_records("grpo");
  std::vector<json> lines;
  for (int i = 0; i < n; ++i) {
    const auto id = prefix + std::to_string(i);
    lines.push_back(grpo::test::turn_line(records[static_cast<std::size_t>(i)], id));
    lines.push_back(grpo::test::feedback_line(id, i % 2 == 0));
  }
  return lines;
}

}  // namespace

TEST_CASE("grpo online --mode jsonl: one reply per request, update events, coded errors with line numbers, a summary at EOF") {
  TempDir tmp;
  auto lines = dialogue(10);  // lines 1..20; the 8th answer (line 16) completes a batch
  std::string input;
  for (const auto& j : lines) input += j.dump() + "\n";
  input += "\n";                                                                   // 21: blank, ignored
  input += "{not json\n";                                                          // 22
  input += R"({"type": "dance", "id": "x1"})" "\n";                                // 23
  input += R"({"type": "turn", "id": "x2"})" "\n";                                 // 24
  input += R"({"type": "turn", "id": "x3", "human": "   "})" "\n";                 // 25
  input += R"({"type": "feedback", "id": "nope", "answer": "yes"})" "\n";          // 26
  input += R"({"type": "feedback", "id": "t0", "answer": "n"})" "\n";              // 27: answered already
  input += R"({"type": "turn", "human": "Can I have a cookie?"})" "\n";            // 28: id assigned, no robot
  input += R"({"type": "stats", "id": "st"})" "\n";                                // 29
  input += R"({"type": "save", "id": "sv"})" "\n";                                 // 30
  grpo::test::write_file(tmp / "in.jsonl", input);
  const auto rc = grpo::test::run_shell(online_command(tmp / "state", "--mode jsonl --sync-updates") + " < " +
                                        quote(tmp / "in.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2> " +
                                        quote(tmp / "err.txt"));
  INFO(grpo::test::read_file(tmp / "err.txt"));
  REQUIRE(rc.exit_code == 0);
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  REQUIRE(out.size() > 3);
  CHECK(out.front().at("type") == "ready");
  CHECK(out.front().at("protocol") == 1);
  CHECK(out.front().at("session") == 1);
  CHECK(out.back().at("type") == "summary");

  const auto decisions = grpo::test::of_type(out, "decision");
  REQUIRE(decisions.size() == 11);
  for (int i = 0; i < 10; ++i) {
    CHECK(decisions[static_cast<std::size_t>(i)].at("id") == "t" + std::to_string(i));
    CHECK(decisions[static_cast<std::size_t>(i)].at("candidates").size() == 4);
    CHECK(decisions[static_cast<std::size_t>(i)].at("probs").size() == 6);
  }
  CHECK(decisions.back().at("id") == "s1-t1");
  CHECK(decisions[9].at("policy_step") == 1);  // decided after the first update was published
  const auto acks = grpo::test::of_type(out, "ack");
  REQUIRE(acks.size() == 11);  // 10 answers + the save
  CHECK(acks[0].at("id") == "t0");
  CHECK(acks[0].at("rewards").size() == 4);
  CHECK(acks.back().at("id") == "sv");
  CHECK(acks.back().at("saved") == true);

  const auto updates = grpo::test::of_type(out, "update");
  REQUIRE(updates.size() == 1);
  CHECK(updates[0].at("step") == 1);
  CHECK(updates[0].at("turns") == 8);
  for (const char* key : {"loss", "kl", "kl_max", "clip_frac", "entropy", "zero_std_frac", "ms"}) CHECK(updates[0].contains(key));

  const auto errors = grpo::test::of_type(out, "error");
  REQUIRE(errors.size() == 6);
  const std::vector<std::pair<int, std::string>> expected = {
      {22, "bad_request"}, {23, "bad_request"}, {24, "bad_request"}, {25, "bad_request"}, {26, "unknown_turn"},
      {27, "already_answered"}};
  for (std::size_t i = 0; i < expected.size(); ++i) {
    CHECK(errors[i].at("line") == expected[i].first);
    CHECK(errors[i].at("code") == expected[i].second);
    CHECK_FALSE(errors[i].at("message").get<std::string>().empty());
  }
  CHECK(errors[1].at("id") == "x1");
  CHECK(errors[4].at("id") == "nope");
  CHECK(errors[0].count("id") == 0);

  const auto stats = grpo::test::of_type(out, "stats");
  REQUIRE(stats.size() == 1);
  CHECK(stats[0].at("id") == "st");
  CHECK(stats[0].at("this_session").at("turns") == 11);
  CHECK(stats[0].at("this_session").at("answered") == 10);
  CHECK(stats[0].at("this_session").at("approved") == 5);
  CHECK(stats[0].at("this_session").at("approval") == doctest::Approx(0.5));
  CHECK(out.back().at("updates") == 1);
  CHECK(out.back().at("buffered") == 2);

  // The checkpoint of the update is on disk, and the log has a record per turn, answer and update.
  const auto current = grpo::test::read_file(tmp / "state" / "CURRENT");
  const auto learner = json::parse(grpo::test::read_file(tmp / "state" / current.substr(0, current.size() - 1) / "learner.json"));
  CHECK(learner.at("policy_step") == 1);
  const auto log = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");
  CHECK(grpo::test::of_type(log, "turn").size() == 11);
  CHECK(grpo::test::of_type(log, "feedback").size() == 10);
  CHECK(grpo::test::of_type(log, "update").size() == 1);
  CHECK(grpo::test::of_type(log, "session").size() == 1);
  CHECK(grpo::test::of_type(log, "end").size() == 1);

  // The next run resumes: a new session, ids unique across sessions.
  grpo::test::write_file(tmp / "in2.jsonl", R"({"type": "turn", "human": "Hello again!"})" "\n");
  REQUIRE(grpo::test::run_shell(online_command(tmp / "state", "--mode jsonl") + " < " + quote(tmp / "in2.jsonl") +
                                " > " + quote(tmp / "out2.jsonl") + " 2>/dev/null").exit_code == 0);
  const auto out2 = grpo::test::read_jsonl(tmp / "out2.jsonl");
  CHECK(out2.front().at("session") == 2);
  CHECK(out2.front().at("rebuilt_turns") == 2);
  CHECK(grpo::test::of_type(out2, "decision").at(0).at("id") == "s2-t1");
  CHECK(out2.back().at("all_sessions").at("turns") == 12);
}

TEST_CASE("grpo online --no-update evaluates without changing the state directory") {
  TempDir tmp;
  grpo::test::write_jsonl(tmp / "in.jsonl", dialogue(9));
  REQUIRE(grpo::test::run_shell(online_command(tmp / "state", "--sync-updates") + " < " + quote(tmp / "in.jsonl") +
                                " > /dev/null 2>&1").exit_code == 0);
  const auto before = grpo::test::snapshot_dir(tmp / "state");
  REQUIRE(before.count("CURRENT") == 1);
  const auto rc = grpo::test::run_shell(online_command(tmp / "state", "--no-update --log " + quote(tmp / "eval.jsonl")) +
                                        " < " + quote(tmp / "in.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2>/dev/null");
  REQUIRE(rc.exit_code == 0);
  CHECK(grpo::test::snapshot_dir(tmp / "state") == before);
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  CHECK(grpo::test::of_type(out, "decision").size() == 9);
  CHECK(grpo::test::of_type(out, "ack").size() == 9);
  CHECK(grpo::test::of_type(out, "update").empty());
  CHECK(out.back().at("updates") == 1);  // the state's, unchanged
  // Decisions and answers are logged the same way, to the log named.
  const auto log = grpo::test::read_jsonl(tmp / "eval.jsonl");
  CHECK(grpo::test::of_type(log, "turn").size() == 9);
  CHECK(grpo::test::of_type(log, "feedback").size() == 9);
}

TEST_CASE("grpo online --mode interactive: prompts, the chosen emotion, y/n answers, a status line") {
  TempDir tmp;
  grpo::test::write_file(tmp / "in.txt", "Shall we sing a song?\nYes! Sing!\ny\nI lost my toy.\n\nmaybe\nn\n\n");
  const auto rc = grpo::test::run_shell(online_command(tmp / "state", "--mode interactive") + " < " +
                                        quote(tmp / "in.txt") + " > " + quote(tmp / "out.txt") + " 2> " +
                                        quote(tmp / "err.txt"));
  const auto out = grpo::test::read_file(tmp / "out.txt"), err = grpo::test::read_file(tmp / "err.txt");
  INFO(out << err);
  REQUIRE(rc.exit_code == 0);
  CHECK(out.find("emotion: ") != std::string::npos);
  CHECK(err.find("please answer y or n") != std::string::npos);
  CHECK(err.find("[turns 2 · approval 50% (1/2) · updates 0]") != std::string::npos);
  CHECK(err.find("session 1: 2 turns") != std::string::npos);
}

TEST_CASE("grpo online: killed at any point of an update, a restart loses no answer and no log line") {
  for (const std::string point : {"update", "checkpoint-files", "before-current", "after-current"}) {
    CAPTURE(point);
    TempDir tmp;
    grpo::test::write_jsonl(tmp / "in.jsonl", dialogue(12));
    const auto rc = grpo::test::run_shell("GRPO_TEST_KILL_AT=" + point + " " +
                                          online_command(tmp / "state", "--sync-updates") + " < " +
                                          quote(tmp / "in.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2> " +
                                          quote(tmp / "err.txt"));
    REQUIRE(rc.signal == 9);  // SIGKILL, at the 8th answer's update
    CHECK(grpo::test::read_file(tmp / "err.txt").find("grpo: fault point " + point + " reached: SIGKILL") != std::string::npos);
    const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
    const auto log = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");
    // Every reply printed before the kill has its record in the log.
    std::set<std::string> logged_turns, logged_answers;
    for (const auto& r : grpo::test::of_type(log, "turn")) logged_turns.insert(r.at("id").get<std::string>());
    for (const auto& r : grpo::test::of_type(log, "feedback")) logged_answers.insert(r.at("id").get<std::string>());
    for (const auto& d : grpo::test::of_type(out, "decision")) CHECK(logged_turns.count(d.at("id").get<std::string>()) == 1);
    for (const auto& a : grpo::test::of_type(out, "ack")) CHECK(logged_answers.count(a.at("id").get<std::string>()) == 1);
    CHECK(logged_answers.size() == 8);
    const bool applied = point == "after-current";

    // A torn last line (as a crash in the middle of a write would leave) is cut off at restart.
    if (point == "update") {
      auto bytes = grpo::test::read_file(tmp / "state" / "log.jsonl");
      grpo::test::write_file(tmp / "state" / "log.jsonl", bytes + R"({"type": "turn", "sess)");
    }
    grpo::test::write_file(tmp / "stats.jsonl", R"({"type": "stats"})" "\n");
    const auto restart = grpo::test::run_shell(online_command(tmp / "state") + " < " + quote(tmp / "stats.jsonl") +
                                               " > " + quote(tmp / "out2.jsonl") + " 2> " + quote(tmp / "err2.txt"));
    INFO(grpo::test::read_file(tmp / "err2.txt"));
    REQUIRE(restart.exit_code == 0);
    const auto out2 = grpo::test::read_jsonl(tmp / "out2.jsonl");
    const auto& ready = out2.front();
    CHECK(ready.at("session") == 2);
    const auto stats = grpo::test::of_type(out2, "stats").at(0);
    CHECK(stats.at("all_sessions").at("answered") == 8);
    CHECK(stats.at("updates") == (applied ? 1 : 0));
    CHECK(stats.at("applied_turns") == (applied ? 8 : 0));
    CHECK(ready.at("rebuilt_turns") == (applied ? 0 : 8));
    // Applied or back in the buffer: every answer is accounted for.
    CHECK(stats.at("applied_turns").get<int>() + stats.at("buffered").get<int>() == 8);
    if (point == "update") {
      bool noted = false;
      for (const auto& n : ready.at("notes")) noted |= n.get<std::string>().find("torn last line") != std::string::npos;
      CHECK(noted);
    }
    // The log before the kill is intact and still parses line by line.
    const auto log2 = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");
    CHECK(grpo::test::of_type(log2, "feedback").size() == 8);
    CHECK(grpo::test::of_type(log2, "session").size() == 2);
  }
}

TEST_CASE("grpo online and grpo export: clear one-line errors") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  auto run_err = [&](const std::string& args) {
    const auto rc = grpo::test::run_shell(grpo::test::cli() + " " + args + " < /dev/null > /dev/null 2> " + quote(tmp / "err.txt"));
    CHECK(rc.exit_code != 0);
    return grpo::test::read_file(tmp / "err.txt");
  };
  CHECK(run_err("online --policy " + quote(model / "policy")).find("--state is required") != std::string::npos);
  CHECK(run_err("export --state " + quote(tmp.path()) + " --output " + quote(tmp / "x")).find("holds no readable checkpoint") !=
        std::string::npos);
  const auto err = run_err("online --policy " + quote(model / "policy") + " --state " + quote(tmp / "s") + " --lr -1");
  CHECK(err.find("grpo: error:") == 0);
  CHECK(std::count(err.begin(), err.end(), '\n') == 1);
}

TEST_CASE("grpo simulate and grpo report: a simulated run, then its report as JSON, Markdown and HTML") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  const auto tutor = grpo::test::source_dir() / "datasets" / "tutors" / "noisy.json";
  const auto common = " --policy " + quote(model / "policy") + " --init-adapters " + quote(model / "grpo") + " --tutor " +
                      quote(tutor) + " --data " + quote(model / "data" / "grpo.jsonl") + " --turns 40 --sessions 2 --threads 1";
  auto rc = grpo::test::run_shell(grpo::test::cli() + " simulate" + common + " --state " + quote(tmp / "state") + " > " +
                                  quote(tmp / "sim.txt") + " 2>&1");
  INFO(grpo::test::read_file(tmp / "sim.txt"));
  REQUIRE(rc.exit_code == 0);
  CHECK(grpo::test::read_file(tmp / "sim.txt").find("session 2: 40 turns") != std::string::npos);
  rc = grpo::test::run_shell(grpo::test::cli() + " simulate" + common + " --no-update --log " + quote(tmp / "base.jsonl") +
                             " > /dev/null 2>&1");
  REQUIRE(rc.exit_code == 0);

  const auto log = tmp / "state" / "log.jsonl";
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " report " + quote(log) + " --format json --output " +
                                quote(tmp / "r.json") + " > /dev/null 2>&1").exit_code == 0);
  const auto j = nlohmann::json::parse(grpo::test::read_file(tmp / "r.json"));
  CHECK(j.at("totals").at("interactions") == 80);
  CHECK(j.at("totals").at("sessions") == 2);
  CHECK(j.at("bins").size() == 2);
  CHECK(j.at("tutor").at("records") == 80);
  CHECK(j.at("updates").at("count").get<int>() >= 3);
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " report " + quote(log) + " --baseline " + quote(tmp / "base.jsonl") +
                                " --output " + quote(tmp / "r.html") + " > /dev/null 2>&1").exit_code == 0);
  const auto html = grpo::test::read_file(tmp / "r.html");
  CHECK(html.find("<svg") != std::string::npos);
  CHECK(html.find("<script") == std::string::npos);
  REQUIRE(grpo::test::run_shell(grpo::test::cli() + " report " + quote(log) + " > " + quote(tmp / "r.md") + " 2>&1").exit_code == 0);
  CHECK(grpo::test::read_file(tmp / "r.md").find("| 1") != std::string::npos);
  // A bad log is one clear line.
  grpo::test::write_file(tmp / "bad.jsonl", "{\"type\": \"turn\"}\n{\"type\": \"end\"}\n");
  grpo::test::run_shell(grpo::test::cli() + " report " + quote(tmp / "bad.jsonl") + " > /dev/null 2> " + quote(tmp / "err.txt"));
  const auto err = grpo::test::read_file(tmp / "err.txt");
  CHECK(err.find("grpo: error:") == 0);
  CHECK(err.find("bad.jsonl:1") != std::string::npos);
}

// SIGKILL at random moments of sessions driven through the protocol, GRPO_TEST_KILLS times (100 by
// default), each restart on the same state: it loads, the session counter moves on, no update
// reported done is lost, every log line is intact, every answered turn is applied or back in the
// buffer.
TEST_CASE("grpo online: killed at random moments, over and over, the state always comes back whole") {
  const char* env = std::getenv("GRPO_TEST_KILLS");
  const int kills = env != nullptr ? std::atoi(env) : 100;
  TempDir tmp;
  grpo::test::write_jsonl(tmp / "in.jsonl", dialogue(24));  // 3 updates of 8 if it lives long enough
  std::mt19937 rng(12345);
  std::int64_t last_session = 0, reported_step = 0;
  int killed_after_ready = 0, updates_seen = 0, ready_ms = 1000;
  const auto model = grpo::test::test_model_dir();
  const std::vector<std::string> args = {grpo::test::cli(), "online", "--policy", (model / "policy").string(), "--init-adapters",
                                         (model / "grpo").string(), "--state", (tmp / "state").string(), "--threads", "1",
                                         "--mode", "jsonl"};
  for (int k = 0; k < kills; ++k) {
    CAPTURE(k);
    const auto started = std::chrono::steady_clock::now();
    grpo::test::Process p(args, tmp / "err.txt", (tmp / "in.jsonl").string());
    // Kill somewhere between start-up and the end of the dialogue: the first run measures how long
    // start-up takes (about 0.5 s here, much more under a sanitizer), the others die at random.
    const int delay_ms = k == 0 ? 120000 : std::uniform_int_distribution<int>(0, 2 * ready_ms + 1500)(rng);
    std::vector<json> out;
    const auto deadline = started + std::chrono::milliseconds(delay_ms);
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
      if (left <= 0) break;
      const auto line = p.read_line(static_cast<int>(left));
      if (line.empty()) break;
      const auto j = json::parse(line, nullptr, false);
      if (!j.is_discarded()) out.push_back(j);
      if (k == 0 && out.size() == 1) {  // the first run: killed right after its ready line
        ready_ms = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - started).count());
        break;
      }
    }
    p.signal(SIGKILL);
    p.wait();
    if (!out.empty() && out.front().value("type", "") == "ready") {
      ++killed_after_ready;
      CHECK(out.front()["session"].get<std::int64_t>() > last_session);  // the session counter moves on
      CHECK(out.front()["policy_step"].get<std::int64_t>() >= reported_step);  // nothing reported done was lost
      last_session = out.front()["session"].get<std::int64_t>();
    }
    for (const auto& j : out)
      if (j.value("type", "") == "update" && !j.value("discarded", false)) {
        reported_step = std::max(reported_step, j["step"].get<std::int64_t>());
        ++updates_seen;
      }
  }
  // A last, clean session: the state loads, every line of the log parses, the answers add up.
  grpo::test::write_file(tmp / "stats.jsonl", R"({"type": "stats"})" "\n");
  const auto rc = grpo::test::run_shell(online_command(tmp / "state") + " < " + quote(tmp / "stats.jsonl") + " > " +
                                        quote(tmp / "out.jsonl") + " 2> " + quote(tmp / "err.txt"));
  REQUIRE_MESSAGE(rc.exit_code == 0, grpo::test::read_file(tmp / "err.txt"));
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  CHECK(out.front()["session"].get<std::int64_t>() > last_session);
  CHECK(out.front()["policy_step"].get<std::int64_t>() >= reported_step);
  const auto stats = grpo::test::of_type(out, "stats").at(0);
  CHECK(stats["applied_turns"].get<int>() + stats["buffered"].get<int>() == stats["all_sessions"]["answered"].get<int>());
  const auto log = grpo::test::read_jsonl(tmp / "state" / "log.jsonl");  // throws on a line that is not JSON
  CHECK(grpo::test::of_type(log, "feedback").size() == stats["all_sessions"]["answered"].get<std::size_t>());
  MESSAGE(kills << " kills (" << killed_after_ready << " after the ready line, which took " << ready_ms << " ms), " << updates_seen
                << " updates reported done, final policy step " << stats["updates"]);
  CHECK(killed_after_ready > kills / 4);  // most kills hit a running session, not its start-up
}

// Bad input on the protocol: each line gets one error (or, for an over-long turn, a truncated
// decision that says so) and the loop goes on.
TEST_CASE("grpo online --mode jsonl: bad bytes, huge lines, empty and endless utterances, each answered in one line") {
  TempDir tmp;
  std::string in;
  in += "{\"type\": \"turn\", \"id\": \"utf\", \"human\": \"caf\xff\xfe!\"}\n";                 // not UTF-8
  in += "{\"type\": \"turn\", \"id\": \"big\", \"human\": \"" + std::string(1 << 20, 'x') + "\"}\n";  // a 1 MB line
  in += "{\"type\": \"turn\", \"id\": \"empty\", \"human\": \" \\t \"}\n";                        // empty utterance
  std::string words;
  for (int i = 0; i < 10000; ++i) words += (i ? " " : "") + std::string(i % 2 ? "play" : "ball");
  in += "{\"type\": \"turn\", \"id\": \"long\", \"human\": \"" + words + "\"}\n";             // 10,000 words
  in += R"({"type": "feedback", "id": "never", "approved": true})" "\n";                        // unknown turn
  in += R"({"type": "feedback", "id": "long", "answer": "maybe"})" "\n";                        // not an answer
  in += std::string(300 * 1024, 'y');                                                            // a last line, too long, no newline
  grpo::test::write_file(tmp / "in.jsonl", in);
  grpo::test::write_file(tmp / "in2.jsonl", "\n" R"({"type": "turn", "id": "ok", "human": "Look, a rainbow!"})" "\n");
  const auto rc = grpo::test::run_shell("cat " + quote(tmp / "in.jsonl") + " " + quote(tmp / "in2.jsonl") + " | " +
                                        online_command(tmp / "state") + " > " + quote(tmp / "out.jsonl") + " 2> " +
                                        quote(tmp / "err.txt"));
  REQUIRE_MESSAGE(rc.exit_code == 0, grpo::test::read_file(tmp / "err.txt"));
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");  // every output line is one JSON object
  std::vector<json> replies;
  for (const auto& j : out)
    if (j["type"] != "ready" && j["type"] != "summary" && j["type"] != "update") replies.push_back(j);
  REQUIRE(replies.size() == 8);
  auto error = [&](std::size_t i, const std::string& code, const std::string& text) {
    CAPTURE(i);
    CHECK(replies[i]["type"] == "error");
    CHECK(replies[i]["code"] == code);
    CHECK(replies[i]["line"] == i + 1);
    const auto message = replies[i]["message"].get<std::string>();
    CHECK(message.find('\n') == std::string::npos);
    CHECK_MESSAGE(message.find(text) != std::string::npos, message);
  };
  error(0, "bad_request", "not valid JSON");
  error(1, "bad_request", "line longer than 262144 bytes");
  error(2, "bad_request", "empty utterance");
  CHECK(replies[3]["type"] == "decision");  // 10,000 words: cut to the policy's length, and it says so
  CHECK(replies[3]["id"] == "long");
  CHECK(replies[3]["truncated"] == true);
  error(4, "unknown_turn", "never");
  error(5, "bad_request", "maybe");
  error(6, "bad_request", "line longer than 262144 bytes");  // 300 KB without a newline until the next file's
  CHECK(replies[7]["type"] == "decision");  // and it goes on
  CHECK(replies[7]["id"] == "ok");
  CHECK(out.back()["type"] == "summary");
}

// A full disk while writing a checkpoint (a file-size limit, SIGXFSZ ignored: writes fail with
// EFBIG): the update stays in effect and says why its checkpoint failed, the previous checkpoint is
// intact, the loop goes on, the last checkpoint's failure is the exit status, and the answers come
// back from the log at the next start.
TEST_CASE("grpo online: a checkpoint that cannot be written (EFBIG) keeps the previous one and the answers") {
  TempDir tmp;
  grpo::test::write_jsonl(tmp / "one.jsonl", dialogue(8));
  REQUIRE(grpo::test::run_shell(online_command(tmp / "state", "--sync-updates") + " < " + quote(tmp / "one.jsonl") +
                                " > /dev/null 2>&1").exit_code == 0);
  const auto current = grpo::test::read_file(tmp / "state" / "CURRENT");
  const auto snapshot = grpo::test::snapshot_dir(tmp / "state" / current.substr(0, current.find('\n')));
  // 48 KB: the log and the adapters fit, the optimizer's moments (74 KB at the tests' size) do not.
  grpo::test::write_jsonl(tmp / "two.jsonl", dialogue(10, "u"));
  const auto rc = grpo::test::run_shell("bash -c \"trap '' XFSZ; ulimit -f 48; exec " + online_command(tmp / "state", "--sync-updates") +
                                        "\" < " + quote(tmp / "two.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2> " +
                                        quote(tmp / "err.txt"));
  CHECK(rc.exit_code == 1);  // the final checkpoint failed too: said in the summary and the status
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  const auto updates = grpo::test::of_type(out, "update");
  REQUIRE(updates.size() == 1);
  CHECK_FALSE(updates[0].contains("discarded"));  // the update is in effect
  const auto why = updates[0].value("error", "");
  CHECK_MESSAGE(why.find("File too large") != std::string::npos, why);
  CHECK(why.find('\n') == std::string::npos);
  CHECK(grpo::test::of_type(out, "decision").size() == 10);  // the loop went on after it
  const auto summary = out.back();
  CHECK(summary["type"] == "summary");
  CHECK(summary.value("checkpoint_error", "").find("File too large") != std::string::npos);
  CHECK(grpo::test::read_file(tmp / "err.txt").find("the final checkpoint failed") != std::string::npos);
  // The previous checkpoint is as it was, and still the current one.
  CHECK(grpo::test::read_file(tmp / "state" / "CURRENT") == current);
  CHECK(grpo::test::snapshot_dir(tmp / "state" / current.substr(0, current.find('\n'))) == snapshot);
  // Restarted with room: the answers of the failed session come back from the log.
  grpo::test::write_file(tmp / "stats.jsonl", R"({"type": "stats"})" "\n");
  REQUIRE(grpo::test::run_shell(online_command(tmp / "state") + " < " + quote(tmp / "stats.jsonl") + " > " +
                                quote(tmp / "out2.jsonl") + " 2>/dev/null").exit_code == 0);
  const auto out2 = grpo::test::read_jsonl(tmp / "out2.jsonl");
  CHECK(out2.front()["rebuilt_turns"] == 10);
  const auto stats = grpo::test::of_type(out2, "stats").at(0);
  CHECK(stats["updates"].get<int>() >= 1);
  CHECK(stats["all_sessions"]["answered"] == 18);
  CHECK(stats["applied_turns"].get<int>() + stats["buffered"].get<int>() == 18);
}

// An unwritable state directory (mode 0555 after the first session; a root test runs the session
// without CAP_DAC_OVERRIDE, so that the mode binds it as it binds anyone): every checkpoint fails with
// "Permission denied", the previous checkpoint stays current and intact, the loop goes on, the exit
// status says the final checkpoint failed, and once the directory is writable again the next start
// puts the answers back in the buffer from the log (whose file stayed writable).
TEST_CASE("grpo online: an unwritable state directory keeps the previous checkpoint and the answers") {
  namespace fs = std::filesystem;
  TempDir tmp;
  const auto state = tmp / "state";
  grpo::test::write_jsonl(tmp / "one.jsonl", dialogue(8));
  REQUIRE(grpo::test::run_shell(online_command(state, "--sync-updates") + " < " + quote(tmp / "one.jsonl") +
                                " > /dev/null 2>&1").exit_code == 0);
  const auto current = grpo::test::read_file(state / "CURRENT");
  const auto snapshot = grpo::test::snapshot_dir(state / current.substr(0, current.find('\n')));
  const auto read_only = fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                         fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec;
  fs::permissions(state, read_only);
  const std::string as_owner =
      ::geteuid() == 0 ? "setpriv --bounding-set -dac_override,-dac_read_search --inh-caps -dac_override,-dac_read_search -- " : "";
  REQUIRE_MESSAGE(grpo::test::run_shell(as_owner + "touch " + quote(state / "probe") + " 2>/dev/null").exit_code != 0,
                  "the mode does not bind this process (setpriv could not drop root's permission override)");
  grpo::test::write_jsonl(tmp / "two.jsonl", dialogue(10, "u"));
  const auto rc = grpo::test::run_shell(as_owner + online_command(state, "--sync-updates") + " < " +
                                        quote(tmp / "two.jsonl") + " > " + quote(tmp / "out.jsonl") + " 2> " +
                                        quote(tmp / "err.txt"));
  fs::permissions(state, read_only | fs::perms::owner_write);
  const auto err = grpo::test::read_file(tmp / "err.txt");
  CHECK_MESSAGE(rc.exit_code == 1, err);  // the final checkpoint failed too
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  const auto updates = grpo::test::of_type(out, "update");
  REQUIRE_MESSAGE(updates.size() == 1, err);
  CHECK_FALSE(updates[0].contains("discarded"));  // in effect for the rest of the session
  const auto why = updates[0].value("error", "");
  CHECK_MESSAGE(why.find("Permission denied") != std::string::npos, why);
  CHECK(why.find(state.string()) != std::string::npos);  // where
  CHECK(why.find('\n') == std::string::npos);
  CHECK(grpo::test::of_type(out, "decision").size() == 10);  // the loop went on
  CHECK(out.back()["type"] == "summary");
  CHECK(out.back().value("checkpoint_error", "").find("Permission denied") != std::string::npos);
  CHECK(err.find("the final checkpoint failed") != std::string::npos);
  CHECK(grpo::test::read_file(state / "CURRENT") == current);
  CHECK(grpo::test::snapshot_dir(state / current.substr(0, current.find('\n'))) == snapshot);
  grpo::test::write_file(tmp / "stats.jsonl", R"({"type": "stats"})" "\n");
  REQUIRE(grpo::test::run_shell(online_command(state) + " < " + quote(tmp / "stats.jsonl") + " > " +
                                quote(tmp / "out2.jsonl") + " 2>/dev/null").exit_code == 0);
  const auto out2 = grpo::test::read_jsonl(tmp / "out2.jsonl");
  CHECK(out2.front()["rebuilt_turns"] == 10);
  const auto stats = grpo::test::of_type(out2, "stats").at(0);
  CHECK(stats["all_sessions"]["answered"] == 18);
  CHECK(stats["applied_turns"].get<int>() + stats["buffered"].get<int>() == 18);
}

TEST_CASE("grpo online: one writer per state; a second is refused naming the holder; a killed holder's lock is free") {
  TempDir tmp;
  const auto model = grpo::test::test_model_dir();
  const auto state = tmp / "s";
  const auto fifo = tmp / "stdin";
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  const std::vector<std::string> argv = {grpo::test::cli(), "online", "--mode", "jsonl", "--policy", (model / "policy").string(),
                                         "--init-adapters", (model / "grpo").string(), "--state", state.string(),
                                         "--threads", "1"};
  grpo::test::Process first(argv, tmp / "err1.txt", fifo.string());
  const int writer = ::open(fifo.c_str(), O_WRONLY);  // the first's stdin: open, silent
  REQUIRE(writer >= 0);
  const auto ready = json::parse(first.read_line());
  REQUIRE(ready["type"] == "ready");

  // Another process on the same state: refused at once, one line naming the holder.
  auto rc = grpo::test::run_shell(online_command(state, "--mode jsonl") + " < /dev/null > /dev/null 2> " + quote(tmp / "err2.txt"));
  CHECK(rc.exit_code != 0);
  const auto err = grpo::test::read_file(tmp / "err2.txt");
  INFO(err);
  CHECK(err.find("is in use by PID " + std::to_string(first.pid()) + " (") != std::string::npos);
  CHECK(err.find(" online --mode jsonl") != std::string::npos);
  CHECK(std::count(err.begin(), err.end(), '\n') == 1);
  // In this process too (the lock is per open, not per process).
  auto o = grpo::test::model_options(state);
  CHECK_THROWS_WITH_AS(grpo::online::EmotionManager{o}, doctest::Contains("is in use by PID"), std::runtime_error);
  // An evaluation only reads the state: it takes no lock.
  o.no_update = true;
  CHECK_NOTHROW(grpo::online::EmotionManager{o});

  // The holder killed: the kernel released its lock, and the next process takes the state over.
  first.signal(SIGKILL);
  CHECK(first.wait() == 128 + SIGKILL);
  ::close(writer);
  rc = grpo::test::run_shell(online_command(state, "--mode jsonl") + " < /dev/null > " + quote(tmp / "out3.txt") + " 2>&1");
  INFO(grpo::test::read_file(tmp / "out3.txt"));
  CHECK(rc.exit_code == 0);
  o.no_update = false;
  { grpo::online::EmotionManager again(o); }  // and once that one ended, this process
  CHECK(grpo::test::read_file(state / "LOCK").find("\"pid\"") != std::string::npos);
}

TEST_CASE("grpo online --mode jsonl: answers sent together are acked in order after one sync of the log") {
  TempDir tmp;
  const auto records = grpo::test::split_records("grpo");
  std::string input;
  for (int i = 0; i < 4; ++i) input += grpo::test::turn_line(records[static_cast<std::size_t>(i)], "t" + std::to_string(i)).dump() + "\n";
  input += grpo::test::feedback_line("t0", true).dump() + "\n";                 // 5
  input += grpo::test::feedback_line("t1", false).dump() + "\n";                // 6
  input += "{not json\n";                                                        // 7: refused, in line order
  input += R"({"type": "feedback", "id": "nope", "answer": "yes"})" "\n";       // 8: unknown_turn
  input += grpo::test::feedback_line("t2", true).dump() + "\n";                 // 9
  input += R"({"type": "stats", "id": "st"})" "\n";                             // 10: ends the batch
  input += grpo::test::feedback_line("t3", true).dump() + "\n";                 // 11: a batch of its own
  grpo::test::write_file(tmp / "in.jsonl", input);
  const auto rc = grpo::test::run_shell(online_command(tmp / "state", "--mode jsonl") + " < " + quote(tmp / "in.jsonl") +
                                        " > " + quote(tmp / "out.jsonl") + " 2> " + quote(tmp / "err.txt"));
  INFO(grpo::test::read_file(tmp / "err.txt"));
  REQUIRE(rc.exit_code == 0);
  const auto out = grpo::test::read_jsonl(tmp / "out.jsonl");
  std::vector<std::string> replies;  // type:id (or type:line) of every reply after the decisions
  for (const auto& j : out) {
    const auto type = j.at("type").get<std::string>();
    if (type == "ack") replies.push_back("ack:" + j.at("id").get<std::string>());
    if (type == "error") replies.push_back("error:" + std::to_string(j.at("line").get<int>()) + ":" + j.at("code").get<std::string>());
    if (type == "stats") replies.push_back("stats:" + std::to_string(j.at("log_syncs").get<int>()));
  }
  const std::vector<std::string> expected = {"ack:t0", "ack:t1", "error:7:bad_request", "error:8:unknown_turn",
                                             "ack:t2", "stats:1", "ack:t3"};
  CHECK(replies == expected);
  CHECK(out.back().at("type") == "summary");
  CHECK(out.back().at("log_syncs") == 2);
  CHECK(grpo::test::of_type(grpo::test::read_jsonl(tmp / "state" / "log.jsonl"), "feedback").size() == 4);
}
