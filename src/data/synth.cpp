#include "grpo/data/synth.hpp"

#include "grpo/data/paraphrase.hpp"

#include "data/random.hpp"
#include "data/situation_grammar.hpp"
#include "data/synth_grammar.hpp"
#include "data/synth_options_json.hpp"
#include "detail/text_util.hpp"
#include "io/file_util.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <unordered_set>

namespace grpo::data {
namespace {

using grpo::detail::capitalized;

using namespace synth_detail;
using nlohmann::ordered_json;

constexpr int kFormatVersion = 1;
// Independent streams for the texts, the label noise and the splits: changing the noise rate
// leaves the texts alone, and the splits do not depend on how many draws generation made.
constexpr std::uint64_t kNoiseStream = 0x6E6F697365ull;  // "noise"
constexpr std::uint64_t kParaphraseStream = 0x7061726121ull;
constexpr std::uint64_t kSplitStream = 0x73706C6974ull;  // "split"
constexpr std::uint64_t kSituationStream = 0x7369747561ull;  // "situa"

constexpr double kTriggerRate = 0.35;   // human utterance is an emotional trigger, not a neutral one
constexpr double kOpenerRate = 0.7;     // robot reply starts with an interjection
constexpr double kSecondCoreRate = 0.2;
constexpr double kCloserRate = 0.3;
constexpr std::size_t kMaxWords = 10;
// The situation grammar: a child's sentence runs longer than the first grammar's ten words.
constexpr double kCompanionOpenerRate = 0.5;
constexpr double kCompanionSecondCoreRate = 0.15;
constexpr double kCompanionCloserRate = 0.3;
constexpr std::size_t kMaxSituationWords = 16;
constexpr int kMaxAttempts = 2000;

int popcount(std::uint8_t m) {
  int n = 0;
  for (; m; m &= static_cast<std::uint8_t>(m - 1)) ++n;
  return n;
}

std::size_t word_count(const std::string& s) {
  std::size_t n = 0;
  bool in_word = false;
  for (unsigned char c : s) {
    const bool space = std::isspace(c) != 0;
    if (!space && !in_word) ++n;
    in_word = !space;
  }
  return n;
}

template <typename T>
const T& pick(const std::vector<T>& v, detail::Rng& rng) {
  return v[rng.below(v.size())];
}

const char* pick_mark(int emotion, detail::Rng& rng) {
  const auto& p = punctuation(emotion);
  double u = rng.uniform();
  for (std::size_t i = 0; i + 1 < p.marks.size(); ++i) {
    if (u < p.weights[i]) return p.marks[i];
    u -= p.weights[i];
  }
  return p.marks.back();
}

// Slot values of one utterance: drawn once, so "{Noun}! {noun}!" repeats the same word.
struct Slots {
  std::string activity, thing, noun, verb;
};

Slots draw_slots(const Topic& topic, detail::Rng& rng) {
  return {pick(topic.activities, rng), pick(topic.things, rng), pick(topic.nouns, rng), pick(topic.verbs, rng)};
}

// A template with its slots replaced: "{!}" by the emotion's punctuation, every other slot by
// `value(slot)`; `grammar` names the grammar in errors.
template <typename Value>
std::string expand(const std::string& tmpl, int emotion, detail::Rng& rng, const char* grammar, Value&& value) {
  std::string out;
  for (std::size_t i = 0; i < tmpl.size();) {
    if (tmpl[i] != '{') {
      out += tmpl[i++];
      continue;
    }
    const std::size_t close = tmpl.find('}', i);
    if (close == std::string::npos) throw std::logic_error(std::string(grammar) + ": unclosed slot in '" + tmpl + "'");
    const std::string slot = tmpl.substr(i + 1, close - i - 1);
    out += slot == "!" ? std::string(pick_mark(emotion, rng)) : value(slot);
    i = close + 1;
  }
  return out;
}

std::string fill(const std::string& tmpl, const Slots& slots, int emotion, detail::Rng& rng) {
  return capitalized(expand(tmpl, emotion, rng, "synthetic grammar", [&](const std::string& slot) -> std::string {
    if (slot == "activity") return slots.activity;
    if (slot == "thing") return slots.thing;
    if (slot == "Thing") return capitalized(slots.thing);
    if (slot == "noun") return slots.noun;
    if (slot == "Noun") return capitalized(slots.noun);
    if (slot == "verb") return slots.verb;
    throw std::logic_error("synthetic grammar: unknown slot {" + slot + "} in '" + tmpl + "'");
  }));
}

// A phrase for `emotion`: from the class-specific ones with probability `specific_rate` (when the
// list has any), otherwise from those shared with similar classes (or neutral, when none is).
template <typename P>
const P& pick_phrase(const std::vector<P>& phrases, int emotion, double specific_rate, detail::Rng& rng) {
  const auto bit = static_cast<std::uint8_t>(1u << emotion);
  std::vector<const P*> specific, shared, neutral;
  for (const auto& p : phrases) {
    if (!(p.emotions & bit)) continue;
    if (p.emotions == kAll) neutral.push_back(&p);
    else if (popcount(p.emotions) == 1) specific.push_back(&p);
    else shared.push_back(&p);
  }
  const bool want_specific = rng.chance(specific_rate);
  if (want_specific && !specific.empty()) return *pick(specific, rng);
  if (!shared.empty()) return *pick(shared, rng);
  if (!specific.empty()) return *pick(specific, rng);
  if (!neutral.empty()) return *pick(neutral, rng);
  throw std::logic_error("synthetic grammar: no phrase for emotion " + std::to_string(emotion));
}

std::string make_human(const Topic& topic, const Style& style, int emotion, detail::Rng& rng) {
  const auto bit = static_cast<std::uint8_t>(1u << emotion);
  std::vector<const Phrase*> neutral, triggers;
  for (const auto& p : style.human) {
    if (p.emotions == kAll) neutral.push_back(&p);
    else if (p.emotions & bit) triggers.push_back(&p);
  }
  const bool trigger = !triggers.empty() && rng.chance(kTriggerRate);
  const Phrase& p = trigger ? *pick(triggers, rng) : *pick(neutral, rng);
  return fill(p.text, draw_slots(topic, rng), emotion, rng);
}

// How a reply is put together: an optional interjection, a core phrase, an optional second core
// (not the same one) and an optional tail, each drawn with `specific_rate` (pick_phrase).
struct ReplyShape {
  double opener_rate, second_core_rate, closer_rate;
};

std::string compose_reply(const RobotGrammar& g, const ReplyShape& shape, const Slots& slots, int emotion,
                          double specific_rate, detail::Rng& rng) {
  std::string out;
  auto append = [&](const Phrase& p) {
    if (!out.empty()) out += ' ';
    out += fill(p.text, slots, emotion, rng);
  };
  if (rng.chance(shape.opener_rate)) append(pick_phrase(g.openers, emotion, specific_rate, rng));
  const Phrase& core = pick_phrase(g.cores, emotion, specific_rate, rng);
  append(core);
  if (rng.chance(shape.second_core_rate)) {
    const Phrase& second = pick_phrase(g.cores, emotion, specific_rate, rng);
    if (&second != &core) append(second);
  }
  if (!g.closers.empty() && rng.chance(shape.closer_rate)) append(pick_phrase(g.closers, emotion, specific_rate, rng));
  return out;
}

std::string make_robot(const Topic& topic, int emotion, double specific_rate, detail::Rng& rng) {
  const Slots slots = draw_slots(topic, rng);
  return compose_reply(robot_grammar(), {kOpenerRate, kSecondCoreRate, kCloserRate}, slots, emotion, specific_rate, rng);
}

// A situation template filled from the lexicon: each slot drawn once per utterance, in the order
// the template names them ("{person}" and "{Person}" are one slot).
std::string fill_situation(const std::string& tmpl, int emotion, detail::Rng& rng) {
  std::map<std::string, std::string> drawn;
  return expand(tmpl, emotion, rng, "situation grammar", [&](const std::string& slot) -> std::string {
    std::string key = slot;
    key[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(key[0])));
    auto it = drawn.find(key);
    if (it == drawn.end()) {
      const auto& lexicon = situation_lexicon();
      const auto entry = std::find_if(lexicon.begin(), lexicon.end(), [&](const LexiconEntry& e) { return key == e.slot; });
      if (entry == lexicon.end()) throw std::logic_error("situation grammar: unknown slot {" + slot + "} in '" + tmpl + "'");
      it = drawn.emplace(key, pick(entry->words, rng)).first;
    }
    return std::isupper(static_cast<unsigned char>(slot[0])) ? capitalized(it->second) : it->second;
  });
}

// The companion's replies have no slots but {!}.
std::string make_companion_reply(int emotion, double specific_rate, detail::Rng& rng) {
  return compose_reply(companion_grammar(), {kCompanionOpenerRate, kCompanionSecondCoreRate, kCompanionCloserRate},
                       Slots{}, emotion, specific_rate, rng);
}

std::string make_id(std::size_t index, std::size_t count) {
  std::size_t width = 5;
  for (std::size_t n = count; n >= 100000; n /= 10) ++width;
  std::ostringstream s;
  s << "synth-" << std::setw(static_cast<int>(width)) << std::setfill('0') << index;
  return s.str();
}

ordered_json per_class_json(const std::vector<DialogueRecord>& records, const LabelSet& labels) {
  std::vector<std::size_t> counts(labels.size(), 0);
  for (const auto& r : records) counts.at(static_cast<std::size_t>(r.emotion))++;
  ordered_json j = ordered_json::object();
  for (std::size_t k = 0; k < labels.size(); ++k) j[labels.name(k)] = counts[k];
  return j;
}

}  // namespace

