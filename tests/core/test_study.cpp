// Study mode (torch-free half): the Williams design and its imbalance text, blind labels, the
// questionnaire format and terminal answers, the Wilcoxon signed-rank test on hand-worked examples
// (exact and normal branches, zeros and ties), and the study report of a hand-made study directory.

#include "test_util.hpp"

#include <grpo/study/design.hpp>
#include <grpo/study/questionnaire.hpp>
#include <grpo/study/study_report.hpp>
#include <grpo/study/wilcoxon.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

using namespace grpo::study;
using grpo::test::error_of;
using grpo::test::TempDir;
using grpo::test::write_file;
using nlohmann::json;

namespace {

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// Brute force: the number of the 2^m sign assignments of `ranks` whose positive sum is <= t.
std::size_t count_at_most(const std::vector<double>& ranks, double t) {
  std::size_t count = 0;
  for (std::size_t mask = 0; mask < (std::size_t{1} << ranks.size()); ++mask) {
    double plus = 0;
    for (std::size_t i = 0; i < ranks.size(); ++i)
      if ((mask >> i) & 1) plus += ranks[i];
    count += plus <= t + 1e-9;
  }
  return count;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Design

TEST_CASE("williams_design: Latin squares balanced for first-order carry-over (2 to 7 conditions)") {
  CHECK(williams_design(2) == std::vector<std::vector<int>>{{0, 1}, {1, 0}});
  CHECK(williams_design(3) ==
        std::vector<std::vector<int>>{{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}, {0, 2, 1}, {1, 0, 2}});
  CHECK(williams_design(4) == std::vector<std::vector<int>>{{0, 1, 3, 2}, {1, 2, 0, 3}, {2, 3, 1, 0}, {3, 0, 2, 1}});
  for (int n = 2; n <= 7; ++n) {
    CAPTURE(n);
    const auto rows = williams_design(n);
    const std::size_t squares = n % 2 ? 2 : 1;
    REQUIRE(rows.size() == squares * static_cast<std::size_t>(n));
    // Every row an order of all conditions.
    for (const auto& row : rows) {
      auto sorted = row;
      std::sort(sorted.begin(), sorted.end());
      std::vector<int> all(static_cast<std::size_t>(n));
      for (int c = 0; c < n; ++c) all[static_cast<std::size_t>(c)] = c;
      CHECK(sorted == all);
    }
    // Each square: every condition once at every position.
    for (std::size_t sq = 0; sq < squares; ++sq)
      for (int pos = 0; pos < n; ++pos) {
        std::set<int> at;
        for (int i = 0; i < n; ++i) at.insert(rows[sq * static_cast<std::size_t>(n) + static_cast<std::size_t>(i)][static_cast<std::size_t>(pos)]);
        CHECK(at.size() == static_cast<std::size_t>(n));
      }
    // Every ordered pair (a right before b) equally often: once for even n, twice for odd n.
    std::map<std::pair<int, int>, int> pairs;
    for (const auto& row : rows)
      for (std::size_t p = 0; p + 1 < row.size(); ++p) pairs[{row[p], row[p + 1]}]++;
    CHECK(pairs.size() == static_cast<std::size_t>(n * (n - 1)));
    for (const auto& entry : pairs) CHECK(entry.second == static_cast<int>(squares));
  }
  CHECK(error_of([] { williams_design(1); }) == "williams_design: a study needs at least 2 conditions, got 1");
}

TEST_CASE("assign_orders: participant i gets sequence i mod rows; the imbalance says how it is off") {
  const auto plan = assign_orders({"P01", "P02", "P03", "P04"}, 2);
  CHECK(plan.sequences == 2);
  CHECK(plan.balanced);
  CHECK(plan.imbalance.empty());
  REQUIRE(plan.assignments.size() == 4);
  CHECK(plan.assignments[1].participant == "P02");
  CHECK(plan.assignments[1].order == std::vector<int>{1, 0});
  CHECK(plan.assignments[2].sequence == 0);

  // 10 participants over 3 conditions: 6 sequences, the first 4 used twice. Position counts:
  // rows 0-5 give every condition twice at every position; rows 0-3 again ({0,1,2}, {1,2,0},
  // {2,0,1}, {2,1,0}) add, at positions 1/2/3: condition 0: 1/1/2, 1: 1/2/1, 2: 2/1/1.
  std::vector<std::string> ten;
  for (int i = 1; i <= 10; ++i) ten.push_back("P" + std::to_string(i));
  const auto odd = assign_orders(ten, 3);
  CHECK(odd.sequences == 6);
  CHECK_FALSE(odd.balanced);
  CHECK(odd.imbalance ==
        "10 participants over 6 sequences: sequences 1-4 used twice, 5-6 once; position counts per condition: "
        "0: 3/3/4, 1: 3/4/3, 2: 4/3/3 (times at positions 1/2/3)");
  CHECK(odd.assignments[9].sequence == 3);
  CHECK(odd.assignments[9].order == std::vector<int>{2, 1, 0});
  CHECK(assign_orders({"a", "b", "c"}, 2).imbalance ==
        "3 participants over 2 sequences: sequence 1 used twice, 2 once; position counts per condition: 0: 2/1, "
        "1: 1/2 (times at positions 1/2)");
  CHECK(assign_orders({"a"}, 4).imbalance ==
        "1 participant over 4 sequences: sequence 1 used once, 2-4 never; position counts per condition: "
        "0: 1/0/0/0, 1: 0/1/0/0, 2: 0/0/0/1, 3: 0/0/1/0 (times at positions 1/2/3/4)");

  CHECK(error_of([] { assign_orders({"P01", "P02", "P01"}, 2); }) ==
        "assign_orders: duplicate participant id \"P01\" (participants 1 and 3)");
  CHECK(error_of([] { assign_orders({"P01", ""}, 2); }) == "assign_orders: participant 2 has an empty id");
  CHECK(error_of([] { assign_orders({}, 2); }) == "assign_orders: no participants");
  CHECK(error_of([] { assign_orders({"P01"}, 0); }) == "assign_orders: a study needs at least 2 conditions, got 0");
}

TEST_CASE("blind_label: by position only, never the condition") {
  CHECK(blind_label(0) == "robot A");
  CHECK(blind_label(1) == "robot B");
  CHECK(blind_label(25) == "robot Z");
  CHECK(blind_label(26) == "robot AA");
  CHECK(blind_label(27) == "robot AB");
  CHECK(blind_label(701) == "robot ZZ");
  CHECK(blind_label(702) == "robot AAA");
  CHECK(contains(error_of([] { blind_label(-1); }), "at least 0"));
  // Whatever the order, the label of a position is the same, and it never names a condition.
  const std::vector<std::string> names = {"baseline", "grpo", "sft"};
  const auto plan = assign_orders({"P1", "P2", "P3", "P4", "P5", "P6"}, 3);
  for (const auto& a : plan.assignments)
    for (std::size_t pos = 0; pos < a.order.size(); ++pos) {
      const auto label = blind_label(static_cast<int>(pos));
      for (const auto& name : names) CHECK_FALSE(contains(label, name));
      CHECK_FALSE(contains(label, std::to_string(a.order[pos])));
    }
}

// ---------------------------------------------------------------------------------------------
// Questionnaire

TEST_CASE("questionnaire: the documented example parses; strict errors name the item") {
  const json example = json::parse(R"({"version": 1, "name": "mini", "items": [
      {"id": "clear_emotions", "text": "How clear were the robot's emotions?", "scale": "likert5",
       "anchors": ["Confusing emotions", "Clear emotions"]},
      {"id": "matched_speech", "text": "The robot's emotions matched what it was saying.", "scale": "and"},
      {"id": "random_emotions", "text": "Which emotions felt random or out of place?", "scale": "text"}]})");
  const auto q = parse_questionnaire(example);
  CHECK(q.name() == "mini");
  REQUIRE(q.items().size() == 3);
  CHECK(q.items()[0].scale == Scale::Likert5);
  CHECK(q.items()[0].anchors == std::vector<std::string>{"Confusing emotions", "Clear emotions"});
  CHECK(q.items()[0].label() == "Confusing emotions / Clear emotions");
  CHECK(q.items()[1].scale == Scale::AgreeNeutralDisagree);
  CHECK(q.items()[2].scale == Scale::Text);
  CHECK_FALSE(q.items()[2].numeric());
  CHECK(q.find("matched_speech") == &q.items()[1]);
  CHECK(q.find("nope") == nullptr);
  CHECK(json::parse(q.to_json()) == example);
  CHECK(Questionnaire::parse(q.to_json()).items().size() == 3);
  CHECK(error_of([] { Questionnaire::parse("{", "q.json"); }) == "q.json: not valid JSON");
  CHECK(answer_hint(q.items()[0]) == "[1 = Confusing emotions ... 5 = Clear emotions]");
  CHECK(answer_hint(q.items()[1]) == "[a = agree, n = neutral, d = disagree]");
  // Built in code: the same checks.
  CHECK(error_of([] { Questionnaire("x", {{"a", "A?", Scale::Likert5, {}}}); }) ==
        "questionnaire: item 1 (\"a\"): likert5 needs two non-empty anchors [low, high]");
  CHECK(error_of([] { Questionnaire("x", {{"a", "A?", Scale::Text, {}}, {"a", "B?", Scale::Text, {}}}); }) ==
        "questionnaire: item 2 (\"a\"): duplicate id (also item 1)");

