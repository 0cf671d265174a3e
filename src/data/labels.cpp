#include "grpo/data/labels.hpp"

#include "io/file_util.hpp"

#include "detail/text_util.hpp"

#include <algorithm>
#include <cctype>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace grpo::data {
namespace {

using nlohmann::ordered_json;

bool has_surrounding_space(const std::string& s) {
  return !s.empty() && (std::isspace(static_cast<unsigned char>(s.front())) ||
                        std::isspace(static_cast<unsigned char>(s.back())));
}

std::string quoted_list(const std::vector<Label>& labels) {
  std::string out;
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (i) out += ", ";
    out += "'" + grpo::detail::printable(labels[i].name) + "'";
    if (labels[i].display != labels[i].name) out += " ('" + grpo::detail::printable(labels[i].display) + "')";
  }
  return out;
}

}  // namespace

std::string normalize_label(std::string_view label) {
  auto is_space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  while (!label.empty() && is_space(label.front())) label.remove_prefix(1);
  while (!label.empty() && is_space(label.back())) label.remove_suffix(1);
  std::string out(label);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

LabelSet::LabelSet(std::vector<Label> labels) : labels_(std::move(labels)) {
  if (labels_.size() < 2)
    throw std::invalid_argument("a label set needs at least two classes, got " + std::to_string(labels_.size()));
  for (std::size_t i = 0; i < labels_.size(); ++i) {
    auto& l = labels_[i];
    const std::string where = "label " + std::to_string(i);
    if (normalize_label(l.name).empty()) throw std::invalid_argument(where + ": empty name");
    if (has_surrounding_space(l.name))
      throw std::invalid_argument(where + ": name '" + grpo::detail::printable(l.name) + "' has surrounding whitespace");
    if (l.display.empty()) l.display = l.name;
    if (normalize_label(l.display).empty()) throw std::invalid_argument(where + " ('" + grpo::detail::printable(l.name) + "'): empty display name");
    for (const auto& a : l.aliases)
      if (normalize_label(a).empty()) throw std::invalid_argument(where + " ('" + grpo::detail::printable(l.name) + "'): empty alias");

    std::vector<std::string> spellings{l.name, l.display};
    spellings.insert(spellings.end(), l.aliases.begin(), l.aliases.end());
    for (const auto& s : spellings) {
      const std::string key = normalize_label(s);
      auto it = std::find_if(lookup_.begin(), lookup_.end(), [&](const auto& p) { return p.first == key; });
      if (it == lookup_.end()) {
        lookup_.emplace_back(key, static_cast<int>(i));
      } else if (it->second != static_cast<int>(i)) {
        throw std::invalid_argument(where + " ('" + grpo::detail::printable(l.name) + "'): spelling '" + grpo::detail::printable(s) + "' is already used by label " +
                                    std::to_string(it->second) + " ('" + grpo::detail::printable(labels_[it->second].name) + "')");
      }
    }
  }
  std::sort(lookup_.begin(), lookup_.end());
}

LabelSet LabelSet::paper_default() {
  return LabelSet({
      {"anger_frustration", "Anger/Frustration", {}},
      {"confusion_sorrow_boredom", "Confusion/Sorrow/Boredom", {}},
      {"disgust_surprise_alarm_fear", "Disgust/Surprise/Fear", {"disgust_surprise_fear"}},
      {"interest_desire", "Interest/Desire", {}},
      {"joy_hope", "Joy/Hope", {}},
      {"understanding_gratitude_relief", "Understanding/Gratitude", {"understanding_gratitude"}},
  });
}

LabelSet LabelSet::load(const std::string& path) { return parse(io::read_text_file(path), path); }

LabelSet LabelSet::parse(const std::string& json_text, const std::string& source) {
  const auto j = ordered_json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw std::invalid_argument(source + ": not valid JSON");
  if (!j.is_object()) throw std::invalid_argument(source + ": expected a JSON object, got " + j.dump());
  for (const auto& [key, value] : j.items())
    if (key != "version" && key != "labels")
      throw std::invalid_argument(source + ": unexpected key '" + grpo::detail::printable(key) + "' (allowed: version, labels)");
  if (!j.contains("version")) throw std::invalid_argument(source + ": missing 'version' (expected 1)");
  if (!j["version"].is_number_integer() || j["version"].get<long long>() != 1)
    throw std::invalid_argument(source + ": unsupported version " + j["version"].dump() + " (expected 1)");
  if (!j.contains("labels") || !j["labels"].is_array())
    throw std::invalid_argument(source + ": 'labels' must be an array of objects");

  std::vector<Label> labels;
  std::size_t i = 0;
  for (const auto& item : j["labels"]) {
    const std::string where = source + ": labels[" + std::to_string(i++) + "]";
    if (!item.is_object()) throw std::invalid_argument(where + ": expected an object, got " + item.dump());
    Label l;
    for (const auto& [key, value] : item.items()) {
      if (key == "name" || key == "display") {
        if (!value.is_string()) throw std::invalid_argument(where + ": '" + grpo::detail::printable(key) + "' must be a string, got " + value.dump());
        (key == "name" ? l.name : l.display) = value.get<std::string>();
      } else if (key == "aliases") {
        if (!value.is_array()) throw std::invalid_argument(where + ": 'aliases' must be an array of strings, got " + value.dump());
        for (const auto& a : value) {
          if (!a.is_string()) throw std::invalid_argument(where + ": 'aliases' must hold strings, got " + a.dump());
          l.aliases.push_back(a.get<std::string>());
        }
      } else {
        throw std::invalid_argument(where + ": unexpected key '" + grpo::detail::printable(key) + "' (allowed: name, display, aliases)");
      }
    }
    if (!item.contains("name")) throw std::invalid_argument(where + ": missing 'name'");
    if (item.contains("display") && normalize_label(l.display).empty())
      throw std::invalid_argument(where + " ('" + grpo::detail::printable(l.name) + "'): empty display name");
    labels.push_back(std::move(l));
  }
  try {
    return LabelSet(std::move(labels));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
}

std::string LabelSet::to_json() const {
  ordered_json j;
  j["version"] = 1;
  j["labels"] = ordered_json::array();
  for (const auto& l : labels_) {
    ordered_json e;
    e["name"] = l.name;
    e["display"] = l.display;
    if (!l.aliases.empty()) e["aliases"] = l.aliases;
    j["labels"].push_back(std::move(e));
  }
  return j.dump(2) + "\n";
}

void LabelSet::save(const std::string& path) const { io::write_file_atomic(path, to_json()); }

const std::string& LabelSet::name(std::size_t index) const {
  if (index >= labels_.size())
    throw std::out_of_range("label index " + std::to_string(index) + " out of range for " +
                            std::to_string(labels_.size()) + " classes");
  return labels_[index].name;
}

const std::string& LabelSet::display(std::size_t index) const {
  if (index >= labels_.size())
    throw std::out_of_range("label index " + std::to_string(index) + " out of range for " +
                            std::to_string(labels_.size()) + " classes");
  return labels_[index].display;
}

std::vector<std::string> LabelSet::names() const {
  std::vector<std::string> out;
  out.reserve(labels_.size());
  for (const auto& l : labels_) out.push_back(l.name);
  return out;
}

std::optional<int> LabelSet::find(std::string_view label) const {
  const std::string key = normalize_label(label);
  auto it = std::lower_bound(lookup_.begin(), lookup_.end(), key,
                             [](const auto& p, const std::string& k) { return p.first < k; });
  if (it == lookup_.end() || it->first != key) return std::nullopt;
  return it->second;
}

int LabelSet::index_of(std::string_view label) const {
  if (auto k = find(label)) return *k;
  throw std::invalid_argument("unknown emotion label '" + grpo::detail::printable(label) + "'; valid labels: " +
                              (labels_.empty() ? std::string("none (empty label set)") : quoted_list(labels_)) +
                              " (case-insensitive)");
}

}  // namespace grpo::data
