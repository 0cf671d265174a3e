// The naive Bayes baseline: tokenisation, a hand-computed example, and the difficulty of the
// default synthetic set (below 95% on its test split, clearly above chance).

#include <grpo/data/metrics.hpp>
#include <grpo/data/naive_bayes.hpp>
#include <grpo/data/synth.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <stdexcept>

using namespace grpo::data;

TEST_SUITE("data") {

TEST_CASE("data naive bayes: tokens are lowercased words without punctuation") {
  CHECK(bag_of_words_tokens("HUMAN: Let's go! ROBOT: Eek... 'Yes' 2x") ==
        std::vector<std::string>{"human", "let's", "go", "robot", "eek", "yes", "2x"});
  CHECK(bag_of_words_tokens("  ?!  ").empty());
}

TEST_CASE("data naive bayes: probabilities match a hand computation (alpha 1)") {
  // class 0: "a a b"; class 1: "b c". Vocabulary {a, b, c}.
  // P(a|0) = (2+1)/(3+3) = 1/2, P(c|0) = 1/6; P(a|1) = 1/5, P(c|1) = 2/5; priors 1/2.
  // "a c": 0 -> 1/2 * 1/2 * 1/6 = 1/24, 1 -> 1/2 * 1/5 * 2/5 = 1/25; P(0) = 25/49.
  NaiveBayes nb;
  nb.fit(std::vector<std::string>{"a a b", "b c"}, std::vector<int>{0, 1});
  CHECK(nb.num_classes() == 2);
  CHECK(nb.vocabulary_size() == 3);
  const auto p = nb.predict_proba("A, c!");
  REQUIRE(p.size() == 2);
  CHECK(p[0] == doctest::Approx(25.0 / 49.0).epsilon(1e-12));
  CHECK(p[1] == doctest::Approx(24.0 / 49.0).epsilon(1e-12));
  CHECK(nb.predict("a c") == 0);
  CHECK(nb.predict_proba("a c zzz unseen") == nb.predict_proba("a c"));  // unseen words ignored
  // "c c": 0 -> 1/2 * 1/36, 1 -> 1/2 * 4/25: class 1.
  CHECK(nb.predict("c c") == 1);
  const auto lp = nb.predict_log_proba("b");
  CHECK(std::exp(lp[0]) + std::exp(lp[1]) == doctest::Approx(1.0));

  // A class with no examples is never predicted.
  NaiveBayes three;
  three.fit(std::vector<std::string>{"a", "b"}, std::vector<int>{0, 1}, 3);
  CHECK(three.predict_proba("a")[2] == 0.0);

  CHECK_THROWS_AS(NaiveBayes().predict("a"), std::logic_error);
  CHECK_THROWS_AS(NaiveBayes(NaiveBayesOptions{0.0}), std::invalid_argument);
  CHECK_THROWS_AS(nb.fit(std::vector<std::string>{"a"}, std::vector<int>{2}, 2), std::invalid_argument);
  CHECK_THROWS_AS(nb.fit(std::vector<std::string>{}, std::vector<int>{}), std::invalid_argument);
}

TEST_CASE("data naive bayes: the default synthetic set is hard for a bag of words, not impossible") {
  const auto set = generate_synthetic();  // 10,000 records, seed 1, no label noise
  const auto splits = split_dataset(set.records, 1);
  std::vector<DialogueRecord> train = splits.sft;
  train.insert(train.end(), splits.grpo.begin(), splits.grpo.end());
  NaiveBayes nb;
  nb.fit(train, 6);
  std::vector<int> truth;
  for (const auto& r : splits.test) truth.push_back(r.emotion);
  const auto report = compute_report(truth, nb.predict(splits.test), LabelSet::paper_default());
  INFO(report.to_table());
  CHECK(report.accuracy < 0.95);
  CHECK(report.accuracy > 0.70);  // chance is 1/6
  CHECK(report.macro_f1 > 0.70);

  // The confusions the paper saw are the largest ones: Interest/Desire with Joy/Hope and
  // Disgust/Surprise/Fear with Anger/Frustration.
  const auto& c = report.confusion;
  const std::size_t interest_joy = c[3][4] + c[4][3], fear_anger = c[0][2] + c[2][0];
  for (std::size_t a = 0; a < 6; ++a)
    for (std::size_t b = a + 1; b < 6; ++b) {
      if ((a == 3 && b == 4) || (a == 0 && b == 2)) continue;
      CHECK(c[a][b] + c[b][a] < std::min(interest_joy, fear_anger));
    }
}

}  // TEST_SUITE