  const auto fails = [&](const std::function<void(json&)>& edit) {
    json j = example;
    edit(j);
    return error_of([&] { parse_questionnaire(j, "q.json"); });
  };
  CHECK(fails([](json& j) { j["items"][1]["anchor"] = json::array(); }) ==
        "q.json: item 2 (\"matched_speech\"): unknown key \"anchor\" (expected anchors, id, scale, text)");
  CHECK(fails([](json& j) { j["items"][2]["id"] = "clear_emotions"; }) ==
        "q.json: item 3 (\"clear_emotions\"): duplicate id (also item 1)");
  CHECK(fails([](json& j) { j["items"][0].erase("anchors"); }) ==
        "q.json: item 1 (\"clear_emotions\"): likert5 needs \"anchors\": [low, high]");
  CHECK(fails([](json& j) { j["items"][0]["anchors"] = json::array({"only one"}); }) ==
        "q.json: item 1 (\"clear_emotions\"): \"anchors\" must be two strings [low, high], got an array of 1");
  CHECK(fails([](json& j) { j["items"][1]["anchors"] = {"a", "b"}; }) ==
        "q.json: item 2 (\"matched_speech\"): \"anchors\" are only for likert5 items, this one is and");
  CHECK(fails([](json& j) { j["items"][1]["scale"] = "likert7"; }) ==
        "q.json: item 2 (\"matched_speech\"): unknown scale \"likert7\" (expected likert5, and or text)");
  CHECK(fails([](json& j) { j["items"][1].erase("text"); }) == "q.json: item 2 (\"matched_speech\"): missing \"text\"");
  CHECK(fails([](json& j) { j["items"][1]["id"] = "has space"; }) ==
        "q.json: item 2: id \"has space\" must be non-empty letters, digits, '_', '-' or '.'");
  CHECK(fails([](json& j) { j["version"] = 2; }) == "q.json: unsupported version 2 (this build reads version 1)");
  CHECK(fails([](json& j) { j["title"] = "x"; }) == "q.json: unknown key \"title\" (expected items, name, version)");
  CHECK(fails([](json& j) { j["items"] = json::array(); }) == "q.json: \"items\" is empty");
}

