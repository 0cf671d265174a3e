// Crash-state exploration of the real loop (docs/reliability.md "Crash states"): two `grpo online`
// sessions on one state run under the file-system recorder (tests/crash/fs_recorder.cpp); every
// on-disk state a power cut could leave at any point of them (tests/crash/crash_states.hpp) is
// opened with the real loader, and the invariants are checked on each.

#include "crash/crash_states.hpp"
#include "online/online_test_util.hpp"

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/interaction_log.hpp>

#include <doctest/doctest.h>

#include <chrono>
#include <cstdlib>
#include <set>
#include <sstream>

using grpo::test::quote;
using grpo::test::TempDir;
using nlohmann::json;
namespace crash = grpo::test::crash;
namespace fs = std::filesystem;

namespace {

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitized = true;  // the sanitizer's runtime must come first: no LD_PRELOAD recorder
#else
constexpr bool kSanitized = false;
#endif

// What the replies written before a crash promised: the answers acknowledged, the updates done.
struct Promised {
  std::set<std::string> acked;
  std::int64_t step = 0;
};

Promised promised_by(const std::string& replies) {
  Promised p;
  std::istringstream in(replies);
  for (std::string line; std::getline(in, line);) {
    const auto j = json::parse(line, nullptr, false);
    if (!j.is_object()) continue;
    const auto type = j.value("type", "");
    if (type == "ack" && j.contains("approved")) p.acked.insert(j.at("id").get<std::string>());
    if (type == "update" && !j.value("discarded", false)) p.step = std::max(p.step, j.at("step").get<std::int64_t>());
  }
  return p;
}

// The invariants on one crash state, opened from `dir`; "" when they hold, else what broke.
std::string check_state(const fs::path& dir, const Promised& promised) {
  const auto state = dir / "state";
  std::vector<json> log;
  try {
    log = grpo::online::read_log((state / "log.jsonl").string());
  } catch (const std::exception& e) {
    return std::string("the log does not read: ") + e.what();
  }
  // An answer counts when its turn's record is there too (an answer without it was never acknowledged).
  std::set<std::string> turns, answered;
  for (const auto& r : log)
    if (r.value("type", "") == "turn") turns.insert(r.at("id").get<std::string>());
  for (const auto& r : log)
    if (r.value("type", "") == "feedback" && turns.count(r.at("id").get<std::string>()))
      answered.insert(r.at("id").get<std::string>());
  for (const auto& id : promised.acked)
    if (!answered.count(id)) return "the acknowledged answer " + id + " is not in the log (with its turn)";
  auto o = grpo::test::model_options(state);
  o.batch_turns = 2;
  try {
    grpo::online::EmotionManager m(o);
    const auto s = m.stats();
    if (s.updates < promised.step)
      return "update " + std::to_string(promised.step) + " was reported done, the state has " + std::to_string(s.updates);
    if (s.applied_turns + static_cast<std::int64_t>(s.buffered) != s.all_sessions.answered)
      return "applied (" + std::to_string(s.applied_turns) + ") + buffered (" + std::to_string(s.buffered) +
             ") != answered (" + std::to_string(s.all_sessions.answered) + ")";
    if (s.all_sessions.answered != static_cast<std::int64_t>(answered.size()))
      return "the state counts " + std::to_string(s.all_sessions.answered) + " answers, the log has " +
             std::to_string(answered.size());
  } catch (const std::exception& e) {
    return std::string("the state does not open: ") + e.what();
  }
  return "";
}

// Runs `grpo online` on ROOT/state under the recorder with `input`, appending to TRACE.
void recorded_session(const fs::path& tmp, const fs::path& root, const fs::path& trace, const char* recorder,
                      const std::string& input, const std::string& flags) {
  grpo::test::write_file(tmp / "in.jsonl", input);
  const auto model = grpo::test::test_model_dir();
  const auto command = "GRPO_FSREC_ROOT=" + quote(root) + " GRPO_FSREC_TRACE=" + quote(trace) + " LD_PRELOAD=" +
                       quote(recorder) + " " + grpo::test::cli() + " online --policy " + quote(model / "policy") +
                       " --init-adapters " + quote(model / "grpo") + " --state " + quote(root / "state") +
                       " --threads 1 --mode jsonl " + flags + " < " + quote(tmp / "in.jsonl") + " > " +
                       quote(tmp / "out.jsonl") + " 2> " + quote(tmp / "err.txt");
  const auto rc = grpo::test::run_shell(command);
  REQUIRE_MESSAGE(rc.exit_code == 0, grpo::test::read_file(tmp / "err.txt"));
}

// Every crash state of a trace, checked; returns what broke ("crash after unit K, how: why").
std::vector<std::string> explore_and_check(const fs::path& tmp, const fs::path& trace, crash::Exploration& x) {
  std::vector<std::string> broken;
  x = crash::explore(crash::parse_trace(grpo::test::read_file(trace)), [&](const crash::CrashState& s) {
    const auto dir = tmp / "crash";
    fs::remove_all(dir);
    fs::create_directories(dir);
    crash::write_tree(s.tree, dir);
    const auto why = check_state(dir, promised_by(s.replies));
    if (!why.empty()) broken.push_back("crash after unit " + std::to_string(s.crash_point) + ", " + s.how + ": " + why);
  });
  return broken;
}

std::string dialogue_input(int from, int to, bool save_in_the_middle) {
  const auto records = grpo::test::split_records("grpo");
  std::string input;
  for (int i = from; i < to; ++i) {
    const auto id = "t" + std::to_string(i);
    input += grpo::test::turn_line(records[static_cast<std::size_t>(i)], id).dump() + "\n";
    input += grpo::test::feedback_line(id, i % 2 == 0).dump() + "\n";
    if (save_in_the_middle && i == from + 2) input += R"({"type": "save", "id": "sv"})" "\n";
  }
  return input;
}

}  // namespace

