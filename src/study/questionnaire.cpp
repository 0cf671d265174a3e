#include "grpo/study/questionnaire.hpp"

#include "detail/text_util.hpp"
#include "io/file_util.hpp"

#include <algorithm>
#include <cctype>
#include <set>
#include <stdexcept>
#include <utility>

namespace grpo::study {
namespace {

using grpo::detail::copy_trimmed;

using json = nlohmann::json;

std::string in_quotes(const std::string& s) { return "\"" + s + "\""; }

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool valid_id(const std::string& id) {
  if (id.empty()) return false;
  return std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
}

// A short description of a JSON value for error messages: "4", "\"4\"", "an array".
std::string shown(const json& v) {
  if (v.is_string() || v.is_number() || v.is_boolean()) {
    std::string s = v.dump();
    if (s.size() > 40) s = s.substr(0, 37) + "...";
    return s;
  }
  return std::string("a") + (v.is_array() || v.is_object() ? "n " : " ") + v.type_name();
}

void check_keys(const json& obj, const std::set<std::string>& allowed, const std::string& where) {
  for (auto it = obj.begin(); it != obj.end(); ++it)
    if (!allowed.count(it.key())) {
      std::string list;
      for (const auto& k : allowed) list += (list.empty() ? "" : ", ") + k;
      throw std::runtime_error(where + ": unknown key " + in_quotes(it.key()) + " (expected " + list + ")");
    }
}

std::string need_string(const json& obj, const char* key, const std::string& where) {
  const auto it = obj.find(key);
  if (it == obj.end()) throw std::runtime_error(where + ": missing " + in_quotes(key));
  if (!it->is_string()) throw std::runtime_error(where + ": " + in_quotes(key) + " must be a string, got " + it->type_name());
  const auto s = it->get<std::string>();
  if (s.empty()) throw std::runtime_error(where + ": " + in_quotes(key) + " must not be empty");
  return s;
}

Item parse_item(const json& j, const std::string& where) {
  if (!j.is_object()) throw std::runtime_error(where + ": must be an object, got " + std::string(j.type_name()));
  // The id first, so that every later message names the item.
  const auto id_it = j.find("id");
  if (id_it == j.end()) throw std::runtime_error(where + ": missing \"id\"");
  if (!id_it->is_string()) throw std::runtime_error(where + ": \"id\" must be a string, got " + std::string(id_it->type_name()));
  Item item;
  item.id = id_it->get<std::string>();
  if (!valid_id(item.id))
    throw std::runtime_error(where + ": id " + in_quotes(item.id) +
                             " must be non-empty letters, digits, '_', '-' or '.'");
  const std::string at = where + " (" + in_quotes(item.id) + ")";
  check_keys(j, {"id", "text", "scale", "anchors"}, at);
  item.text = need_string(j, "text", at);
  const std::string scale = need_string(j, "scale", at);
  if (scale == "likert5") item.scale = Scale::Likert5;
  else if (scale == "and") item.scale = Scale::AgreeNeutralDisagree;
  else if (scale == "text") item.scale = Scale::Text;
  else throw std::runtime_error(at + ": unknown scale " + in_quotes(scale) + " (expected likert5, and or text)");

  const auto anchors = j.find("anchors");
  if (item.scale != Scale::Likert5) {
    if (anchors != j.end()) throw std::runtime_error(at + ": \"anchors\" are only for likert5 items, this one is " + scale);
    return item;
  }
  if (anchors == j.end()) throw std::runtime_error(at + ": likert5 needs \"anchors\": [low, high]");
  if (!anchors->is_array() || anchors->size() != 2)
    throw std::runtime_error(at + ": \"anchors\" must be two strings [low, high], got " + shown(*anchors) +
                             (anchors->is_array() ? " of " + std::to_string(anchors->size()) : ""));
  for (const auto& a : *anchors) {
    if (!a.is_string() || a.get<std::string>().empty())
      throw std::runtime_error(at + ": \"anchors\" must be two non-empty strings, got " + shown(a));
    item.anchors.push_back(a.get<std::string>());
  }
  return item;
}

std::string item_name(const Item& item) { return "item " + in_quotes(item.id) + " (" + scale_name(item.scale) + ")"; }

}  // namespace

std::string scale_name(Scale scale) {
  switch (scale) {
    case Scale::Likert5: return "likert5";
    case Scale::AgreeNeutralDisagree: return "and";
    case Scale::Text: return "text";
  }
  return "?";
}

std::string Item::label() const {
  if (scale == Scale::Likert5 && anchors.size() == 2) return anchors[0] + " / " + anchors[1];
  return text;
}

const Item* Questionnaire::find(const std::string& id) const {
  for (const auto& item : items_)
    if (item.id == id) return &item;
  return nullptr;
}

Questionnaire::Questionnaire(std::string name, std::vector<Item> items) : name_(std::move(name)), items_(std::move(items)) {
  const std::string where = "questionnaire";
  if (name_.empty()) throw std::invalid_argument(where + ": \"name\" must not be empty");
  if (items_.empty()) throw std::invalid_argument(where + ": no items");
  for (std::size_t i = 0; i < items_.size(); ++i) {
    const auto& item = items_[i];
    const std::string at = where + ": item " + std::to_string(i + 1);
    if (!valid_id(item.id))
      throw std::invalid_argument(at + ": id " + in_quotes(item.id) + " must be non-empty letters, digits, '_', '-' or '.'");
    const std::string named = at + " (" + in_quotes(item.id) + ")";
    if (item.text.empty()) throw std::invalid_argument(named + ": \"text\" must not be empty");
    if (item.scale == Scale::Likert5) {
      if (item.anchors.size() != 2 || item.anchors[0].empty() || item.anchors[1].empty())
        throw std::invalid_argument(named + ": likert5 needs two non-empty anchors [low, high]");
    } else if (!item.anchors.empty()) {
      throw std::invalid_argument(named + ": anchors are only for likert5 items, this one is " + scale_name(item.scale));
    }
    for (std::size_t k = 0; k < i; ++k)
      if (items_[k].id == item.id)
        throw std::invalid_argument(named + ": duplicate id (also item " + std::to_string(k + 1) + ")");
  }
}

Questionnaire parse_questionnaire(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw std::runtime_error(where + ": must be a JSON object, got " + std::string(j.type_name()));
  check_keys(j, {"version", "name", "items"}, where);
  const auto version = j.find("version");
  if (version == j.end()) throw std::runtime_error(where + ": missing \"version\"");
  if (!version->is_number_integer() || version->get<long long>() != 1)
    throw std::runtime_error(where + ": unsupported version " + shown(*version) + " (this build reads version 1)");
  std::string name = need_string(j, "name", where);
  const auto items = j.find("items");
  if (items == j.end()) throw std::runtime_error(where + ": missing \"items\"");
  if (!items->is_array()) throw std::runtime_error(where + ": \"items\" must be an array, got " + std::string(items->type_name()));
  if (items->empty()) throw std::runtime_error(where + ": \"items\" is empty");
  std::vector<Item> parsed;
  for (std::size_t i = 0; i < items->size(); ++i) {
    Item item = parse_item((*items)[i], where + ": item " + std::to_string(i + 1));
    for (std::size_t k = 0; k < parsed.size(); ++k)
      if (parsed[k].id == item.id)
        throw std::runtime_error(where + ": item " + std::to_string(i + 1) + " (" + in_quotes(item.id) +
                                 "): duplicate id (also item " + std::to_string(k + 1) + ")");
    parsed.push_back(std::move(item));
  }
  return Questionnaire(std::move(name), std::move(parsed));
}

Questionnaire Questionnaire::parse(const std::string& text, const std::string& where) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error(where + ": not valid JSON");
  return parse_questionnaire(j, where);
}