TEST_CASE("questionnaire: the paper's default is 16 + 7 + 1 items and equals datasets/questionnaires/paper.json") {
  const auto q = Questionnaire::paper_default();
  std::map<Scale, int> count;
  for (const auto& item : q.items()) count[item.scale]++;
  CHECK(count[Scale::Likert5] == 16);
  CHECK(count[Scale::AgreeNeutralDisagree] == 7);
  CHECK(count[Scale::Text] == 1);
  for (const char* id : {"clear_emotions", "in_sync_emotions", "consistent_personality", "matched_speech",
                         "understood_feelings", "comfortable", "right_time", "random_emotions"})
    CHECK(q.find(id) != nullptr);
  CHECK(q.find("consistent_personality")->label() == "Inconsistent personality / Consistent personality");
  // The shipped file: same content (and it parses strictly).
  const auto path = grpo::test::source_dir() / "datasets" / "questionnaires" / "paper.json";
  const auto shipped = Questionnaire::load(path.string());
  CHECK(shipped.to_json() == q.to_json());
  CHECK(json::parse(grpo::test::read_file(path)) == json::parse(q.to_json()));
}

TEST_CASE("questionnaire: terminal answers and stored answers") {
  const auto q = Questionnaire::paper_default();
  const auto& likert = *q.find("clear_emotions");
  const auto& agree = *q.find("matched_speech");
  const auto& text = *q.find("random_emotions");
  CHECK(parse_answer(likert, "4") == json(4));
  CHECK(parse_answer(likert, " 1 \n") == json(1));
  CHECK_FALSE(parse_answer(likert, "").has_value());
  CHECK_FALSE(parse_answer(likert, "   ").has_value());
  CHECK(error_of([&] { parse_answer(likert, "6"); }) ==
        "type 1 to 5 (1 = Confusing emotions, 5 = Clear emotions), or nothing to skip");
  CHECK(error_of([&] { parse_answer(likert, "44"); }) == error_of([&] { parse_answer(likert, "0"); }));
  for (const char* a : {"a", "A", "agree", "AGREE", " Agree "}) CHECK(parse_answer(agree, a) == json("agree"));
  CHECK(parse_answer(agree, "n") == json("neutral"));
  CHECK(parse_answer(agree, "Neutral") == json("neutral"));
  CHECK(parse_answer(agree, "D") == json("disagree"));
  CHECK(error_of([&] { parse_answer(agree, "yes"); }) == "type a (agree), n (neutral) or d (disagree), or nothing to skip");
  CHECK(parse_answer(text, "  it hid <its> face ") == json("it hid <its> face"));
  CHECK_FALSE(parse_answer(text, "").has_value());

  CHECK(numeric_value(likert, 5) == 5.0);
  CHECK(numeric_value(agree, "agree") == 1.0);
  CHECK(numeric_value(agree, "neutral") == 0.0);
  CHECK(numeric_value(agree, "disagree") == -1.0);
  CHECK_FALSE(numeric_value(text, "x").has_value());
  CHECK_FALSE(numeric_value(likert, nullptr).has_value());
  CHECK(error_of([&] { check_answer(likert, "4"); }) ==
        "item \"clear_emotions\" (likert5): expected an integer 1 to 5, got \"4\"");
  CHECK(error_of([&] { check_answer(likert, 4.5); }) ==
        "item \"clear_emotions\" (likert5): expected an integer 1 to 5, got 4.5");
  CHECK(error_of([&] { check_answer(agree, "Agree"); }) ==
        "item \"matched_speech\" (and): expected \"agree\", \"neutral\" or \"disagree\", got \"Agree\"");
  CHECK(error_of([&] { check_answer(text, 3); }) == "item \"random_emotions\" (text): expected a string, got 3");
}

// ---------------------------------------------------------------------------------------------
// Wilcoxon signed-rank

TEST_CASE("wilcoxon: the header's example (zeros by Pratt, tied ranks)") {
  // d = x - y = 1, 2, 0, 1, 0. |d| sorted: 0 0 1 1 2 -> the zeros take ranks 1-2 (dropped), the
  // two 1s share (3+4)/2 = 3.5, the 2 gets 5. W+ = 3.5 + 5 + 3.5 = 12, W- = 0, T = 0. m = 3:
  // of the 8 sign assignments only "all negative" has W+ <= 0, p = 2 * 1/8 = 0.25.
  const auto r = wilcoxon_signed_rank({1, 1, 0, 1, -1}, {0, -1, 0, 0, -1});
  CHECK(r.n == 5);
  CHECK(r.nonzero == 3);
  CHECK(r.w_plus == 12.0);
  CHECK(r.w_minus == 0.0);
  CHECK(r.statistic == 0.0);
  CHECK(r.p_value == doctest::Approx(0.25));
  CHECK(r.method == "exact");
  CHECK(std::isnan(r.z));
}

