// The session report of an online run: figures of a hand-made log checked against hand-computed
// numbers, strict record checks, the JSON layout, Markdown and HTML output.

#include "test_util.hpp"

#include <grpo/online/report.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <string>
#include <vector>

using namespace grpo::online;
using grpo::test::error_of;
using grpo::test::TempDir;
using grpo::test::write_file;
using nlohmann::json;

namespace {

// 120 interactions over sessions 1 (1-40), 2 (41-80) and 3 (81-120), plus a session 4 without turns.
//   silent:   every 20th interaction (20, 40, ..., 120)
//   approved: 1-60 the odd ones (about 50%); 61-120 all but those ending in 5 (about 90%)
//   shown:    i % 4 == 0 Joy/Hope, 1 or 2 Interest/Desire, 3 Anger/Frustration
//   latency:  i ms; interaction 7 truncated
//   updates:  after 30, 60, 90, 110 (kl 0.1 0.3 0.2 0.6, kl_max 0.2 0.5 0.4 0.9, loss 0.1 0.2 -0.1 0.2,
//             clip 0.5 0.75 1 0.25, entropy 1 0.9 0.8 0.7, ms 100 200 400 300); one discarded after 100
//   tutor:    interactions 11-20: truth true for 11 12 13 15 17 19 20; 12 answered "no" (a flip); 20 silent
bool silent(int i) { return i % 20 == 0; }
bool approved(int i) { return i <= 60 ? i % 2 == 1 : i % 10 != 5; }
std::string emotion(int i) {
  const int k = i % 4;
  return k == 0 ? "Joy/Hope" : k == 3 ? "Anger/Frustration" : "Interest/Desire";
}
int session_of(int i) { return i <= 40 ? 1 : i <= 80 ? 2 : 3; }

std::vector<json> hand_made_log() {
  std::vector<json> log;
  const double kl[] = {0.1, 0.3, 0.2, 0.6}, kl_max[] = {0.2, 0.5, 0.4, 0.9}, loss[] = {0.1, 0.2, -0.1, 0.2},
               clip[] = {0.5, 0.75, 1.0, 0.25}, entropy[] = {1.0, 0.9, 0.8, 0.7}, ms[] = {100, 200, 400, 300};
  const int update_after[] = {30, 60, 90, 110};
  int step = 0, prev = 0;
  for (int i = 1; i <= 120; ++i) {
    const int s = session_of(i);
    if (s != prev) {
      if (prev) log.push_back({{"type", "end"}, {"session", prev}});
      log.push_back({{"type", "session"}, {"session", s}, {"policy_step", step}});
      prev = s;
    }
    const std::string id = "t" + std::to_string(i);
    log.push_back({{"type", "turn"}, {"session", s}, {"id", id}, {"seq", i}, {"human", "h" + std::to_string(i)},
                   {"robot", "r" + std::to_string(i)}, {"candidates", std::vector<std::string>(4, emotion(i))},
                   {"shown", 0}, {"emotion", emotion(i)}, {"logp", {-1.0, -2.0}}, {"policy_step", step},
                   {"truncated", i == 7}, {"latency_ms", static_cast<double>(i)}});
    if (!silent(i))
      log.push_back({{"type", "feedback"}, {"session", s}, {"id", id}, {"approved", approved(i)},
                     {"emotion", emotion(i)}, {"rewards", {3.0, 3.0, 3.0, 3.0}}});
    if (i >= 11 && i <= 20) {
      const bool truth = i != 14 && i != 16 && i != 18;
      const std::string answer = i == 20 ? "silent" : (i == 12 ? "no" : (truth ? "yes" : "no"));
      log.push_back({{"type", "tutor"}, {"session", s}, {"id", id}, {"accepted", json::array({"Joy/Hope"})}, {"truth", truth},
                     {"answer", answer}, {"late_by", 0}});
    }
    for (int k = 0; k < 4; ++k)
      if (i == update_after[k]) {
        ++step;
        log.push_back({{"type", "update"}, {"session", s}, {"step", step}, {"turns", 8 * step}, {"batch", 8},
                       {"kl", kl[k]}, {"kl_max", kl_max[k]}, {"loss", loss[k]}, {"clip_frac", clip[k]},
                       {"entropy", entropy[k]}, {"zero_std_frac", 0.0}, {"grad_norm", 1.0}, {"reward_mean", 1.5},
                       {"ms", ms[k]}});
      }
    if (i == 100)
      log.push_back({{"type", "update"}, {"session", s}, {"discarded", true}, {"reason", "the loss is not finite"},
                     {"step", step}, {"turn_keys", json::array()}, {"ms", 5.0}});
  }
  log.push_back({{"type", "end"}, {"session", 3}});
  log.push_back({{"type", "session"}, {"session", 4}});
  log.push_back({{"type", "end"}, {"session", 4}});
  return log;
}

std::string dump_lines(const std::vector<json>& records) {
  std::string text;
  for (const auto& r : records) text += r.dump() + "\n";
  return text;
}

json turn(int session, const std::string& id, const std::string& emotion = "Joy/Hope") {
  return {{"type", "turn"}, {"session", session}, {"id", id}, {"emotion", emotion}, {"latency_ms", 2.5}};
}
json feedback(int session, const std::string& id, bool ok) {
  return {{"type", "feedback"}, {"session", session}, {"id", id}, {"approved", ok}};
}

}  // namespace

