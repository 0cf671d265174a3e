// Classification metrics against hand-computed numbers.

#include <grpo/data/metrics.hpp>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <stdexcept>

using namespace grpo::data;

namespace {

LabelSet abc() { return LabelSet({{"a", "Alpha", {}}, {"b", "Beta", {}}, {"c", "Gamma", {}}}); }

}  // namespace

TEST_SUITE("data") {

TEST_CASE("data metrics: accuracy, per-class scores, macro-F1 and confusion by hand") {
  // truth 0 0 1 1 2 2, predicted 0 1 1 1 2 0.
  // a: tp 1, predicted 2, support 2 -> P 1/2, R 1/2, F1 1/2
  // b: tp 2, predicted 3, support 2 -> P 2/3, R 1,   F1 4/5
  // c: tp 1, predicted 1, support 2 -> P 1,   R 1/2, F1 2/3
  const auto r = compute_report({0, 0, 1, 1, 2, 2}, {0, 1, 1, 1, 2, 0}, abc());
  CHECK(r.total == 6);
  CHECK(r.correct == 4);
  CHECK(r.accuracy == doctest::Approx(4.0 / 6.0));
  REQUIRE(r.per_class.size() == 3);
  CHECK(r.per_class[0].precision == doctest::Approx(0.5));
  CHECK(r.per_class[0].recall == doctest::Approx(0.5));
  CHECK(r.per_class[0].f1 == doctest::Approx(0.5));
  CHECK(r.per_class[1].precision == doctest::Approx(2.0 / 3.0));
  CHECK(r.per_class[1].recall == doctest::Approx(1.0));
  CHECK(r.per_class[1].f1 == doctest::Approx(0.8));
  CHECK(r.per_class[2].precision == doctest::Approx(1.0));
  CHECK(r.per_class[2].recall == doctest::Approx(0.5));
  CHECK(r.per_class[2].f1 == doctest::Approx(2.0 / 3.0));
  CHECK(r.per_class[1].support == 2);
  CHECK(r.per_class[1].predicted == 3);
  CHECK(r.per_class[2].display == "Gamma");
  CHECK(r.macro_f1 == doctest::Approx((0.5 + 0.8 + 2.0 / 3.0) / 3.0));
  CHECK(r.macro_precision == doctest::Approx((0.5 + 2.0 / 3.0 + 1.0) / 3.0));
  CHECK(r.macro_recall == doctest::Approx((0.5 + 1.0 + 0.5) / 3.0));
  CHECK(r.weighted_f1 == doctest::Approx(r.macro_f1));  // equal supports
  const std::vector<std::vector<std::size_t>> confusion{{1, 1, 0}, {0, 2, 0}, {1, 0, 1}};
  CHECK(r.confusion == confusion);

  const auto j = nlohmann::json::parse(r.to_json());
  CHECK(j["accuracy"].get<double>() == doctest::Approx(4.0 / 6.0));
  CHECK(j["macro_f1"].get<double>() == doctest::Approx(r.macro_f1));
  CHECK(j["confusion"] == nlohmann::json(confusion));
  CHECK(j["per_class"][1]["name"] == "b");
  CHECK(j["per_class"][1]["support"] == 2);
  CHECK(j["labels"] == nlohmann::json({"a", "b", "c"}));

  const auto table = r.to_table();
  INFO(table);
  CHECK(table.find("Alpha") != std::string::npos);
  CHECK(table.find("0.667") != std::string::npos);
  CHECK(table.find("macro avg") != std::string::npos);
  CHECK(table.find("confusion matrix") != std::string::npos);
}

TEST_CASE("data metrics: a class never predicted has precision 0; absent classes leave the macro average") {
  // truth 0 1, predicted 0 0: a P 1/2 R 1 F1 2/3; b never predicted -> P 0, R 0, F1 0; c absent.
  const auto r = compute_report({0, 1}, {0, 0}, abc());
  CHECK(r.per_class[1].precision == 0.0);
  CHECK(r.per_class[1].recall == 0.0);
  CHECK(r.per_class[1].f1 == 0.0);
  CHECK(r.per_class[2].support == 0);
  CHECK(r.macro_f1 == doctest::Approx((2.0 / 3.0 + 0.0) / 2.0));
  CHECK(r.accuracy == doctest::Approx(0.5));
  CHECK(r.weighted_f1 == doctest::Approx((2.0 / 3.0) * 0.5));
}

TEST_CASE("data metrics: bad input is an error carrying the values") {
  try {
    compute_report({0, 1, 2}, {0, 1}, abc());
    FAIL("no exception");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()).find("3 true labels but 2 predictions") != std::string::npos);
  }
  try {
    compute_report({0, 3}, {0, 1}, abc());
    FAIL("no exception");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()).find("true class 3 at position 1 is outside the 3 labels") != std::string::npos);
  }
  CHECK_THROWS_AS(compute_report({}, {}, abc()), std::invalid_argument);
  CHECK_THROWS_AS(compute_report({0}, {-1}, abc()), std::invalid_argument);
}

}  // TEST_SUITE