TEST_CASE("wilcoxon: exact branch with zeros and ties, checked by enumerating every sign assignment") {
  // d = 0, 1, -1, 2, 2, -3, 4, 0 (n = 8, two zeros). |d| sorted: 0 0 1 1 2 2 3 4 -> ranks
  // zeros 1.5 (dropped), |1| (3+4)/2 = 3.5, |2| (5+6)/2 = 5.5, 3 -> 7, 4 -> 8.
  // W+ = 3.5 (+1) + 5.5 + 5.5 + 8 = 22.5; W- = 3.5 (-1) + 7 (-3) = 10.5; W+ + W- = 36 - 3 = 33.
  // T = 10.5. Doubled ranks 7 7 11 11 14 16; subsets with sum <= 21: {} {7}x2 {11}x2 {14} {16}
  // {7,7} {7,11}x4 {7,14}x2 = 14 of 64, so p = 2 * 14/64 = 0.4375 (scipy's exact permutation
  // test, wilcoxon(d, zero_method="pratt"), gives the same).
  const std::vector<double> d = {0, 1, -1, 2, 2, -3, 4, 0};
  const auto r = wilcoxon_signed_rank(d, std::vector<double>(d.size(), 0.0));
  CHECK(r.nonzero == 6);
  CHECK(r.w_plus == 22.5);
  CHECK(r.w_minus == 10.5);
  CHECK(r.statistic == 10.5);
  CHECK(count_at_most({3.5, 3.5, 5.5, 5.5, 7, 8}, 10.5) == 14);
  CHECK(r.p_value == doctest::Approx(2.0 * 14.0 / 64.0));
  CHECK(r.method == "exact");
  // x and y swapped: W+ and W- swap, same p.
  const auto s = wilcoxon_signed_rank(std::vector<double>(d.size(), 0.0), d);
  CHECK(s.w_plus == 10.5);
  CHECK(s.w_minus == 22.5);
  CHECK(s.p_value == doctest::Approx(r.p_value));
}

TEST_CASE("wilcoxon: scipy's documented example (Fisher's 15 differences, no ties)") {
  // scipy.stats.wilcoxon(d) with these d gives statistic 24.0, pvalue 0.041259765625 (exact):
  // W- = rank(48) + rank(67) = 10 + 14 = 24, W+ = 120 - 24 = 96; 676 of the 2^15 assignments
  // have W+ <= 24.
  const std::vector<double> d = {6, 8, 14, 16, 23, 24, 28, 29, 41, -48, 49, 56, 60, -67, 75};
  const auto r = wilcoxon_signed_rank(d, std::vector<double>(d.size(), 0.0));
  CHECK(r.w_minus == 24.0);
  CHECK(r.w_plus == 96.0);
  CHECK(r.statistic == 24.0);
  std::vector<double> ranks;
  for (int i = 1; i <= 15; ++i) ranks.push_back(i);
  CHECK(count_at_most(ranks, 24.0) == 676);
  CHECK(r.p_value == doctest::Approx(0.041259765625).epsilon(1e-12));
  CHECK(r.method == "exact");
}

TEST_CASE("wilcoxon: normal branch above 20 nonzero differences (Pratt mean/variance, tie correction)") {
  // n = 24: three 0, six +1, two -1, five +2, two -2, five +3, one -3 (m = 21 > 20).
  // Ranks of |d| over all 24: zeros 1-3 (2, dropped), |1| 4-11 -> 7.5, |2| 12-18 -> 15,
  // |3| 19-24 -> 21.5. W+ = 6*7.5 + 5*15 + 5*21.5 = 227.5; W- = 2*7.5 + 2*15 + 21.5 = 66.5.
  // mean = (24*25 - 3*4) / 4 = 147
  // var  = (24*25*49 - 3*4*7) / 24 - ((8^3-8) + (7^3-7) + (6^3-6)) / 48 = 29316/24 - 1050/48 = 1199.625
  // z = -|227.5 - 147| / sqrt(1199.625) = -80.5 / 34.63560... = -2.324198...
  // p = erfc(2.324198 / sqrt 2) = 0.0201149 (scipy: zero_method="pratt", correction=False,
  // method="asymptotic").
  std::vector<double> d;
  const std::pair<double, int> groups[] = {{0, 3}, {1, 6}, {-1, 2}, {2, 5}, {-2, 2}, {3, 5}, {-3, 1}};
  for (const auto& [v, k] : groups) d.insert(d.end(), static_cast<std::size_t>(k), v);
  REQUIRE(d.size() == 24);
  const auto r = wilcoxon_signed_rank(d, std::vector<double>(d.size(), 0.0));
  CHECK(r.nonzero == 21);
  CHECK(r.method == "normal");
  CHECK(r.w_plus == 227.5);
  CHECK(r.w_minus == 66.5);
  CHECK(r.statistic == 66.5);
  CHECK(r.z == doctest::Approx(-80.5 / std::sqrt(1199.625)).epsilon(1e-12));
  CHECK(r.z == doctest::Approx(-2.3241980178045174).epsilon(1e-12));
  CHECK(r.p_value == doctest::Approx(0.02011488350461348).epsilon(1e-9));
}

