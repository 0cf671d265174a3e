// The synthetic dialogue generator: determinism, uniqueness, word limits, every topic x style x
// emotion cell, class balance, no single separating keyword, label noise, splits and the
// written directory.

#include "test_util.hpp"

#include <grpo/data/synth.hpp>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <tuple>

using namespace grpo::data;
using grpo::test::TempDir;

namespace {

// The default 10,000-record set, generated once for the tests that only read it.
const SyntheticSet& default_set() {
  static const SyntheticSet set = generate_synthetic();
  return set;
}

std::size_t words(const std::string& s) {
  std::istringstream in(s);
  std::size_t n = 0;
  for (std::string w; in >> w;) ++n;
  return n;
}

std::vector<std::string> ids(const std::vector<DialogueRecord>& recs) {
  std::vector<std::string> out;
  for (const auto& r : recs) out.push_back(r.id);
  return out;
}

}  // namespace

TEST_SUITE("data") {

TEST_CASE("data synth: the same seed gives the same bytes, another seed other records") {
  const auto labels = LabelSet::paper_default();
  SynthOptions a;
  a.count = 3000;
  const auto first = to_jsonl(generate_synthetic(a).records, labels);
  CHECK(to_jsonl(generate_synthetic(a).records, labels) == first);
  SynthOptions b = a;
  b.seed = 2;
  const auto other = generate_synthetic(b).records;
  CHECK(to_jsonl(other, labels) != first);
  // Different records, not just a different order.
  std::set<std::string> texts_a, texts_b;
  for (const auto& r : generate_synthetic(a).records) texts_a.insert(r.human + "|" + r.robot);
  for (const auto& r : other) texts_b.insert(r.human + "|" + r.robot);
  CHECK(texts_a != texts_b);
}

TEST_CASE("data synth: 10,000 unique interactions of at most ten words each") {
  const auto& set = default_set();
  REQUIRE(set.records.size() == 10000);
  std::set<std::string> seen, seen_ids;
  for (const auto& r : set.records) {
    CHECK(seen.insert(r.human + "\n" + r.robot).second);
    CHECK(seen_ids.insert(r.id).second);
    CHECK(words(r.human) >= 1);
    CHECK(words(r.robot) >= 1);
    CHECK(words(r.human) <= 10);
    CHECK(words(r.robot) <= 10);
  }
  CHECK(set.records.front().id == "synth-00000");
  CHECK(set.relabeled() == 0);
}

TEST_CASE("data synth: every topic x style x emotion cell is present and the classes are balanced") {
  const auto& topics = synth_topics();
  const auto& styles = synth_styles();
  CHECK(topics.size() >= 12);
  CHECK(styles.size() >= 6);
  for (const char* t : {"playing with toys", "learning numbers", "drawing shapes", "animals", "food", "bedtime",
                        "colors", "music", "weather", "family", "bath time", "outdoor play"})
    CHECK(std::find(topics.begin(), topics.end(), t) != topics.end());
  for (const char* s : {"question", "game", "statement", "request", "story", "compliment"})
    CHECK(std::find(styles.begin(), styles.end(), s) != styles.end());

  std::map<std::tuple<std::string, std::string, int>, int> cells;
  std::vector<int> per_class(6, 0);
  for (const auto& r : default_set().records) {
    cells[{r.topic, r.style, r.emotion}]++;
    per_class.at(static_cast<std::size_t>(r.emotion))++;
  }
  CHECK(cells.size() == topics.size() * styles.size() * 6);
  for (const auto& t : topics)
    for (const auto& s : styles)
      for (int e = 0; e < 6; ++e) {
        INFO(t << " / " << s << " / " << e);
        CHECK(cells.count({t, s, e}) == 1);
      }
  for (int n : per_class) {
    CHECK(n >= 1600);
    CHECK(n <= 1734);
  }
  // A small set (under one pass over the cells) still has every class.
  SynthOptions small;
  small.count = 60;
  std::set<int> classes;
  for (const auto& r : generate_synthetic(small).records) classes.insert(r.emotion);
  CHECK(classes.size() == 6);
}

TEST_CASE("data synth: no single keyword separates a class; similar clusters share words") {
  // For every (lowercased word, class), the rule "word present => class" scores an F1 well below
  // that of a useful classifier.
  const auto& set = default_set();
  std::map<std::string, std::vector<int>> docs_with;  // word -> per-class document counts
  std::vector<int> per_class(6, 0);
  for (const auto& r : set.records) {
    per_class[static_cast<std::size_t>(r.emotion)]++;
    std::set<std::string> uniq;
    std::string w;
    for (char c : r.human + " " + r.robot) {
      if (std::isalnum(static_cast<unsigned char>(c)) || c == '\'') {
        w += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      } else if (!w.empty()) {
        uniq.insert(w);
        w.clear();
      }
    }
    if (!w.empty()) uniq.insert(w);
    for (const auto& u : uniq) {
      auto& v = docs_with[u];
      v.resize(6, 0);
      v[static_cast<std::size_t>(r.emotion)]++;
    }
  }
  double best = 0;
  std::string best_word;
  for (const auto& [word, v] : docs_with) {
    int total = 0;
    for (int x : v) total += x;
    for (std::size_t c = 0; c < 6; ++c) {
      const double p = double(v[c]) / total, rc = double(v[c]) / per_class[c];
      const double f1 = p + rc > 0 ? 2 * p * rc / (p + rc) : 0;
      if (f1 > best) best = f1, best_word = word;
    }
  }
  INFO("best single keyword: '" << best_word << "' F1 " << best);
  CHECK(best < 0.6);
  CHECK(docs_with.size() >= 400);  // vocabulary size

  // Words of the robot's reply shared by the confusable pairs.
  auto share = [&](const std::string& word, std::size_t a, std::size_t b) {
    const auto& v = docs_with.at(word);
    return v[a] > 100 && v[b] > 100;
  };
  CHECK(share("yes", 3, 4));
  CHECK(share("let's", 3, 4));
  CHECK(share("no", 0, 2));
  CHECK(share("stop", 0, 2));
}

TEST_CASE("data synth: label noise relabels the requested fraction to other classes, texts unchanged") {
  SynthOptions clean;
  clean.count = 4000;
  SynthOptions noisy = clean;
  noisy.label_noise = 0.15;
  const auto a = generate_synthetic(clean);
  const auto b = generate_synthetic(noisy);
  REQUIRE(b.records.size() == 4000);
  CHECK(b.relabeled() == 600);
  std::size_t changed = 0;
  std::vector<int> moved_to(6, 0);
  for (std::size_t i = 0; i < b.records.size(); ++i) {
    CHECK(b.records[i].human == a.records[i].human);
    CHECK(b.records[i].robot == a.records[i].robot);
    CHECK(b.intended[i] == a.records[i].emotion);
    if (b.records[i].emotion != b.intended[i]) {
      ++changed;
      moved_to[static_cast<std::size_t>(b.records[i].emotion)]++;
    }
  }
  CHECK(changed == 600);
  for (int n : moved_to) CHECK(n > 50);  // a uniformly drawn other class: about 100 each

  CHECK_THROWS_AS(generate_synthetic(SynthOptions{100, 1, 1.0, 0.4}), std::invalid_argument);
  CHECK_THROWS_AS(generate_synthetic(SynthOptions{100, 1, -0.1, 0.4}), std::invalid_argument);
  CHECK_THROWS_AS(generate_synthetic(SynthOptions{0, 1, 0.0, 0.4}), std::invalid_argument);
  CHECK_THROWS_AS(generate_synthetic(SynthOptions{100, 1, 0.0, 1.5}), std::invalid_argument);
}

TEST_CASE("data synth: situation_rate draws that share from the situation grammar, the first grammar's records unchanged") {
  SynthOptions mixed;
  mixed.count = 1200;
  mixed.seed = 5;
  mixed.situation_rate = 0.3;
  const auto set = generate_synthetic(mixed);
  REQUIRE(set.records.size() == 1200);
  const auto labels = LabelSet::paper_default();
  CHECK(to_jsonl(generate_synthetic(mixed).records, labels) == to_jsonl(set.records, labels));

  // The first 840 are what the first grammar alone gives for 840.
  SynthOptions plain;
  plain.count = 840;
  plain.seed = 5;
  const auto first = generate_synthetic(plain);
  for (std::size_t i = 0; i < 840; ++i) {
    INFO(i);
    CHECK(set.records[i] == first.records[i]);
  }
  // The other 360: situations, balanced, unique, at most 16 words, a dozen topics or more.
  std::vector<int> per_class(6, 0);
  std::set<std::string> seen, topics;
  std::size_t long_ones = 0;
  for (std::size_t i = 840; i < 1200; ++i) {
    const auto& r = set.records[i];
    CHECK(r.style == "situation");
    char id[16];
    std::snprintf(id, sizeof(id), "synth-%05zu", i);
    CHECK(r.id == id);
    CHECK(words(r.human) <= 16);
    CHECK(words(r.robot) <= 16);
    CHECK(r.human.find('{') == std::string::npos);
    CHECK(r.robot.find('{') == std::string::npos);
    CHECK(seen.insert(r.human + "\n" + r.robot).second);
    long_ones += words(r.human) > 10;
    topics.insert(r.topic);
    per_class.at(static_cast<std::size_t>(r.emotion))++;
    CHECK(set.intended[i] == r.emotion);
  }
  for (int n : per_class) CHECK(n == 60);
  CHECK(long_ones > 20);
  CHECK(topics.size() >= 12);

  // All from situations; out-of-range rates refused.
  mixed.situation_rate = 1.0;
  for (const auto& r : generate_synthetic(mixed).records) CHECK(r.style == "situation");
  mixed.situation_rate = 1.5;
  CHECK_THROWS_WITH_AS(generate_synthetic(mixed), doctest::Contains("situation_rate must be in [0, 1]"),
                       std::invalid_argument);
}

TEST_CASE("data synth: splits are 10% SFT, 81% GRPO, 9% test, stratified and deterministic") {
  const auto& records = default_set().records;
  const auto s = split_dataset(records, 1);
  CHECK(s.sft.size() == 1000);
  CHECK(s.grpo.size() == 8100);
  CHECK(s.test.size() == 900);

  // A partition of the records, each split in the original order.
  std::vector<std::string> all = ids(s.sft);
  for (const auto& part : {ids(s.grpo), ids(s.test)}) all.insert(all.end(), part.begin(), part.end());
  std::sort(all.begin(), all.end());
  CHECK(all == ids(records));  // ids are zero-padded, so sorted ids are in generation order
  for (const auto* part : {&s.sft, &s.grpo, &s.test}) CHECK(std::is_sorted(part->begin(), part->end(),
      [](const DialogueRecord& x, const DialogueRecord& y) { return x.id < y.id; }));

  // Stratified: each class's share of a split within one record of its share of the whole.
  std::vector<double> total(6, 0), sft(6, 0), test(6, 0);
  for (const auto& r : records) total[static_cast<std::size_t>(r.emotion)]++;
  for (const auto& r : s.sft) sft[static_cast<std::size_t>(r.emotion)]++;
  for (const auto& r : s.test) test[static_cast<std::size_t>(r.emotion)]++;
  for (std::size_t c = 0; c < 6; ++c) {
    CHECK(std::abs(sft[c] - 0.10 * total[c]) <= 1.0);
    CHECK(std::abs(test[c] - 0.09 * total[c]) <= 1.0);
  }

  CHECK(ids(split_dataset(records, 1).test) == ids(s.test));
  CHECK(ids(split_dataset(records, 2).test) != ids(s.test));

  const auto custom = split_dataset(records, 1, SplitOptions{0.2, 0.3});
  CHECK(custom.sft.size() == 2000);
  CHECK(custom.test.size() == 3000);
  CHECK(custom.grpo.size() == 5000);
  CHECK_THROWS_AS(split_dataset(records, 1, SplitOptions{0.6, 0.5}), std::invalid_argument);
  CHECK_THROWS_AS(split_dataset(records, 1, SplitOptions{-0.1, 0.5}), std::invalid_argument);

  const auto table = describe_splits(s, LabelSet::paper_default());
  CHECK(table.find("Joy/Hope") != std::string::npos);
  CHECK(table.find("1000") != std::string::npos);
  CHECK(table.find("8100") != std::string::npos);
}

TEST_CASE("data synth: the written directory holds the splits and a consistent manifest") {
  TempDir one, two;
  SynthOptions o;
  o.count = 2000;
  o.label_noise = 0.05;
  const auto w = write_synthetic_dataset((one / "set").string(), o);
  write_synthetic_dataset(two.path().string(), o);
  const auto labels = LabelSet::paper_default();
  for (const char* f : {"sft.jsonl", "grpo.jsonl", "test.jsonl", "manifest.json"})
    CHECK(grpo::test::read_file(one / "set" / f) == grpo::test::read_file(two / f));

  CHECK(read_jsonl((one / "set" / "sft.jsonl").string(), labels) == w.splits.sft);
  CHECK(read_jsonl((one / "set" / "grpo.jsonl").string(), labels) == w.splits.grpo);
  CHECK(read_jsonl((one / "set" / "test.jsonl").string(), labels) == w.splits.test);

  const auto m = nlohmann::json::parse(grpo::test::read_file(one / "set" / "manifest.json"));
  CHECK(m["version"] == 1);
  CHECK(m["format"] == "grpo-synthetic-dialogues");
  CHECK(m["options"]["count"] == 2000);
  CHECK(m["options"]["seed"] == 1);
  CHECK(m["options"]["label_noise"] == doctest::Approx(0.05));
  CHECK(m["total"] == 2000);
  CHECK(m["splits"]["sft"]["count"] == 200);
  CHECK(m["splits"]["grpo"]["count"] == 1620);
  CHECK(m["splits"]["test"]["count"] == 180);
  int per_class_sum = 0;
  for (const auto& [name, n] : m["splits"]["test"]["per_class"].items()) {
    CHECK(labels.find(name).has_value());
    per_class_sum += n.get<int>();
  }
  CHECK(per_class_sum == 180);
  CHECK(m["label_noise"]["relabeled"] == 100);
  CHECK(m["label_noise"]["relabeled_ids"].size() == 100);
  CHECK(m["topics"].size() == synth_topics().size());
  CHECK(m["labels"][2] == "disgust_surprise_alarm_fear");
  CHECK_FALSE(m["options"].contains("situation_rate"));  // absent when 0
  o.situation_rate = 0.25;
  const auto with = nlohmann::json::parse(write_synthetic_dataset((two / "situations").string(), o).manifest);
  CHECK(with["options"]["situation_rate"] == doctest::Approx(0.25));
}

}  // TEST_SUITE
