// Old states and logs keep loading: every sample under tests/fixtures/formats (a state directory
// and its log, written once by the grpo of its day with tests/fixtures/formats/make-sample and
// never rewritten) is opened with today's code, and must give back what was recorded when it was
// written: the counters, the rebuilt answers and the policy's probabilities.

#include "online/online_test_util.hpp"

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/interaction_log.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

using grpo::test::quote;
using grpo::test::TempDir;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

// The first reply of `type` in a sample's recorded replies.
json reply_of(const fs::path& file, const std::string& type) {
  for (const auto& j : grpo::test::read_jsonl(file))
    if (j.value("type", "") == type) return j;
  throw std::runtime_error(file.string() + ": no '" + type + "' reply");
}

}  // namespace

TEST_CASE("old formats: every committed sample of a state and its log opens and gives back what it recorded") {
  const auto samples = grpo::test::fixtures_dir() / "formats";
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(samples))
    if (e.is_directory() && fs::exists(e.path() / "state")) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  REQUIRE_FALSE(dirs.empty());
  const auto policy = grpo::test::fixtures_dir() / "peft" / "policy";
  for (const auto& sample : dirs) {
    CAPTURE(sample.filename().string());
    TempDir tmp;  // opening writes (a session record, a checkpoint at the end): never the fixture itself
    fs::copy(sample / "state", tmp / "state", fs::copy_options::recursive);
    const auto recorded = reply_of(sample / "session-2.jsonl", "stats");      // the state as its writer left it
    const auto evaluation = grpo::test::read_jsonl(sample / "evaluation.jsonl");  // the probabilities it gave then

    // The log reads line by line, and the report of it renders.
    const auto log = grpo::online::read_log((tmp / "state" / "log.jsonl").string());
    CHECK(std::count_if(log.begin(), log.end(), [](const json& r) { return r.value("type", "") == "feedback"; }) ==
          recorded.at("all_sessions").at("answered").get<int>());
    const auto rc = grpo::test::run_shell(grpo::test::cli() + " report --format json -o " + quote(tmp / "report.json") + " " +
                                          quote(tmp / "state" / "log.jsonl") + " 2> " + quote(tmp / "err.txt"));
    CHECK_MESSAGE(rc.exit_code == 0, grpo::test::read_file(tmp / "err.txt"));

    grpo::online::OnlineOptions o;
    o.policy_dir = policy.string();
    o.state_dir = (tmp / "state").string();
    o.num_threads = 1;
    o.batch_turns = 2;
    grpo::online::EmotionManager m(o);
    const auto& report = m.open_report();
    CHECK(report.session == recorded.at("session").get<std::int64_t>() + 1);
    CHECK(report.checkpoint == evaluation.front().at("checkpoint").get<std::int64_t>());
    CHECK(report.rebuilt_turns == recorded.at("buffered").get<std::size_t>());
    const auto s = m.stats();
    CHECK(s.updates == recorded.at("updates").get<std::int64_t>());
    CHECK(s.applied_turns == recorded.at("applied_turns").get<std::int64_t>());
    CHECK(s.buffered == recorded.at("buffered").get<std::size_t>());
    CHECK(s.all_sessions.turns == recorded.at("all_sessions").at("turns").get<std::int64_t>());
    CHECK(s.all_sessions.answered == recorded.at("all_sessions").at("answered").get<std::int64_t>());
    CHECK(s.all_sessions.approved == recorded.at("all_sessions").at("approved").get<std::int64_t>());

    // The adapters of the checkpoint give the probabilities they gave when the sample was written.
    const auto inputs = grpo::test::read_jsonl(sample / "evaluation-input.jsonl");
    std::size_t compared = 0;
    for (const auto& j : evaluation) {
      if (j.value("type", "") != "decision") continue;
      REQUIRE(compared < inputs.size());
      const auto& in = inputs[compared];
      CHECK(j.at("id") == in.at("id"));
      const auto probs = m.probabilities(in.at("human").get<std::string>(),
                                         in.contains("robot") ? std::optional<std::string>(in.at("robot").get<std::string>())
                                                              : std::nullopt);
      const auto& labels = m.labels();
      for (std::size_t c = 0; c < labels.size(); ++c)
        CHECK(std::abs(probs[c] - j.at("probs").at(labels[c]).get<double>()) < 1e-6);
      ++compared;
    }
    CHECK(compared == inputs.size());
    // And it goes on learning: the rebuilt answer and one more make an update.
    const auto d = m.decide("One more turn!", std::string("Great!"));
    m.feedback(d.id, true);
    m.finish();
    CHECK(m.stats().updates == recorded.at("updates").get<std::int64_t>() + 1);
  }
}