TEST_CASE("wilcoxon: the exact/normal boundary and the edge cases") {
  std::vector<double> d;
  for (int i = 1; i <= 20; ++i) d.push_back(i % 3 == 0 ? -i : i);
  CHECK(wilcoxon_signed_rank(d, std::vector<double>(d.size(), 0.0)).method == "exact");
  d.push_back(21);
  CHECK(wilcoxon_signed_rank(d, std::vector<double>(d.size(), 0.0)).method == "normal");

  const auto empty = wilcoxon_signed_rank({}, {});
  CHECK(empty.n == 0);
  CHECK(empty.p_value == 1.0);
  CHECK(empty.method == "exact");
  const auto same = wilcoxon_signed_rank({1, 2, 3}, {1, 2, 3});
  CHECK(same.n == 3);
  CHECK(same.nonzero == 0);
  CHECK(same.statistic == 0.0);
  CHECK(same.p_value == 1.0);
  // A single nonzero difference: W+ = rank, T = 0, p = 2 * 1/2 = 1.
  CHECK(wilcoxon_signed_rank({2}, {1}).p_value == 1.0);
  CHECK(error_of([] { wilcoxon_signed_rank({1, 2}, {1}); }) ==
        "wilcoxon_signed_rank: x has 2 values, y has 1 (pairs must line up)");
  CHECK(error_of([] { wilcoxon_signed_rank({1, std::nan("")}, {1, 2}); }) ==
        "wilcoxon_signed_rank: pair 2 is not finite");
}

// ---------------------------------------------------------------------------------------------
// The study report

namespace {

// A study of 6 participants over baseline (0) and grpo (1), orders from assign_orders:
//   P01 [0,1], P02 [1,0], P03 [0,1], P04 [1,0], P05 [0,1] (session 2 missing), P06 [1,0] (no files).
//
//           session 1                                   session 2
//   P01     baseline clear 2, matched neutral, 10/10/5   grpo clear 4, matched agree, 12/10/8, text "<b>hid</b> & ran"
//   P02     grpo clear 3, matched agree, 10/8/6          baseline clear 3, matched disagree, 10/10/4, text ""
//   P03     baseline clear 1, matched disagree, 10/9/3   grpo clear 5, matched skipped (absent), 10/10/9
//   P04     grpo clear 4, matched neutral, 10/10/7       baseline clear 2, matched neutral (null text), 10/10/6, text "too scared"
//   P05     baseline clear 3, matched agree, 8/6/3       (missing)
//   (turns/answered/approved)
//
// Expected:
//   approval  baseline (21 of 45) = 0.4667 over 5 sessions, 48 turns; grpo (30 of 38) = 0.7895, 4 sessions, 42 turns
//   clear     baseline 2 3 1 2 3: n 5, mean 2.2, sd sqrt(2.8/4) = 0.83666, median 2, counts 1/2/2/0/0
//             grpo 4 3 5 4: n 4, mean 4, sd sqrt(2/3) = 0.81650, median 4, counts 0/0/1/2/1
//   matched   baseline 0 -1 -1 0 1: n 5, mean -0.2, A/N/D 1/2/2, median 0
//             grpo 1 1 0: n 3, mean 2/3, A/N/D 2/1/0, median 1
//   order     clear at session 1: 2 3 1 4 3 (mean 2.6, n 5); session 2: 4 3 5 2 (mean 3.5, n 4);
//             baseline at 1: 2 1 3 (2.0), at 2: 3 2 (2.5); grpo at 1: 3 4 (3.5), at 2: 4 5 (4.5)
//   test clear   pairs P01-P04: x (baseline) 2 3 1 2, y (grpo) 4 3 5 4, d = -2 0 -4 -2;
//                ranks zero 1 (dropped), |2| 2.5, |4| 4: W+ 0, W- 9, T 0, m 3, p = 2 * 1/8 = 0.25
//   test matched pairs P01, P02, P04 (P03 skipped grpo): x 0 -1 0, y 1 1 0, d = -1 -2 0;
//                ranks zero 1, 2, 3: W+ 0, W- 5, m 2, p = 2 * 1/4 = 0.5
const char* kQuestionnaire = R"({"version": 1, "name": "mini", "items": [
    {"id": "clear_emotions", "text": "How clear were the robot's emotions?", "scale": "likert5",
     "anchors": ["Confusing emotions", "Clear emotions"]},
    {"id": "matched_speech", "text": "The robot's emotions matched what it was saying.", "scale": "and"},
    {"id": "random_emotions", "text": "Which emotions felt random or out of place?", "scale": "text"}]})";

struct SessionSpec {
  std::string participant;
  int session, condition;
  int turns, answered, approved;
  json answers;
};

json session_json(const SessionSpec& s) {
  return {{"participant", s.participant}, {"session", s.session}, {"condition", s.condition},
          {"label", blind_label(s.session - 1)}, {"started", "2026-12-01T10:00:00Z"},
          {"finished", "2026-12-01T10:20:00Z"}, {"turns", s.turns}, {"answered", s.answered},
          {"approved", s.approved}, {"answers", s.answers}, {"extra_field_of_a_later_version", true}};
}

std::vector<SessionSpec> hand_made_sessions() {
  return {
      {"P01", 1, 0, 10, 10, 5, {{"clear_emotions", 2}, {"matched_speech", "neutral"}}},
      {"P01", 2, 1, 12, 10, 8, {{"clear_emotions", 4}, {"matched_speech", "agree"}, {"random_emotions", "<b>hid</b> & ran"}}},
      {"P02", 1, 1, 10, 8, 6, {{"clear_emotions", 3}, {"matched_speech", "agree"}}},
      {"P02", 2, 0, 10, 10, 4, {{"clear_emotions", 3}, {"matched_speech", "disagree"}, {"random_emotions", ""}}},
      {"P03", 1, 0, 10, 9, 3, {{"clear_emotions", 1}, {"matched_speech", "disagree"}}},
      {"P03", 2, 1, 10, 10, 9, {{"clear_emotions", 5}}},
      {"P04", 1, 1, 10, 10, 7, {{"clear_emotions", 4}, {"matched_speech", "neutral"}, {"random_emotions", nullptr}}},
      {"P04", 2, 0, 10, 10, 6, {{"clear_emotions", 2}, {"matched_speech", "neutral"}, {"random_emotions", "too scared"}}},
      {"P05", 1, 0, 8, 6, 3, {{"clear_emotions", 3}, {"matched_speech", "agree"}}},
  };
}