TEST_SUITE("online") {

TEST_CASE("report: totals, bins, rolling window and target of a hand-made log") {
  const auto r = compute_report(hand_made_log());
  CHECK(r.totals.interactions == 120);
  CHECK(r.totals.answered == 114);
  CHECK(r.totals.approved == 81);
  CHECK(r.totals.silent == 6);
  CHECK(r.totals.sessions == 4);
  CHECK(r.totals.truncated == 1);
  CHECK(*r.totals.approval == doctest::Approx(81.0 / 114.0));

  // Table 2: bins of 50 (the last one short).
  REQUIRE(r.bins.size() == 3);
  CHECK(r.bins[0].first == 1);
  CHECK(r.bins[0].last == 50);
  CHECK(r.bins[0].turns() == 50);
  CHECK(r.bins[0].answered == 48);  // 20 and 40 silent
  CHECK(r.bins[0].approved == 25);  // the odd ones
  CHECK(*r.bins[0].approval == doctest::Approx(25.0 / 48.0));
  CHECK(r.bins[1].first == 51);
  CHECK(r.bins[1].last == 100);
  CHECK(r.bins[1].answered == 47);  // 60, 80, 100 silent
  CHECK(r.bins[1].approved == 39);  // 51-59: 5 of 9; 61-99: 34 of 38 (65, 75, 85, 95 rejected)
  CHECK(r.bins[2].first == 101);
  CHECK(r.bins[2].last == 120);
  CHECK(r.bins[2].answered == 19);
  CHECK(r.bins[2].approved == 17);  // 105, 115 rejected
  CHECK(*r.bins[2].approval == doctest::Approx(17.0 / 19.0));

  // Figure 2: cumulative from the first answer, rolling once 30 answers exist.
  REQUIRE(r.cumulative.size() == 120);
  REQUIRE(r.rolling.size() == 120);
  CHECK(*r.cumulative[0] == 1.0);
  CHECK(*r.cumulative[1] == 0.5);
  CHECK(*r.cumulative[29] == doctest::Approx(15.0 / 29.0));  // 29 answers by interaction 30
  CHECK(*r.cumulative[119] == doctest::Approx(81.0 / 114.0));
  CHECK_FALSE(r.rolling[29].has_value());                    // 29 answers: no full window yet
  CHECK(*r.rolling[30] == doctest::Approx(16.0 / 30.0));     // 1-31 without 20: 16 odd of 30
  CHECK(*r.rolling[31] == doctest::Approx(15.0 / 30.0));
  CHECK(*r.rolling[88] == doctest::Approx(26.0 / 30.0));     // interaction 89
  CHECK(*r.rolling[89] == doctest::Approx(0.9));             // 90: 59 and 61-90 without 80: 27 of 30
  CHECK(*r.rolling[94] == doctest::Approx(26.0 / 30.0));     // 95 rejected: below again
  CHECK(*r.rolling[114] == doctest::Approx(26.0 / 30.0));    // 115 rejected
  CHECK(*r.rolling[119] == doctest::Approx(0.9));            // 120 silent: unchanged
  CHECK(r.target.reached_at == 90u);
  CHECK(r.target.stays_above_from == 116u);

  // A stricter target is never reached; a window longer than the answers never fills.
  ReportOptions strict;
  strict.target = 0.95;
  const auto rs = compute_report(hand_made_log(), strict);
  CHECK_FALSE(rs.target.reached_at.has_value());
  CHECK_FALSE(rs.target.stays_above_from.has_value());
  ReportOptions wide;
  wide.window = 115;
  wide.bin_size = 40;
  const auto rw = compute_report(hand_made_log(), wide);
  CHECK_FALSE(rw.rolling.back().has_value());
  CHECK_FALSE(rw.target.reached_at.has_value());
  REQUIRE(rw.bins.size() == 3);
  CHECK(rw.bins[1].first == 41);
  CHECK(rw.bins[1].answered == 38);
  CHECK(rw.bins[1].approved == 27);
}

TEST_CASE("report: sessions, emotions, updates, latency, tutor and rejected turns") {
  const auto r = compute_report(hand_made_log());
  REQUIRE(r.sessions.size() == 4);
  CHECK(r.sessions[0].session == 1);
  CHECK(r.sessions[0].turns == 40);
  CHECK(r.sessions[0].answered == 38);
  CHECK(r.sessions[0].approved == 20);
  CHECK(r.sessions[1].approved == 27);
  CHECK(r.sessions[2].answered == 38);
  CHECK(r.sessions[2].approved == 34);
  CHECK(r.sessions[3].session == 4);
  CHECK(r.sessions[3].turns == 0);
  CHECK_FALSE(r.sessions[3].approval.has_value());
  REQUIRE(r.first_session.has_value());
  REQUIRE(r.last_session.has_value());
  CHECK(r.first_session->session == 1);
  CHECK(*r.first_session->approval == doctest::Approx(20.0 / 38.0));
  CHECK(r.last_session->session == 3);  // session 4 has no answer
  CHECK(*r.last_session->approval == doctest::Approx(34.0 / 38.0));
  REQUIRE(r.session_starts.size() == 3);
  CHECK(r.session_starts[1].interaction == 41);
  CHECK(r.session_starts[2].session == 3);

  // Table 3: most shown first, ties by name.
  REQUIRE(r.emotions.size() == 3);
  CHECK(r.emotions[0].emotion == "Interest/Desire");
  CHECK(r.emotions[0].shown == 60);
  CHECK(r.emotions[0].answered == 60);
  CHECK(r.emotions[0].approved == 42);
  CHECK(r.emotions[1].emotion == "Anger/Frustration");
  CHECK(r.emotions[1].shown == 30);
  CHECK(r.emotions[1].approved == 27);
  CHECK(r.emotions[2].emotion == "Joy/Hope");
  CHECK(r.emotions[2].shown == 30);
  CHECK(r.emotions[2].answered == 24);  // every silent turn showed Joy/Hope
  CHECK(r.emotions[2].approved == 12);
  CHECK(*r.emotions[2].approval == 0.5);

  // Figure 3 and the training-stability figures.
  const auto& u = r.updates;
  CHECK(u.count == 4);
  CHECK(u.discarded == 1);
  CHECK(*u.mean_kl == doctest::Approx(0.3));
  CHECK(*u.max_kl == doctest::Approx(0.6));
  CHECK(*u.max_kl_max == doctest::Approx(0.9));
  CHECK(*u.mean_loss == doctest::Approx(0.1));
  CHECK(*u.mean_clip_frac == doctest::Approx(0.625));
  CHECK(*u.mean_entropy == doctest::Approx(0.85));
  REQUIRE(u.steps.size() == 4);
  CHECK(u.steps[2].step == 3);
  CHECK(u.steps[2].session == 3);
  CHECK(u.steps[2].loss == doctest::Approx(-0.1));
  REQUIRE(u.discarded_steps.size() == 1);
  CHECK(u.discarded_steps[0].session == 3);
  CHECK(u.discarded_steps[0].step == 3);
  CHECK(u.discarded_steps[0].reason == "the loss is not finite");

  // Nearest-rank percentiles of 1..120 ms and of 100, 200, 300, 400 ms (discarded updates left out).
  CHECK(r.decision_latency.count == 120);
  CHECK(*r.decision_latency.p50 == 60.0);
  CHECK(*r.decision_latency.p90 == 108.0);
  CHECK(*r.decision_latency.p99 == 119.0);
  CHECK(*r.decision_latency.max == 120.0);
  CHECK(r.update_latency.count == 4);
  CHECK(*r.update_latency.p50 == 200.0);
  CHECK(*r.update_latency.p90 == 400.0);
  CHECK(*r.update_latency.p99 == 400.0);
  CHECK(*r.update_latency.max == 400.0);

  REQUIRE(r.tutor.has_value());
  CHECK(r.tutor->records == 10);
  CHECK(r.tutor->truthful == 7);
  CHECK(*r.tutor->true_approval == doctest::Approx(0.7));
  CHECK(r.tutor->answered == 9);
  CHECK(r.tutor->flipped == 1);
  CHECK(*r.tutor->flip_rate == doctest::Approx(1.0 / 9.0));
  CHECK(r.tutor->silent == 1);
  CHECK(*r.tutor->silence_rate == doctest::Approx(0.1));
  CHECK(r.bins[0].tutor_turns == 10);
  CHECK(r.bins[0].truthful == 7);
  CHECK(*r.bins[0].true_approval == doctest::Approx(0.7));
  CHECK_FALSE(r.bins[1].true_approval.has_value());

  // The last ten rejected turns, oldest first.
  REQUIRE(r.rejected.size() == 10);
  const std::size_t expected[] = {52, 54, 56, 58, 65, 75, 85, 95, 105, 115};
  for (std::size_t k = 0; k < 10; ++k) CHECK(r.rejected[k].interaction == expected[k]);
  CHECK(r.rejected[9].session == 3);
  CHECK(r.rejected[9].id == "t115");
  CHECK(r.rejected[9].human == "h115");
  CHECK(r.rejected[9].robot == std::optional<std::string>("r115"));
  CHECK(r.rejected[9].emotion == "Anger/Frustration");

  // Without tutor records there is no tutor summary.
  auto plain = hand_made_log();
  plain.erase(std::remove_if(plain.begin(), plain.end(), [](const json& j) { return j["type"] == "tutor"; }),
              plain.end());
  CHECK_FALSE(compute_report(plain).tutor.has_value());
}

TEST_CASE("report: JSON layout") {
  const auto text = to_json(compute_report(hand_made_log()));
  std::vector<std::string> keys;
  const auto ordered = nlohmann::ordered_json::parse(text);
  for (const auto& [k, v] : ordered.items()) keys.push_back(k);
  CHECK(keys == std::vector<std::string>{"version", "source", "options", "totals", "bins", "cumulative", "rolling",
                                         "target", "sessions", "first_session", "last_session", "emotions",
                                         "updates", "latency", "tutor", "rejected_turns", "questionnaires"});
  const auto j = json::parse(text);
  CHECK(j["version"] == 1);
  CHECK(j["options"] == json{{"bin_size", 50}, {"window", 30}, {"target", 0.9}});
  CHECK(j["totals"]["interactions"] == 120);
  CHECK(j["totals"]["rejected"] == 33);
  CHECK(j["totals"]["silent"] == 6);
  CHECK(j["bins"][0] == json{{"first", 1}, {"last", 50}, {"turns", 50}, {"answered", 48}, {"approved", 25},
                             {"silent", 2}, {"approval", 25.0 / 48.0}, {"tutor_turns", 10}, {"true_approval", 0.7}});
  CHECK(j["bins"][2]["true_approval"].is_null());
  CHECK(j["rolling"][29].is_null());
  CHECK(j["rolling"][89].get<double>() == doctest::Approx(0.9));
  CHECK(j["cumulative"].size() == 120);
  CHECK(j["target"] == json{{"value", 0.9}, {"window", 30}, {"reached_at", 90}, {"stays_above_from", 116}});
  CHECK(j["sessions"][3]["approval"].is_null());
  CHECK(j["first_session"]["session"] == 1);
  CHECK(j["last_session"]["session"] == 3);
  CHECK(j["emotions"][0]["emotion"] == "Interest/Desire");
  CHECK(j["updates"]["count"] == 4);
  CHECK(j["updates"]["discarded"] == 1);
  CHECK(j["updates"]["max_kl"].get<double>() == doctest::Approx(0.6));
  CHECK(j["updates"]["steps"].size() == 4);
  CHECK(j["updates"]["discarded_steps"][0]["reason"] == "the loss is not finite");
  CHECK(j["latency"]["decision_ms"] == json{{"count", 120}, {"p50", 60.0}, {"p90", 108.0}, {"p99", 119.0},
                                            {"max", 120.0}});
  CHECK(j["tutor"]["flipped"] == 1);
  CHECK(j["rejected_turns"][0]["interaction"] == 52);

  // An empty log: counts are 0, every ratio is null.
  const auto e = json::parse(to_json(compute_report({})));
  CHECK(e["totals"]["approval"].is_null());
  CHECK(e["bins"].empty());
  CHECK(e["target"]["reached_at"].is_null());
  CHECK(e["first_session"].is_null());
  CHECK(e["updates"]["mean_kl"].is_null());
  CHECK(e["latency"]["update_ms"]["p50"].is_null());
  CHECK(e["tutor"].is_null());
}

TEST_CASE("report: malformed records name the record; unknown types are ignored") {
  const auto err = [](std::vector<json> records) { return error_of([&] { compute_report(records); }); };
  CHECK(err({json::array()}) == "record 1: not a JSON object");
  CHECK(err({turn(1, "t0"), {{"session", 1}}}) == "record 2: missing \"type\"");
  CHECK(err({{{"type", 3}, {"session", 1}}}) == "record 1: \"type\" must be a string, got number");
  CHECK(err({{{"type", "turn"}, {"id", "t0"}}}) == "record 1 (turn): missing \"session\"");
  CHECK(err({{{"type", "turn"}, {"session", "1"}}}) == "record 1 (turn): \"session\" must be an integer, got string");
  auto no_latency = turn(1, "t0");
  no_latency.erase("latency_ms");
  CHECK(err({no_latency}) == "record 1 (turn): missing \"latency_ms\"");
  auto bad_human = turn(1, "t0");
  bad_human["human"] = 5;
  CHECK(err({bad_human}) == "record 1 (turn): \"human\" must be a string, got number");
  auto null_robot = turn(1, "t0");
  null_robot["robot"] = nullptr;  // a turn without the robot's line
  CHECK(err({null_robot}) == "(no exception)");
  CHECK(err({turn(1, "t0"), turn(1, "t0")}) ==
        "record 2 (turn): a second record for turn 't0' of session 1 (first: record 1)");
  CHECK(err({turn(1, "t0"), turn(2, "t0")}) == "(no exception)");  // ids are per session
  CHECK(err({turn(1, "t0"), feedback(2, "t0", true)}) == "record 2 (feedback): no turn 't0' of session 2 in the log");
  CHECK(err({turn(1, "t0"), feedback(1, "t0", true), feedback(1, "t0", false)}) ==
        "record 3 (feedback): turn 't0' of session 1 already has feedback (record 2)");
  CHECK(err({turn(1, "t0"), {{"type", "feedback"}, {"session", 1}, {"id", "t0"}, {"approved", "yes"}}}) ==
        "record 2 (feedback): \"approved\" must be a boolean, got string");
  CHECK(err({turn(1, "t0"), {{"type", "feedback"}, {"session", 1}, {"id", "t0"}, {"approved", true},
                             {"emotion", "Anger/Frustration"}}}) ==
        "record 2 (feedback): emotion \"Anger/Frustration\" is not the one turn 't0' of session 1 showed "
        "(\"Joy/Hope\")");
  CHECK(err({turn(1, "t0"), {{"type", "tutor"}, {"session", 1}, {"id", "t0"}, {"truth", true}, {"answer", "maybe"}}}) ==
        "record 2 (tutor): \"answer\" must be \"yes\", \"no\" or \"silent\", got \"maybe\"");
  CHECK(err({turn(1, "t0"), {{"type", "tutor"}, {"session", 1}, {"id", "t0"}, {"answer", "yes"}}}) ==
        "record 2 (tutor): missing \"truth\"");
  CHECK(err({turn(1, "t0"), {{"type", "tutor"}, {"session", 1}, {"id", "t0"}, {"truth", true}, {"answer", "yes"},
                             {"accepted", json::array({"Joy/Hope", 3})}}}) ==
        "record 2 (tutor): \"accepted\" must be an array of strings, got array");
  CHECK(err({{{"type", "update"}, {"session", 1}, {"step", 1}, {"kl", 0.1}, {"kl_max", 0.2}, {"loss", 0.0},
              {"clip_frac", 0.0}, {"entropy", 1.0}}}) == "record 1 (update): missing \"ms\"");
  CHECK(err({{{"type", "update"}, {"session", 1}, {"step", 1.5}}}) ==
        "record 1 (update): \"step\" must be an integer, got number");
  CHECK(err({{{"type", "update"}, {"session", 1}, {"discarded", true}}}) == "(no exception)");

  // Unknown types (a later version's, another tool's) are skipped without looking inside; a feedback
  // record may come before its turn.
  const auto r = compute_report({{{"type", "note"}, {"anything", 1}}, feedback(1, "t0", false), turn(1, "t0")});
  CHECK(r.totals.interactions == 1);
  CHECK(r.totals.answered == 1);
  CHECK(r.totals.approved == 0);

  // Options out of range.
  ReportOptions bad;
  bad.bin_size = 0;
  CHECK_THROWS_WITH_AS(compute_report({}, bad), "report options: bin_size must be at least 1, got 0",
                       std::invalid_argument);
  bad = {};
  bad.target = 1.5;
  CHECK_THROWS_AS(compute_report({}, bad), std::invalid_argument);
}

TEST_CASE("report: load_report reads a file and names its lines") {
  TempDir tmp;
  const auto path = (tmp / "log.jsonl").string();
  write_file(path, dump_lines(hand_made_log()) + "{\"type\":\"turn\",\"sess");  // a torn last line is ignored
  const auto r = load_report(path);
  CHECK(r.source == path);
  CHECK(r.totals.interactions == 120);
  CHECK(json::parse(to_json(r))["source"] == path);

  auto bad = turn(1, "t1");
  bad.erase("emotion");
  write_file(path, turn(1, "t0").dump() + "\n\n" + bad.dump() + "\n");  // line 2 is blank
  CHECK(error_of([&] { load_report(path); }) == path + ":3 (turn): missing \"emotion\"");
  write_file(path, "not json\n" + turn(1, "t0").dump() + "\n");
  CHECK(error_of([&] { load_report(path); }) == path + ":1: not a JSON object");
  CHECK(error_of([&] { load_report((tmp / "missing.jsonl").string()); }) ==
        "cannot read the log " + (tmp / "missing.jsonl").string() + ": no such file");
}

TEST_CASE("report: Markdown has the bins table and the figures") {
  const auto md = to_markdown(compute_report(hand_made_log()));
  CHECK(md.find("## Approval in bins of 50 interactions") != std::string::npos);
  CHECK(md.find("| Interactions | n | YES | NO | Silent | YES % | True % |") != std::string::npos);
  CHECK(md.find("| 1\u201350 | 48 | 25 | 23 | 2 | 52.1 | 70.0 |") != std::string::npos);
  CHECK(md.find("| 51\u2013100 | 47 | 39 | 8 | 3 | 83.0 | - |") != std::string::npos);
  CHECK(md.find("| 101\u2013120 | 19 | 17 | 2 | 1 | 89.5 | - |") != std::string::npos);
  CHECK(md.find("| Total | 114 | 81 | 33 | 6 | 71.1 | 70.0 |") != std::string::npos);
  CHECK(md.find("Reaches 90% at interaction 90; stays at or above it from interaction 116 on.") != std::string::npos);
  CHECK(md.find("First session (1): 52.6%; last session (3): 89.5%.") != std::string::npos);
  CHECK(md.find("| Interest/Desire | 60 | 60 | 42 | 70.0 |") != std::string::npos);
  CHECK(md.find("4 updates: mean KL 0.300, max 0.600") != std::string::npos);
  CHECK(md.find("| Decision | 120 | 60.0 | 108.0 | 119.0 | 120.0 |") != std::string::npos);
}

TEST_CASE("report: HTML is one self-contained page with escaped log text") {
  std::vector<json> log = {turn(1, "t0", "<b>Joy</b>"), feedback(1, "t0", false)};
  log[0]["human"] = "<script>alert('hi')</script>";
  log[0]["robot"] = "Tom & \"Jerry\"";
  const auto small = compute_report(log);
  const auto html = to_html(small);
  CHECK(html.rfind("<!doctype html>", 0) == 0);
  CHECK(html.find("<script") == std::string::npos);  // no script at all, and the utterance is escaped
  CHECK(html.find("&lt;script&gt;alert(&#39;hi&#39;)&lt;/script&gt;") != std::string::npos);
  CHECK(html.find("Tom &amp; &quot;Jerry&quot;") != std::string::npos);
  CHECK(html.find("&lt;b&gt;Joy&lt;/b&gt;") != std::string::npos);
  CHECK(html.find("<b>Joy") == std::string::npos);
  CHECK(html.find("http://") == html.find("http://www.w3.org/2000/svg"));  // only the SVG namespace
  CHECK(html.find("https://") == std::string::npos);
  CHECK(html.find("<link") == std::string::npos);
  CHECK(html.find("<img") == std::string::npos);

  const auto full = compute_report(hand_made_log());
  const auto page = to_html(full);
  CHECK(page.find("<svg") != std::string::npos);
  CHECK(page.find("Rolling 30") != std::string::npos);
  CHECK(page.find("Target 90%") != std::string::npos);
  CHECK(page.find("KL (batch mean)") != std::string::npos);
  CHECK(page.find("Simulated tutor") != std::string::npos);
  CHECK(page.find("<span class=\"tag\">first</span>") != std::string::npos);
  CHECK(page.find("Baseline") == std::string::npos);
  ReportOptions short_window;
  short_window.window = 10;
  const auto baseline = compute_report(hand_made_log(), short_window);
  const auto with_baseline = to_html(full, &baseline);
  CHECK(with_baseline.find("Baseline rolling 10 (71.1% overall)") != std::string::npos);
  CHECK(with_baseline.find("<path d=\"") != std::string::npos);
  // the dashed baseline: a path and its legend sample
  const auto dashed = with_baseline.find("stroke-dasharray=\"7 5\"");
  REQUIRE(dashed != std::string::npos);
  CHECK(with_baseline.find("stroke-dasharray=\"7 5\"", dashed + 1) != std::string::npos);
  // An empty log still renders.
  CHECK(to_html(compute_report({})).find("No interactions in this log.") != std::string::npos);
}

}  // TEST_SUITE