std::size_t SyntheticSet::relabeled() const {
  std::size_t n = 0;
  for (std::size_t i = 0; i < records.size() && i < intended.size(); ++i) n += records[i].emotion != intended[i];
  return n;
}

const std::vector<std::string>& synth_topics() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const auto& t : topics()) v.emplace_back(t.name);
    return v;
  }();
  return names;
}

const std::vector<std::string>& synth_styles() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const auto& s : styles()) v.emplace_back(s.name);
    return v;
  }();
  return names;
}

SyntheticSet generate_synthetic(const SynthOptions& options) {
  if (options.count == 0) throw std::invalid_argument("synthetic set: count must be positive, got 0");
  if (!(options.label_noise >= 0.0 && options.label_noise < 1.0))
    throw std::invalid_argument("synthetic set: label_noise must be in [0, 1), got " + std::to_string(options.label_noise));
  if (!(options.paraphrase_rate >= 0.0 && options.paraphrase_rate <= 1.0))
    throw std::invalid_argument("synthetic set: paraphrase_rate must be in [0, 1], got " + std::to_string(options.paraphrase_rate));
  if (!(options.situation_rate >= 0.0 && options.situation_rate <= 1.0))
    throw std::invalid_argument("synthetic set: situation_rate must be in [0, 1], got " + std::to_string(options.situation_rate));
  if (!(options.specific_cue_rate >= 0.0 && options.specific_cue_rate <= 1.0))
    throw std::invalid_argument("synthetic set: specific_cue_rate must be in [0, 1], got " +
                                std::to_string(options.specific_cue_rate));

  const auto& all_topics = topics();
  const auto& all_styles = styles();
  struct Cell {
    std::size_t topic, style;
    int emotion;
  };
  std::vector<Cell> cells;
  for (std::size_t t = 0; t < all_topics.size(); ++t)
    for (std::size_t s = 0; s < all_styles.size(); ++s)
      for (int e = 0; e < kNumEmotions; ++e) cells.push_back({t, s, e});

  detail::Rng rng(options.seed);
  SyntheticSet set;
  set.records.reserve(options.count);
  set.intended.reserve(options.count);
  std::unordered_set<std::string> seen;
  // Appends the interaction when both utterances are within `max_words` and the pair is new.
  const auto place = [&](std::string human, std::string robot, int emotion, const char* topic, const char* style,
                         std::size_t max_words) {
    if (word_count(human) > max_words || word_count(robot) > max_words) return false;
    if (!seen.insert(human + '\n' + robot).second) return false;
    DialogueRecord r;
    r.id = make_id(set.records.size(), options.count);
    r.human = std::move(human);
    r.robot = std::move(robot);
    r.emotion = emotion;
    r.topic = topic;
    r.style = style;
    set.records.push_back(std::move(r));
    set.intended.push_back(emotion);
    return true;
  };
  const auto situation_count =
      static_cast<std::size_t>(std::llround(options.situation_rate * static_cast<double>(options.count)));
  const std::size_t grammar_count = options.count - situation_count;
  std::size_t next_cell = cells.size();
  while (set.records.size() < grammar_count) {
    if (next_cell == cells.size()) {
      rng.shuffle(cells);
      next_cell = 0;
    }
    const Cell& cell = cells[next_cell++];
    const Topic& topic = all_topics[cell.topic];
    const Style& style = all_styles[cell.style];
    bool placed = false;
    for (int attempt = 0; attempt < kMaxAttempts && !placed; ++attempt) {
      auto human = make_human(topic, style, cell.emotion, rng);
      auto robot = make_robot(topic, cell.emotion, options.specific_cue_rate, rng);
      placed = place(std::move(human), std::move(robot), cell.emotion, topic.name, style.name, kMaxWords);
    }
    if (!placed)
      throw std::runtime_error("synthetic set: could not find a new unique interaction for topic '" +
                               std::string(topic.name) + "', style '" + style.name + "', emotion " +
                               std::to_string(cell.emotion) + " after " + std::to_string(kMaxAttempts) +
                               " tries, with " + std::to_string(set.records.size()) + " of " +
                               std::to_string(options.count) + " generated (count too large for the grammar)");
  }

  if (situation_count > 0) {  // a stream of its own: the first grammar's records stay the same
    detail::Rng sit_rng(options.seed ^ kSituationStream);
    std::vector<int> emotions(kNumEmotions);
    for (int e = 0; e < kNumEmotions; ++e) emotions[static_cast<std::size_t>(e)] = e;
    std::size_t next_emotion = emotions.size();
    while (set.records.size() < options.count) {
      if (next_emotion == emotions.size()) {
        sit_rng.shuffle(emotions);
        next_emotion = 0;
      }
      const int emotion = emotions[next_emotion++];
      bool placed = false;
      for (int attempt = 0; attempt < kMaxAttempts && !placed; ++attempt) {
        const Situation& situation = pick_phrase(situations(), emotion, options.specific_cue_rate, sit_rng);
        auto human = fill_situation(situation.text, emotion, sit_rng);
        auto robot = make_companion_reply(emotion, options.specific_cue_rate, sit_rng);
        placed = place(std::move(human), std::move(robot), emotion, situation.topic, "situation", kMaxSituationWords);
      }
      if (!placed)
        throw std::runtime_error("synthetic set: could not find a new unique situation for emotion " +
                                 std::to_string(emotion) + " after " + std::to_string(kMaxAttempts) + " tries, with " +
                                 std::to_string(set.records.size()) + " of " + std::to_string(options.count) +
                                 " generated (situation_rate too large for the situation grammar)");
    }
  }

  if (options.paraphrase_rate > 0) {  // after the grammar's draws, so that they stay the same
    detail::Rng para_rng(options.seed ^ kParaphraseStream);
    for (auto& r : set.records) {
      const bool chosen = para_rng.chance(options.paraphrase_rate);
      const std::uint64_t seed = para_rng.next();
      if (!chosen) continue;
      auto human = paraphrase_utterance(r.human, seed);
      const std::size_t limit = r.style == "situation" ? kMaxSituationWords : kMaxWords;
      if (human != r.human && word_count(human) <= limit && seen.insert(human + '\n' + r.robot).second)
        r.human = std::move(human);
    }
  }

  const auto noisy = static_cast<std::size_t>(std::llround(options.label_noise * static_cast<double>(options.count)));
  if (noisy > 0) {
    detail::Rng noise_rng(options.seed ^ kNoiseStream);
    std::vector<std::size_t> order(set.records.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    noise_rng.shuffle(order);
    for (std::size_t k = 0; k < noisy; ++k) {
      auto& r = set.records[order[k]];
      r.emotion = static_cast<int>((static_cast<std::size_t>(r.emotion) + 1 + noise_rng.below(kNumEmotions - 1)) %
                                   kNumEmotions);
    }
  }
  return set;
}

DatasetSplits split_dataset(const std::vector<DialogueRecord>& records, std::uint64_t seed, const SplitOptions& options) {
  const double fs = options.sft_fraction, ft = options.test_fraction;
  if (!(fs >= 0.0 && fs <= 1.0) || !(ft >= 0.0 && ft <= 1.0) || fs + ft > 1.0 + 1e-12)
    throw std::invalid_argument("split_dataset: fractions must be in [0, 1] and sum to at most 1, got sft " +
                                std::to_string(fs) + " and test " + std::to_string(ft));
  std::map<int, std::vector<std::size_t>> by_class;
  for (std::size_t i = 0; i < records.size(); ++i) {
    if (records[i].emotion < 0)
      throw std::invalid_argument("split_dataset: record '" + records[i].id + "' has no emotion (" +
                                  std::to_string(records[i].emotion) + ")");
    by_class[records[i].emotion].push_back(i);
  }
  const double n = static_cast<double>(records.size());

  // Largest-remainder allocation of `total` over the classes, capped by what each has left.
  auto allocate = [&](double fraction, const std::map<int, std::size_t>& available) {
    const auto total = static_cast<std::size_t>(std::llround(fraction * n));
    std::map<int, std::size_t> take;
    std::vector<std::pair<double, int>> remainders;
    std::size_t used = 0;
    for (const auto& [k, idx] : by_class) {
      const double quota = fraction * static_cast<double>(idx.size());
      const auto base = std::min(static_cast<std::size_t>(std::floor(quota)), available.at(k));
      take[k] = base;
      used += base;
      remainders.emplace_back(quota - std::floor(quota), k);
    }
    std::stable_sort(remainders.begin(), remainders.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    for (std::size_t pass = 0; used < total && pass < 2; ++pass)
      for (const auto& [rem, k] : remainders) {
        if (used >= total) break;
        if (take[k] < available.at(k) && (pass == 1 || rem > 0.0)) {
          ++take[k];
          ++used;
        }
      }
    return take;
  };
  std::map<int, std::size_t> available;
  for (const auto& [k, idx] : by_class) available[k] = idx.size();
  const auto sft_take = allocate(fs, available);
  for (auto& [k, a] : available) a -= sft_take.at(k);
  const auto test_take = allocate(ft, available);

  detail::Rng rng(seed ^ kSplitStream);
  std::vector<int> split_of(records.size(), 1);  // 0 sft, 1 grpo, 2 test
  for (auto& [k, idx] : by_class) {
    std::vector<std::size_t> order = idx;
    rng.shuffle(order);
    const std::size_t a = sft_take.at(k), b = test_take.at(k);
    for (std::size_t j = 0; j < order.size(); ++j) split_of[order[j]] = j < a ? 0 : (j < a + b ? 2 : 1);
  }
  DatasetSplits out;
  for (std::size_t i = 0; i < records.size(); ++i)
    (split_of[i] == 0 ? out.sft : split_of[i] == 2 ? out.test : out.grpo).push_back(records[i]);
  return out;
}

std::string describe_splits(const DatasetSplits& splits, const LabelSet& labels) {
  const std::vector<const std::vector<DialogueRecord>*> parts{&splits.sft, &splits.grpo, &splits.test};
  std::vector<std::vector<std::size_t>> counts(labels.size(), std::vector<std::size_t>(3, 0));
  for (std::size_t s = 0; s < parts.size(); ++s)
    for (const auto& r : *parts[s]) {
      if (r.emotion < 0 || static_cast<std::size_t>(r.emotion) >= labels.size())
        throw std::invalid_argument("describe_splits: record '" + r.id + "' has emotion " + std::to_string(r.emotion) +
                                    " outside the " + std::to_string(labels.size()) + " labels");
      counts[static_cast<std::size_t>(r.emotion)][s]++;
    }
  std::size_t width = 5;
  for (std::size_t k = 0; k < labels.size(); ++k) width = std::max(width, labels.display(k).size());
  std::ostringstream o;
  auto row = [&](const std::string& name, std::size_t a, std::size_t b, std::size_t c) {
    o << std::left << std::setw(static_cast<int>(width)) << name << std::right << std::setw(7) << a << std::setw(7)
      << b << std::setw(7) << c << std::setw(8) << (a + b + c) << "\n";
  };
  o << std::left << std::setw(static_cast<int>(width)) << "class" << std::right << std::setw(7) << "sft"
    << std::setw(7) << "grpo" << std::setw(7) << "test" << std::setw(8) << "total" << "\n";
  for (std::size_t k = 0; k < labels.size(); ++k) row(labels.display(k), counts[k][0], counts[k][1], counts[k][2]);
  row("total", splits.sft.size(), splits.grpo.size(), splits.test.size());
  return o.str();
}

namespace detail {

ordered_json synth_options_json(const SynthOptions& options) {
  ordered_json j = {{"count", options.count},
                    {"seed", options.seed},
                    {"label_noise", options.label_noise},
                    {"specific_cue_rate", options.specific_cue_rate}};
  if (options.paraphrase_rate > 0) j["paraphrase_rate"] = options.paraphrase_rate;
  if (options.situation_rate > 0) j["situation_rate"] = options.situation_rate;
  return j;
}

}  // namespace detail

WrittenDataset write_synthetic_dataset(const std::string& dir, const SynthOptions& options) {
  namespace fs = std::filesystem;
  WrittenDataset out;
  out.set = generate_synthetic(options);
  out.splits = split_dataset(out.set.records, options.seed);
  const auto labels = LabelSet::paper_default();

  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create directory " + dir + ": " + ec.message());
  const fs::path root(dir);
  write_jsonl((root / "sft.jsonl").string(), out.splits.sft, labels);
  write_jsonl((root / "grpo.jsonl").string(), out.splits.grpo, labels);
  write_jsonl((root / "test.jsonl").string(), out.splits.test, labels);

  ordered_json m;
  m["format"] = "grpo-synthetic-dialogues";
  m["version"] = kFormatVersion;
  m["options"] = detail::synth_options_json(options);
  m["labels"] = labels.names();
  m["topics"] = synth_topics();
  m["styles"] = synth_styles();
  m["total"] = out.set.records.size();
  m["per_class"] = per_class_json(out.set.records, labels);
  ordered_json splits;
  const std::vector<std::pair<const char*, const std::vector<DialogueRecord>*>> parts{
      {"sft", &out.splits.sft}, {"grpo", &out.splits.grpo}, {"test", &out.splits.test}};
  for (const auto& [name, recs] : parts) {
    splits[name] = {{"file", std::string(name) + ".jsonl"}, {"count", recs->size()},
                    {"per_class", per_class_json(*recs, labels)}};
  }
  m["splits"] = splits;
  ordered_json relabeled = ordered_json::array();
  for (std::size_t i = 0; i < out.set.records.size(); ++i)
    if (out.set.records[i].emotion != out.set.intended[i]) relabeled.push_back(out.set.records[i].id);
  m["label_noise"] = {{"rate", options.label_noise}, {"relabeled", relabeled.size()}, {"relabeled_ids", relabeled}};
  out.manifest = m.dump(2) + "\n";
  io::write_file_atomic((root / "manifest.json").string(), out.manifest);
  return out;
}

}  // namespace grpo::data