void write_study(const std::filesystem::path& dir) {
  const auto plan = assign_orders({"P01", "P02", "P03", "P04", "P05", "P06"}, 2);
  json participants = json::array();
  for (const auto& a : plan.assignments)
    participants.push_back({{"id", a.participant}, {"order", a.order}, {"sequence", a.sequence}});
  const json study = {{"version", 1},
                      {"name", "pilot <study>"},
                      {"conditions",
                       json::array({json{{"name", "baseline"}, {"policy", "models/default/sft"}, {"adapters", nullptr}},
                                    json{{"name", "grpo"}, {"policy", "models/default/sft"},
                                         {"adapters", "tutor-state/adapters"}}})},
                      {"questionnaire", json::parse(kQuestionnaire)},
                      {"participants", participants},
                      {"imbalance", plan.imbalance}};
  write_file(dir / "study.json", study.dump(2));
  for (const auto& s : hand_made_sessions()) {
    std::filesystem::create_directories(dir / s.participant);
    write_file(dir / s.participant / ("session-" + std::to_string(s.session) + ".json"), session_json(s).dump(2));
    write_file(dir / s.participant / ("session-" + std::to_string(s.session) + ".log.jsonl"), "");
  }
}

const ItemSummary& item_of(const StudyReport& r, const std::string& id) {
  for (const auto& it : r.items)
    if (it.item.id == id) return it;
  throw std::runtime_error("no item " + id);
}

}  // namespace

TEST_CASE("study report: a hand-made study directory gives the hand-computed figures") {
  TempDir tmp;
  write_study(tmp.path());
  const auto r = compute_study_report(tmp.path().string());
  CHECK(r.name == "pilot <study>");
  REQUIRE(r.conditions.size() == 2);
  REQUIRE(r.participants.size() == 6);
  CHECK(r.expected_sessions == 12);
  CHECK(r.present_sessions == 9);
  CHECK(r.complete_participants == 4);
  CHECK(r.imbalance.empty());
  CHECK(r.conditions[0].adapters == std::nullopt);
  CHECK(r.conditions[1].adapters == std::optional<std::string>("tutor-state/adapters"));

  // Missing sessions are reported, labels by position.
  CHECK_FALSE(r.participants[4].sessions[1].present);
  CHECK(r.participants[4].sessions[1].condition == 1);
  CHECK(r.participants[4].sessions[1].label == "robot B");
  CHECK_FALSE(r.participants[5].sessions[0].present);
  CHECK_FALSE(r.participants[5].complete());
  CHECK(r.participants[1].sessions[0].label == "robot A");
  CHECK(r.participants[1].sessions[0].condition == 1);

  // Approval per condition.
  CHECK(r.conditions[0].sessions == 5);
  CHECK(r.conditions[0].turns == 48);
  CHECK(r.conditions[0].answered == 45);
  CHECK(r.conditions[0].approved == 21);
  CHECK(*r.conditions[0].approval == doctest::Approx(21.0 / 45.0));
  CHECK(r.conditions[1].sessions == 4);
  CHECK(r.conditions[1].turns == 42);
  CHECK(*r.conditions[1].approval == doctest::Approx(30.0 / 38.0));

  // Per item and condition.
  const auto& clear = item_of(r, "clear_emotions");
  CHECK(clear.conditions[0].n == 5);
  CHECK(*clear.conditions[0].mean == doctest::Approx(2.2));
  CHECK(*clear.conditions[0].sd == doctest::Approx(std::sqrt(0.7)));
  CHECK(*clear.conditions[0].median == 2.0);
  CHECK(clear.conditions[0].distribution ==
        std::vector<std::pair<std::string, std::size_t>>{{"1", 1}, {"2", 2}, {"3", 2}, {"4", 0}, {"5", 0}});
  CHECK(clear.conditions[1].n == 4);
  CHECK(*clear.conditions[1].mean == doctest::Approx(4.0));
  CHECK(*clear.conditions[1].sd == doctest::Approx(std::sqrt(2.0 / 3.0)));
  CHECK(*clear.conditions[1].median == 4.0);
  const auto& matched = item_of(r, "matched_speech");
  CHECK(matched.conditions[0].n == 5);
  CHECK(*matched.conditions[0].mean == doctest::Approx(-0.2));
  CHECK(*matched.conditions[0].median == 0.0);
  CHECK(matched.conditions[0].distribution ==
        std::vector<std::pair<std::string, std::size_t>>{{"agree", 1}, {"neutral", 2}, {"disagree", 2}});
  CHECK(matched.conditions[1].n == 3);
  CHECK(*matched.conditions[1].mean == doctest::Approx(2.0 / 3.0));
  CHECK(*matched.conditions[1].median == 1.0);
  const auto& open = item_of(r, "random_emotions");
  CHECK(open.conditions[0].n == 1);  // "" and null do not count
  CHECK(open.conditions[1].n == 1);
  CHECK_FALSE(open.conditions[0].mean.has_value());

  // Order effects.
  REQUIRE(r.order_effects.size() == 2);
  const auto& oe = r.order_effects[0];
  CHECK(oe.item == "clear_emotions");
  CHECK(oe.positions[0].n == 5);
  CHECK(*oe.positions[0].mean == doctest::Approx(2.6));
  CHECK(oe.positions[1].n == 4);
  CHECK(*oe.positions[1].mean == doctest::Approx(3.5));
  CHECK(*oe.by_condition[0][0].mean == doctest::Approx(2.0));
  CHECK(*oe.by_condition[0][1].mean == doctest::Approx(2.5));
  CHECK(*oe.by_condition[1][0].mean == doctest::Approx(3.5));
  CHECK(*oe.by_condition[1][1].mean == doctest::Approx(4.5));

  // Paired tests (x = baseline).
  REQUIRE(r.tests.size() == 2);
  const auto& tc = r.tests[0];
  CHECK(tc.item == "clear_emotions");
  CHECK(tc.a == 0);
  CHECK(tc.b == 1);
  CHECK(tc.pairs == 4);
  CHECK(*tc.mean_a == doctest::Approx(2.0));
  CHECK(*tc.mean_b == doctest::Approx(4.0));
  CHECK(tc.result.nonzero == 3);
  CHECK(tc.result.w_plus == 0.0);
  CHECK(tc.result.w_minus == 9.0);
  CHECK(tc.result.statistic == 0.0);
  CHECK(tc.result.p_value == doctest::Approx(0.25));
  CHECK(tc.result.method == "exact");
  const auto& tm = r.tests[1];
  CHECK(tm.item == "matched_speech");
  CHECK(tm.pairs == 3);
  CHECK(*tm.mean_a == doctest::Approx(-1.0 / 3.0));
  CHECK(*tm.mean_b == doctest::Approx(2.0 / 3.0));
  CHECK(tm.result.nonzero == 2);
  CHECK(tm.result.w_minus == 5.0);
  CHECK(tm.result.p_value == doctest::Approx(0.5));

  // Text answers by condition (baseline first).
  REQUIRE(r.text_answers.size() == 2);
  CHECK(r.text_answers[0].condition == 0);
  CHECK(r.text_answers[0].participant == "P04");
  CHECK(r.text_answers[0].session == 2);
  CHECK(r.text_answers[0].text == "too scared");
  CHECK(r.text_answers[1].participant == "P01");
  CHECK(r.text_answers[1].text == "<b>hid</b> & ran");
}