TEST_CASE("report: questionnaires filled in during a run are listed over time") {
  using nlohmann::json;
  std::vector<json> log = {
      {{"type", "session"}, {"session", 1}},
      {{"type", "turn"}, {"session", 1}, {"id", "a"}, {"emotion", "Joy/Hope"}, {"latency_ms", 1.0}},
      {{"type", "feedback"}, {"session", 1}, {"id", "a"}, {"approved", true}},
      {{"type", "questionnaire"}, {"session", 1}, {"name", "q"}, {"answers", {{"clear", 3}, {"why", "<b>ok</b>"}}}},
      {{"type", "turn"}, {"session", 1}, {"id", "b"}, {"emotion", "Joy/Hope"}, {"latency_ms", 1.0}},
      {{"type", "questionnaire"}, {"session", 1}, {"name", "q"}, {"answers", {{"clear", 5}}}},
  };
  const auto r = grpo::online::compute_report(log);
  REQUIRE(r.questionnaires.size() == 2);
  CHECK(r.questionnaires[0].interaction == 1);
  CHECK(r.questionnaires[1].interaction == 2);
  CHECK(r.questionnaires[1].answers.at("clear") == 5);
  const auto j = json::parse(grpo::online::to_json(r));
  CHECK(j.at("questionnaires").size() == 2);
  CHECK(j.at("questionnaires")[0].at("answers").at("why") == "<b>ok</b>");
  CHECK(grpo::online::to_markdown(r).find("## Questionnaires over time") != std::string::npos);
  const auto html = grpo::online::to_html(r);
  CHECK(html.find("Questionnaires over time") != std::string::npos);
  CHECK(html.find("&lt;b&gt;ok&lt;/b&gt;") != std::string::npos);
  log.push_back({{"type", "questionnaire"}, {"session", 1}, {"answers", 3}});
  CHECK(grpo::test::error_of([&] { grpo::online::compute_report(log); }).find("\"answers\" must be an object") != std::string::npos);
}

TEST_CASE("report: trained, replayed and gradient-carrying turns of the updates") {
  // The hand-made log predates the counts: none is reported.
  CHECK_FALSE(compute_report(hand_made_log()).updates.gradient_turns.has_value());

  auto log = hand_made_log();
  std::int64_t i = 0;
  for (auto& r : log)
    if (r.at("type") == "update" && !r.value("discarded", false)) {
      r["replayed"] = 4 * i;        // 0, 4, 8, 12
      r["gradient_turns"] = 8 + i;  // 8, 9, 10, 11
      ++i;
    }
  REQUIRE(i == 4);
  const auto r = compute_report(log);
  REQUIRE(r.updates.gradient_turns.has_value());
  CHECK(*r.updates.new_turns == 32);
  CHECK(*r.updates.replayed_turns == 24);
  CHECK(*r.updates.gradient_turns == 38);
  CHECK(grpo::online::to_markdown(r).find("38 of 56 trained turns carried a gradient (32 new, 24 replayed: 6.0 per update)") !=
        std::string::npos);
}