Questionnaire Questionnaire::load(const std::string& path) { return parse(io::read_text_file(path), path); }

std::string Questionnaire::to_json() const {
  nlohmann::ordered_json j;
  j["version"] = version();
  j["name"] = name_;
  j["items"] = nlohmann::ordered_json::array();
  for (const auto& item : items_) {
    nlohmann::ordered_json e;
    e["id"] = item.id;
    e["text"] = item.text;
    e["scale"] = scale_name(item.scale);
    if (item.scale == Scale::Likert5) e["anchors"] = item.anchors;
    j["items"].push_back(std::move(e));
  }
  return j.dump(2) + "\n";
}

std::string answer_hint(const Item& item) {
  switch (item.scale) {
    case Scale::Likert5: return "[1 = " + item.anchors.at(0) + " ... 5 = " + item.anchors.at(1) + "]";
    case Scale::AgreeNeutralDisagree: return "[a = agree, n = neutral, d = disagree]";
    case Scale::Text: return "[free text]";
  }
  return "";
}

std::optional<nlohmann::json> parse_answer(const Item& item, const std::string& typed) {
  const std::string t = copy_trimmed(typed);
  if (t.empty()) return std::nullopt;
  switch (item.scale) {
    case Scale::Likert5:
      if (t.size() == 1 && t[0] >= '1' && t[0] <= '5') return json(t[0] - '0');
      throw std::invalid_argument("type 1 to 5 (1 = " + (item.anchors.size() == 2 ? item.anchors[0] : "low") +
                                  ", 5 = " + (item.anchors.size() == 2 ? item.anchors[1] : "high") +
                                  "), or nothing to skip");
    case Scale::AgreeNeutralDisagree: {
      const std::string l = lower(t);
      if (l == "a" || l == "agree") return json("agree");
      if (l == "n" || l == "neutral") return json("neutral");
      if (l == "d" || l == "disagree") return json("disagree");
      throw std::invalid_argument("type a (agree), n (neutral) or d (disagree), or nothing to skip");
    }
    case Scale::Text: return json(t);
  }
  return std::nullopt;
}

