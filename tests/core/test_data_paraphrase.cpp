// Surface paraphrases (grpo/data/paraphrase.hpp) and SynthOptions::paraphrase_rate.

#include <grpo/data/paraphrase.hpp>
#include <grpo/data/synth.hpp>

#include <doctest/doctest.h>

#include <set>
#include <string>

using grpo::data::apply_paraphrases;

TEST_CASE("paraphrase operators: contractions, punctuation and lower case by hand") {
  CHECK(apply_paraphrases("I am sure we are going to win. Do not cry.", {"contract"}, 1) ==
        "I'm sure we're gonna win. Don't cry.");
  CHECK(apply_paraphrases("Distant trains cannot wait", {"contract"}, 1) == "Distant trains can't wait");  // whole words only
  CHECK(apply_paraphrases("Ham is notable", {"contract"}, 1) == "Ham is notable");
  const auto loud = apply_paraphrases("Look at me!", {"punctuation"}, 3);
  CHECK((loud == "Look at me!!" || loud == "Look at me!!!"));
  CHECK(apply_paraphrases("We saw a cow.", {"punctuation"}, 3) == "We saw a cow");
  CHECK(apply_paraphrases("Can We GO?", {"lower"}, 3) == "can we go?");
}

TEST_CASE("paraphrase operators: a filler in front, one typo in a long word, seeded") {
  const auto f = apply_paraphrases("Mommy made soup.", {"filler"}, 5);
  CHECK(f.size() > std::string("Mommy made soup.").size());
  CHECK(f.find("mommy made soup.") != std::string::npos);  // the old first word loses its capital
  CHECK(apply_paraphrases("I like it", {"filler"}, 5).find("I like it") != std::string::npos);  // "I" keeps it
  std::set<std::string> typos;
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    const auto t = apply_paraphrases("my big puppy", {"typo"}, seed);
    CHECK(t.compare(0, 7, "my big ") == 0);  // only the five-letter word changes
    CHECK(t != "my big puppy");
    typos.insert(t);
  }
  CHECK(typos.size() >= 4);  // swaps, drops, doubles at several places
  CHECK(apply_paraphrases("my big cat", {"typo"}, 1) == "my big cat");  // no word of four letters
  CHECK(apply_paraphrases("Hi there", {"typo", "lower"}, 9) == apply_paraphrases("Hi there", {"lower", "typo"}, 9));
  CHECK(grpo::data::paraphrase_utterance("I am going to draw a circle!", 11) ==
        grpo::data::paraphrase_utterance("I am going to draw a circle!", 11));
  CHECK_THROWS_WITH_AS(apply_paraphrases("hi", {"shout"}, 1), doctest::Contains("unknown paraphrase operator 'shout'"),
                       std::invalid_argument);
}

TEST_CASE("synthetic set: paraphrase_rate rewrites about that share of human utterances and nothing else") {
  grpo::data::SynthOptions plain;
  plain.count = 600;
  plain.seed = 3;
  auto para = plain;
  para.paraphrase_rate = 0.5;
  const auto a = grpo::data::generate_synthetic(plain), b = grpo::data::generate_synthetic(para);
  REQUIRE(a.records.size() == b.records.size());
  std::size_t changed = 0;
  for (std::size_t i = 0; i < a.records.size(); ++i) {
    CHECK(a.records[i].id == b.records[i].id);
    CHECK(a.records[i].robot == b.records[i].robot);
    CHECK(a.records[i].emotion == b.records[i].emotion);
    changed += a.records[i].human != b.records[i].human;
  }
  CHECK(changed > 240);  // 300 drawn; a few operators change nothing (no contraction to make, ...)
  CHECK(changed < 330);
  para.paraphrase_rate = 1.5;
  CHECK_THROWS_AS(grpo::data::generate_synthetic(para), std::invalid_argument);
}