TEST_CASE("crash states: every state a power cut can leave during two sessions opens and keeps every promise") {
  const char* recorder = std::getenv("GRPO_FS_RECORDER");
  if (recorder == nullptr || *recorder == '\0') {  // under a sanitizer the recorder cannot be preloaded; anywhere else it must be there
    REQUIRE_MESSAGE(kSanitized, "GRPO_FS_RECORDER is not set (run the online tests through ctest)");
    MESSAGE("skipped under a sanitizer: its runtime must come first in the process, the recorder cannot be preloaded");
    return;
  }
  TempDir tmp;
  const auto root = tmp / "root";
  fs::create_directories(root);
  const auto trace = tmp / "trace.txt";
  // Session 1: 5 answered turns, updates of 2 (checkpoints, old ones removed), a save, the end.
  // Session 2 on the same state: 3 more (the log reopened, a buffered answer rebuilt).
  recorded_session(tmp.path(), root, trace, recorder, dialogue_input(0, 5, true), "--batch 2 --sync-updates");
  recorded_session(tmp.path(), root, trace, recorder, dialogue_input(5, 8, true), "--batch 2 --sync-updates");

  const auto started = std::chrono::steady_clock::now();
  crash::Exploration x;
  const auto broken = explore_and_check(tmp.path(), trace, x);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  // The recorder saw every write: replaying the whole trace gives the directory the process left.
  CHECK(x.replayed == crash::read_tree(root));
  const auto promised = promised_by(x.replies_before(x.units));
  CHECK(promised.acked.size() == 8);  // what the two sessions acknowledged, all of it
  CHECK(promised.step >= 3);
  MESSAGE(x.units << " file-system operations recorded, " << x.crash_points << " crash points, " << x.states_built
                  << " crash states built, " << x.unique_states << " distinct, each opened with the real loader in "
                  << seconds << " s; " << broken.size() << " broke an invariant");
  for (std::size_t i = 0; i < std::min<std::size_t>(broken.size(), 12); ++i) MESSAGE(broken[i]);
  CHECK(broken.empty());
  CHECK(x.unique_states > 100);

  // The same check finds what the relaxed setting gives up: with --answer-durability os an
  // acknowledged answer can be lost in a power cut (and nothing else breaks).
  const auto relaxed_root = tmp / "relaxed";
  fs::create_directories(relaxed_root);
  recorded_session(tmp.path(), relaxed_root, tmp / "relaxed-trace.txt", recorder, dialogue_input(0, 3, false),
                   "--batch 100 --answer-durability os");
  crash::Exploration rx;
  const auto relaxed_broken = explore_and_check(tmp.path(), tmp / "relaxed-trace.txt", rx);
  REQUIRE_FALSE(relaxed_broken.empty());
  for (const auto& b : relaxed_broken) CHECK(b.find("the acknowledged answer") != std::string::npos);
  MESSAGE("--answer-durability os: " << relaxed_broken.size() << " of " << rx.unique_states
                                     << " crash states lose an acknowledged answer, e.g. " << relaxed_broken.front());
}