TEST_CASE("study report: JSON layout, Markdown and HTML (escaped)") {
  TempDir tmp;
  write_study(tmp.path());
  const auto r = compute_study_report(tmp.path().string());

  const json j = json::parse(to_json(r));
  CHECK(j["version"] == 1);
  CHECK(j["name"] == "pilot <study>");
  CHECK(j["conditions"][1]["approval"].get<double>() == doctest::Approx(30.0 / 38.0));
  CHECK(j["conditions"][0]["adapters"].is_null());
  CHECK(j["design"]["complete"] == 4);
  CHECK(j["design"]["missing"].size() == 3);
  CHECK(j["design"]["missing"][0] == json({{"participant", "P05"}, {"session", 2}, {"condition", 1}}));
  CHECK(j["participants"][4]["sessions"][1]["present"] == false);
  CHECK(j["items"][0]["conditions"][0]["distribution"]["2"] == 2);
  CHECK(j["items"][1]["conditions"][1]["distribution"]["agree"] == 2);
  CHECK_FALSE(j["items"][2]["conditions"][0].contains("mean"));
  CHECK(j["order_effects"][0]["by_condition"][1]["positions"][1]["mean"].get<double>() == doctest::Approx(4.5));
  CHECK(j["tests"][0]["p_value"].get<double>() == doctest::Approx(0.25));
  CHECK(j["tests"][0]["z"].is_null());
  CHECK(j["tests"][0]["method"] == "exact");
  CHECK(j["text_answers"][1]["text"] == "<b>hid</b> & ran");

  const auto md = to_markdown(r);
  CHECK(contains(md, "# Study report: pilot <study>"));
  CHECK(contains(md, "| 0 | baseline | 5 | 48 | 45 | 21 | 46.7% |"));
  CHECK(contains(md, "| 1 | grpo | 4 | 42 | 38 | 30 | 78.9% |"));
  CHECK(contains(md, "| Confusing emotions / Clear emotions | baseline | 5 | 2.20 | 0.84 | 2.0 | 1 / 2 / 2 / 0 / 0 |"));
  CHECK(contains(md, "| clear_emotions | baseline vs grpo | 4 | 2.00 | 4.00 | 3 | 0.0 | 9.0 | 0.0 | - | 0.250 | exact |"));
  CHECK(contains(md, "| clear_emotions | 2.60 (5) | 3.50 (4) | 2.00 / 2.50 | 3.50 / 4.50 |"));
  CHECK(contains(md, "**missing**"));

  const auto html = to_html(r);
  CHECK(contains(html, "<!doctype html>"));
  CHECK(contains(html, "&lt;b&gt;hid&lt;/b&gt; &amp; ran"));
  CHECK_FALSE(contains(html, "<b>hid</b>"));
  CHECK(contains(html, "pilot &lt;study&gt;"));
  CHECK_FALSE(contains(html, "pilot <study>"));
  CHECK(contains(html, "<svg class=\"chart\""));
  CHECK(contains(html, "missing</span>"));
  CHECK(contains(html, "46.7%"));
  CHECK_FALSE(contains(html, "<script"));
}

