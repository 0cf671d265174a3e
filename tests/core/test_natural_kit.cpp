// The natural-language evaluation kit (datasets/natural): its size and balance, its split, its
// tutors, and that none of it comes from the synthetic generator.

#include "test_util.hpp"

#include <grpo/data/dialogue.hpp>
#include <grpo/data/labels.hpp>
#include <grpo/data/naive_bayes.hpp>
#include <grpo/data/synth.hpp>
#include <grpo/online/tutor.hpp>
#include <grpo/train/default_model_data.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <map>
#include <set>

namespace {

const auto kLabels = grpo::data::LabelSet::paper_default();

std::filesystem::path natural(const std::string& name) { return grpo::test::source_dir() / "datasets" / "natural" / name; }

std::vector<grpo::data::DialogueRecord> read(const std::string& split) {
  return grpo::data::read_dialogues(natural(split + ".jsonl").string(), kLabels);
}

// The words, lower case, one space apart (naive Bayes's tokens): "Why do cats purr??" and "why do
// cats purr!" are the same sentence.
std::string words_only(const std::string& text) {
  std::string out;
  for (const auto& w : grpo::data::bag_of_words_tokens(text)) out += (out.empty() ? "" : " ") + w;
  return out;
}

const std::vector<std::string> kTutors = {"gentle", "worried", "curious"};

}  // namespace

TEST_CASE("natural kit: at least 300 turns, at least 40 per class, ids and utterances unique") {
  const auto dev = read("dev"), test = read("test");
  std::vector<grpo::data::DialogueRecord> all(dev);
  all.insert(all.end(), test.begin(), test.end());
  CHECK(all.size() >= 300);
  std::map<int, int> per_class, test_per_class;
  std::set<std::string> ids, humans;
  for (const auto& r : all) {
    ++per_class[r.emotion];
    CHECK_MESSAGE(ids.insert(r.id).second, r.id);
    CHECK_MESSAGE(humans.insert(words_only(r.human)).second, r.human);
    CHECK_FALSE(r.topic.empty());
  }
  for (const auto& r : test) ++test_per_class[r.emotion];
  REQUIRE(per_class.size() == kLabels.size());
  for (const auto& [k, n] : per_class) CHECK_MESSAGE(n >= 40, kLabels.display(static_cast<std::size_t>(k)));
  // The test split alone keeps 40 per class: what the benchmarks report on is never the dev split.
  for (const auto& [k, n] : test_per_class) CHECK_MESSAGE(n >= 40, kLabels.display(static_cast<std::size_t>(k)));
  CHECK(dev.size() * 5 == all.size());  // every fifth turn of each class
}

TEST_CASE("natural kit: no turn is the synthetic generator's") {
  // The default set (10,000 interactions, seed 1), the built-in default model's, and 20,000 from
  // the situation grammar alone; compared by their words (case and punctuation aside).
  std::set<std::string> humans, robots;
  grpo::data::SynthOptions situations;
  situations.count = 20000;
  situations.situation_rate = 1.0;
  for (const auto& options : {grpo::data::SynthOptions{}, grpo::train::default_model_synth_options(), situations})
    for (const auto& r : grpo::data::generate_synthetic(options).records) {
      humans.insert(words_only(r.human));
      robots.insert(words_only(r.robot));
    }
  for (const auto& split : {"dev", "test"})
    for (const auto& r : read(split)) {
      CHECK_MESSAGE(humans.count(words_only(r.human)) == 0, r.id);
      CHECK_MESSAGE(robots.count(words_only(r.robot)) == 0, r.id);
    }
}

TEST_CASE("natural kit: three tutors with the noise of the issue, departing from the labels in different places") {
  const auto test = read("test");
  std::vector<std::set<std::string>> departures;
  for (const auto& name : kTutors) {
    const auto tutor = grpo::online::TutorModel::load(natural("tutors/" + name + ".json").string(), kLabels);
    CHECK(tutor.noise().flip == doctest::Approx(0.10));
    CHECK(tutor.noise().silence == doctest::Approx(0.20));
    CHECK(tutor.noise().late > 0);
    std::set<std::string> departs;
    for (const auto& r : test) {
      const auto ok = tutor.accepted(r);
      if (std::find(ok.begin(), ok.end(), r.emotion) == ok.end()) departs.insert(r.id);
    }
    CAPTURE(name);
    CHECK(departs.size() * 10 >= test.size());  // at least a tenth of the turns
    departures.push_back(departs);
  }
  for (std::size_t a = 0; a < departures.size(); ++a)
    for (std::size_t b = a + 1; b < departures.size(); ++b) {
      std::vector<std::string> common;
      std::set_intersection(departures[a].begin(), departures[a].end(), departures[b].begin(), departures[b].end(),
                            std::back_inserter(common));
      CHECK_MESSAGE(common.size() * 2 < std::min(departures[a].size(), departures[b].size()),
                    std::string(kTutors[a] + " and " + kTutors[b] + " depart mostly on the same turns"));
    }
}
