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

TEST_CASE("paraphrase operators: word order, question forms and politeness by hand") {
  // Two clauses around the first comma swap; else a final time phrase moves to the front.
  CHECK(apply_paraphrases("It's not fair, my sister gets more!", {"order"}, 1) == "My sister gets more, it's not fair!");
  CHECK(apply_paraphrases("I saw a frog today", {"order"}, 1) == "Today I saw a frog");
  CHECK(apply_paraphrases("We had pizza last night.", {"order"}, 1) == "Last night we had pizza.");
  CHECK(apply_paraphrases("My tower fell down again", {"order"}, 1) == "My tower fell down again");  // "again" stays
  CHECK(apply_paraphrases("I like it", {"order"}, 1) == "I like it");
  // A statement asks for agreement; a question is asked round the houses.
  std::set<std::string> tags, asks;
  for (std::uint64_t seed = 0; seed < 30; ++seed) {
    const auto t = apply_paraphrases("We won the game!", {"question"}, seed);
    CHECK(t.compare(0, 16, "We won the game,") == 0);
    CHECK(t.back() == '?');
    tags.insert(t);
    const auto q = apply_paraphrases("How far is the moon??", {"question"}, seed);
    CHECK(q.size() > std::string("how far is the moon?").size());
    CHECK(q.substr(q.size() - 20) == "how far is the moon?");
    asks.insert(q);
  }
  CHECK(tags.size() == 4);
  CHECK(asks.size() == 3);
  // A request gets "please"; anything else a polite opener, its first word losing its capital.
  CHECK(apply_paraphrases("Can we go to the zoo?", {"polite"}, 1) == "Can we please go to the zoo?");
  std::set<std::string> requests;
  for (std::uint64_t seed = 0; seed < 20; ++seed) requests.insert(apply_paraphrases("Can you help me?", {"polite"}, seed));
  CHECK(requests == std::set<std::string>{"Can you please help me?", "Could you please help me?"});
  const auto opener = apply_paraphrases("Mom is sick", {"polite"}, 2);
  CHECK(opener.substr(opener.size() - 11) == "mom is sick");
  CHECK(opener.size() > 11);
  CHECK(apply_paraphrases("I am late", {"polite"}, 2).find("I am late") != std::string::npos);  // "I" keeps it
}

TEST_CASE("paraphrase operators: a filler in front, one typo in a long word, seeded") {
  const auto f = apply_paraphrases("Mommy made soup.", {"filler"}, 5);
  CHECK(f.size() > std::string("Mommy made soup.").size());
  CHECK(f.find("mommy made soup.") != std::string::npos);  // the old first word loses its capital
  CHECK(apply_paraphrases("I like it", {"filler"}, 5).find("I like it") != std::string::npos);  // "I" keeps it
  CHECK(apply_paraphrases("NO way", {"filler"}, 5).find("NO way") != std::string::npos);        // so does a shout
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