TEST_CASE("study report: strict study.json and session files; missing sessions are not errors") {
  TempDir tmp;
  write_study(tmp.path());
  const auto dir = tmp.path();
  const auto session_path = dir / "P01" / "session-1.json";
  const auto base = session_json(hand_made_sessions()[0]);

  const auto with_session = [&](const json& s) {
    write_file(session_path, s.dump());
    return error_of([&] { compute_study_report(dir.string()); });
  };
  json s = base;
  s["condition"] = 1;
  CHECK(with_session(s) == session_path.string() +
                               ": \"condition\" is 1, but study.json's order for P01 puts condition 0 at session 1");
  s = base;
  s["answers"]["clear_emotions"] = 7;
  CHECK(with_session(s) == session_path.string() +
                               ": answers: item \"clear_emotions\" (likert5): expected an integer 1 to 5, got 7");
  s = base;
  s["answers"]["nope"] = 1;
  CHECK(with_session(s) == session_path.string() + ": answers: no item \"nope\" in the study's questionnaire");
  s = base;
  s["approved"] = 11;
  CHECK(with_session(s) == session_path.string() + ": \"approved\" (11) is more than \"answered\" (10)");
  s = base;
  s.erase("turns");
  CHECK(with_session(s) == session_path.string() + ": missing \"turns\"");
  s = base;
  s["participant"] = "P02";
  CHECK(with_session(s) == session_path.string() + ": \"participant\" is \"P02\", expected \"P01\"");
  write_file(session_path, "{\"participant\": ");
  CHECK(error_of([&] { compute_study_report(dir.string()); }) == session_path.string() + ": not valid JSON");

  // A session without answers (stopped before the questionnaire) still counts its approval.
  s = base;
  s.erase("answers");
  s["finished"] = nullptr;
  write_file(session_path, s.dump());
  const auto r = compute_study_report(dir.string());
  CHECK(r.participants[0].sessions[0].present);
  CHECK(r.conditions[0].answered == 45);
  CHECK(item_of(r, "clear_emotions").conditions[0].n == 4);

  // Removing files: reported as missing.
  std::filesystem::remove(session_path);
  const auto m = compute_study_report(dir.string());
  CHECK(m.present_sessions == 8);
  CHECK_FALSE(m.participants[0].sessions[0].present);
  CHECK(m.conditions[0].answered == 35);

  // study.json.
  const auto study_path = dir / "study.json";
  const json study = json::parse(grpo::test::read_file(study_path));
  const auto with_study = [&](const std::function<void(json&)>& edit) {
    json j = study;
    edit(j);
    write_file(study_path, j.dump());
    return error_of([&] { compute_study_report(dir.string()); });
  };
  const std::string sp = study_path.string();
  CHECK(with_study([](json& j) { j["participants"][1]["order"] = json::array({1, 1}); }) ==
        sp + ": participant 2: \"order\" lists condition 1 twice");
  CHECK(with_study([](json& j) { j["participants"][1]["order"] = json::array({1}); }) ==
        sp + ": participant 2: \"order\" must list all 2 conditions, got 1");
  CHECK(with_study([](json& j) { j["participants"][1]["id"] = "P01"; }) ==
        sp + ": participant 2: duplicate participant id \"P01\"");
  CHECK(with_study([](json& j) { j["participants"][1]["id"] = "../x"; }) ==
        sp + ": participant 2: id \"../x\" must be letters, digits, '_', '-' or '.' (not starting with '.')");
  CHECK(with_study([](json& j) { j["conditions"].erase(1); }) == sp + ": a study needs at least 2 conditions, got 1");
  CHECK(with_study([](json& j) { j["conditions"][1]["name"] = "baseline"; }) ==
        sp + ": condition 2: duplicate condition name \"baseline\"");
  CHECK(with_study([](json& j) { j["questionnaire"]["items"][0].erase("anchors"); }) ==
        sp + ": questionnaire: item 1 (\"clear_emotions\"): likert5 needs \"anchors\": [low, high]");
  CHECK(with_study([](json& j) { j["version"] = 2; }) == sp + ": unsupported version 2 (this build reads version 1)");
  std::filesystem::remove(study_path);
  CHECK(error_of([&] { compute_study_report(dir.string()); }) == sp + ": no such file");
  CHECK(error_of([&] { compute_study_report((dir / "nowhere").string()); }) == (dir / "nowhere").string() + ": not a directory");
}

TEST_CASE("study report: a study with no sessions yet renders") {
  TempDir tmp;
  const json study = {{"version", 1},
                      {"name", "empty"},
                      {"conditions", json::array({json{{"name", "a"}}, json{{"name", "b"}}})},
                      {"questionnaire", json::parse(kQuestionnaire)},
                      {"participants", json::array({json{{"id", "P1"}, {"order", {0, 1}}, {"sequence", 0}}})}};
  write_file(tmp / "study.json", study.dump());
  const auto r = compute_study_report(tmp.path().string());
  CHECK(r.present_sessions == 0);
  CHECK_FALSE(r.conditions[0].approval.has_value());
  REQUIRE(r.tests.size() == 2);
  CHECK(r.tests[0].pairs == 0);
  CHECK(json::parse(to_json(r))["tests"][0]["p_value"].is_null());
  CHECK(contains(to_markdown(r), "| clear_emotions | a vs b | 0 | - | - | - | - | - | - | - | - | - |"));
  CHECK(contains(to_html(r), "No text answers."));
}