void check_answer(const Item& item, const nlohmann::json& answer) {
  if (answer.is_null()) return;
  switch (item.scale) {
    case Scale::Likert5:
      if (!answer.is_number_integer() || answer.get<long long>() < 1 || answer.get<long long>() > 5)
        throw std::invalid_argument(item_name(item) + ": expected an integer 1 to 5, got " + shown(answer));
      return;
    case Scale::AgreeNeutralDisagree: {
      if (answer.is_string()) {
        const auto s = answer.get<std::string>();
        if (s == "agree" || s == "neutral" || s == "disagree") return;
      }
      throw std::invalid_argument(item_name(item) + ": expected \"agree\", \"neutral\" or \"disagree\", got " +
                                  shown(answer));
    }
    case Scale::Text:
      if (!answer.is_string()) throw std::invalid_argument(item_name(item) + ": expected a string, got " + shown(answer));
      return;
  }
}

std::optional<double> numeric_value(const Item& item, const nlohmann::json& answer) {
  check_answer(item, answer);
  if (answer.is_null()) return std::nullopt;
  switch (item.scale) {
    case Scale::Likert5: return static_cast<double>(answer.get<long long>());
    case Scale::AgreeNeutralDisagree: {
      const auto s = answer.get<std::string>();
      return s == "agree" ? 1.0 : s == "neutral" ? 0.0 : -1.0;
    }
    case Scale::Text: return std::nullopt;
  }
  return std::nullopt;
}

Questionnaire Questionnaire::paper_default() {
  std::vector<Item> items;
  const auto likert = [&](const char* id, const char* text, const char* low, const char* high) {
    items.push_back({id, text, Scale::Likert5, {low, high}});
  };
  const auto agree = [&](const char* id, const char* text) { items.push_back({id, text, Scale::AgreeNeutralDisagree, {}}); };
  // The paper's own 5-point items (Table 4).
  likert("clear_emotions", "How clear were the robot's emotions?", "Confusing emotions", "Clear emotions");
  likert("in_sync_emotions", "How well were the robot's emotions in sync with the conversation?",
         "Out-of-sync emotions", "In-sync emotions");
  likert("consistent_personality", "How consistent was the robot's personality?", "Inconsistent personality",
         "Consistent personality");
  // Godspeed (Bartneck et al. 2009): anthropomorphism.
  likert("natural", "How natural did the robot seem?", "Fake", "Natural");
  likert("humanlike", "How humanlike did the robot seem?", "Machinelike", "Humanlike");
  likert("lifelike", "How lifelike did the robot seem?", "Artificial", "Lifelike");
  // Animacy.
  likert("lively", "How lively was the robot?", "Stagnant", "Lively");
  likert("interactive", "How interactive was the robot?", "Inert", "Interactive");
  likert("responsive", "How responsive was the robot?", "Apathetic", "Responsive");
  // Likeability.
  likert("friendly", "How friendly was the robot?", "Unfriendly", "Friendly");
  likert("kind", "How kind was the robot?", "Unkind", "Kind");
  likert("pleasant", "How pleasant was the robot?", "Unpleasant", "Pleasant");
  // Perceived intelligence.
  likert("competent", "How competent did the robot seem?", "Incompetent", "Competent");
  likert("intelligent", "How intelligent did the robot seem?", "Unintelligent", "Intelligent");
  // Perceived safety.
  likert("relaxed", "How did you feel during the interaction?", "Anxious", "Relaxed");
  likert("calm", "How calm did you feel during the interaction?", "Agitated", "Calm");
  // The emotion items (Table 5 and the text of Experiments 2 and 3).
  agree("matched_speech", "The robot's emotions matched what it was saying.");
  agree("understood_feelings", "The robot's emotions helped me understand how it felt.");
  agree("comfortable", "I felt comfortable.");
  agree("right_time", "The emotions came at the right time.");
  agree("engaging", "The robot's emotions made the conversation more engaging.");
  agree("appropriate", "The robot's emotions were appropriate for the situation.");
  agree("important", "It is important to me that the robot shows emotions.");
  // The open question.
  items.push_back({"random_emotions", "Which emotions felt random or out of place?", Scale::Text, {}});
  return Questionnaire("paper-experiment-3", std::move(items));
}

}  // namespace grpo::study
