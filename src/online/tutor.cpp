#include "grpo/online/tutor.hpp"

#include "data/random.hpp"
#include "detail/text_util.hpp"
#include "io/file_util.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <set>
#include <stdexcept>

namespace grpo::online {
namespace {

using grpo::detail::copy_trimmed;

using nlohmann::json;

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Lower-case words (letters, digits, apostrophes) of a text.
std::set<std::string> words(const std::string& text) {
  std::set<std::string> out;
  std::string w;
  for (char c : text + " ") {
    const auto u = static_cast<unsigned char>(c);
    if (std::isalnum(u) || c == '\'' || u >= 0x80) {
      w.push_back(static_cast<char>(std::tolower(u)));
    } else if (!w.empty()) {
      out.insert(w);
      w.clear();
    }
  }
  return out;
}

void check_keys(const json& j, const std::vector<std::string>& allowed, const std::string& where) {
  for (const auto& item : j.items())
    if (std::find(allowed.begin(), allowed.end(), item.key()) == allowed.end()) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw std::invalid_argument(where + ": unknown key '" + item.key() + "' (expected " + list + ")");
    }
}

double probability(const json& noise, const char* key, const std::string& where) {
  if (!noise.contains(key)) return 0.0;
  if (!noise.at(key).is_number()) throw std::invalid_argument(where + ": noise." + key + " must be a number");
  const double p = noise.at(key).get<double>();
  if (!(p >= 0 && p <= 1)) throw std::invalid_argument(where + ": noise." + key + " must be in [0, 1], got " + noise.at(key).dump());
  return p;
}

std::vector<int> classes(const json& j, const data::LabelSet& labels, const std::string& where) {
  if (!j.is_array() || j.empty()) throw std::invalid_argument(where + " must be a non-empty list of emotion classes");
  std::vector<int> out;
  for (const auto& c : j) {
    if (!c.is_string()) throw std::invalid_argument(where + ": " + c.dump() + " is not a class name");
    try {
      out.push_back(labels.index_of(c.get<std::string>()));
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<std::string> strings(const json& j, const std::string& where) {
  if (!j.is_array() || j.empty()) throw std::invalid_argument(where + " must be a non-empty list of strings");
  std::vector<std::string> out;
  for (const auto& s : j) {
    if (!s.is_string()) throw std::invalid_argument(where + ": " + s.dump() + " is not a string");
    out.push_back(lower(copy_trimmed(s.get<std::string>())));
  }
  return out;
}

bool matches(const TutorRule& rule, const data::DialogueRecord& r) {
  if (rule.label >= 0 && r.emotion != rule.label) return false;
  if (!rule.topic.empty() && lower(r.topic) != rule.topic) return false;
  if (!rule.utterances.empty() &&
      std::find(rule.utterances.begin(), rule.utterances.end(), lower(copy_trimmed(r.human))) == rule.utterances.end())
    return false;
  if (!rule.keywords.empty()) {
    const auto w = words(r.human + " " + r.robot);
    if (std::none_of(rule.keywords.begin(), rule.keywords.end(), [&](const std::string& k) { return w.count(k) > 0; }))
      return false;
  }
  return true;
}

}  // namespace

double uniform01(std::uint64_t& state) {
  return static_cast<double>(data::detail::splitmix64(state) >> 11) * (1.0 / 9007199254740992.0);
}

TutorModel TutorModel::parse(const std::string& json_text, const data::LabelSet& labels, const std::string& source) {
  const json j = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::invalid_argument(source + ": not a valid JSON object");
  check_keys(j, {"version", "name", "description", "rules", "otherwise", "noise"}, source);
  if (j.value("version", 0) != 1) throw std::invalid_argument(source + ": \"version\": 1 is required");
  TutorModel t;
  t.name_ = j.value("name", "");
  t.description_ = j.value("description", "");
  if (j.contains("rules")) {
    if (!j.at("rules").is_array()) throw std::invalid_argument(source + ": rules must be a list");
    std::size_t i = 0;
    for (const auto& jr : j.at("rules")) {
      const auto where = source + ": rules[" + std::to_string(i++) + "]";
      if (!jr.is_object()) throw std::invalid_argument(where + " is not an object");
      check_keys(jr, {"when", "accept"}, where);
      if (!jr.contains("when") || !jr.at("when").is_object() || jr.at("when").empty())
        throw std::invalid_argument(where + ": needs a non-empty \"when\" object");
      if (!jr.contains("accept")) throw std::invalid_argument(where + ": needs \"accept\"");
      const auto& w = jr.at("when");
      check_keys(w, {"label", "topic", "keywords", "utterances"}, where + ".when");
      TutorRule rule;
      try {
        if (w.contains("label")) rule.label = labels.index_of(w.at("label").get<std::string>());
        if (w.contains("topic")) rule.topic = lower(copy_trimmed(w.at("topic").get<std::string>()));
      } catch (const std::exception& e) {
        throw std::invalid_argument(where + ".when: " + e.what());
      }
      if (w.contains("keywords")) rule.keywords = strings(w.at("keywords"), where + ".when.keywords");
      if (w.contains("utterances")) rule.utterances = strings(w.at("utterances"), where + ".when.utterances");
      rule.accept = classes(jr.at("accept"), labels, where + ".accept");
      t.rules_.push_back(std::move(rule));
    }
  }
  if (j.contains("otherwise")) {
    const auto& o = j.at("otherwise");
    if (o.is_string() && o.get<std::string>() == "label") {
      t.otherwise_label_ = true;
    } else {
      t.otherwise_label_ = false;
      t.otherwise_ = classes(o, labels, source + ": otherwise (\"label\" or a list)");
    }
  }
  if (j.contains("noise")) {
    const auto& n = j.at("noise");
    const auto where = source;
    if (!n.is_object()) throw std::invalid_argument(where + ": noise must be an object");
    check_keys(n, {"flip", "silence", "late", "late_by"}, where + ": noise");
    t.noise_.flip = probability(n, "flip", where);
    t.noise_.silence = probability(n, "silence", where);
    t.noise_.late = probability(n, "late", where);
    if (n.contains("late_by")) {
      const auto& lb = n.at("late_by");
      if (!lb.is_array() || lb.size() != 2 || !lb[0].is_number_integer() || !lb[1].is_number_integer() ||
          lb[0].get<int>() < 1 || lb[1].get<int>() < lb[0].get<int>())
        throw std::invalid_argument(where + ": noise.late_by must be [min, max] with 1 <= min <= max");
      t.noise_.late_min = lb[0].get<int>();
      t.noise_.late_max = lb[1].get<int>();
    }
  }
  return t;
}

TutorModel TutorModel::load(const std::string& path, const data::LabelSet& labels) {
  return parse(io::read_text_file(path), labels, path);
}

std::vector<int> TutorModel::accepted(const data::DialogueRecord& record) const {
  for (const auto& rule : rules_)
    if (matches(rule, record)) return rule.accept;
  if (otherwise_label_) {
    if (record.emotion < 0) throw std::invalid_argument("tutor: turn '" + record.id + "' has no label for \"otherwise\": \"label\"");
    return {record.emotion};
  }
  return otherwise_;
}

TutorAnswer TutorModel::react(const data::DialogueRecord& record, int shown, std::uint64_t& rng) const {
  TutorAnswer a;
  const auto ok = accepted(record);
  a.truth = std::find(ok.begin(), ok.end(), shown) != ok.end();
  // Always draw the same number of values, so that one tutor setting does not shift the others' stream.
  const double u_silence = uniform01(rng), u_flip = uniform01(rng), u_late = uniform01(rng), u_by = uniform01(rng);
  a.silent = u_silence < noise_.silence;
  a.flipped = !a.silent && u_flip < noise_.flip;
  a.approved = a.flipped ? !a.truth : a.truth;
  if (!a.silent && u_late < noise_.late) {
    const int span = noise_.late_max - noise_.late_min + 1;
    a.late_by = noise_.late_min + std::min(span - 1, static_cast<int>(u_by * span));
  }
  return a;
}

}  // namespace grpo::online
