#pragma once
/// \file
/// The questionnaire a participant fills in after each session of a study (the paper's
/// Experiment 3: 16 Godspeed-style items on a 5-point scale, seven emotion items on Agree /
/// Neutral / Disagree, one open question). Torch-free.
///
/// File format (JSON, version 1; datasets/questionnaires/paper.json is the paper's):
///
///     {"version": 1, "name": "paper-experiment-3",
///      "items": [{"id": "clear_emotions", "text": "How clear were the robot's emotions?",
///                 "scale": "likert5", "anchors": ["Confusing emotions", "Clear emotions"]},
///                {"id": "matched_speech", "text": "The robot's emotions matched what it was saying.",
///                 "scale": "and"},
///                {"id": "random_emotions", "text": "Which emotions felt random or out of place?",
///                 "scale": "text"}]}
///
///   version  1 (an integer)
///   name     a non-empty string
///   items    a non-empty array; every item an object with exactly these keys:
///     id       non-empty, letters, digits, '_', '-' or '.', unique in the questionnaire
///     text     the question or statement shown, a non-empty string
///     scale    "likert5": an integer 1..5, 1 = anchors[0], 5 = anchors[1] (higher = more positive)
///              "and":     Agree / Neutral / Disagree, stored "agree", "neutral", "disagree"
///                         (1, 0, -1 in statistics)
///              "text":    free text
///     anchors  likert5 only, and required there: [low end, high end], two non-empty strings
///
/// Unknown keys, a wrong type, a duplicate id, missing or misplaced anchors are errors that name
/// the file (or "questionnaire") and the item: `paper.json: item 3 ("calm"): likert5 needs
/// "anchors": [low, high]`.
///
/// Stored answers (a session file's "answers" object): an integer 1..5 for likert5, one of the
/// three strings for and, a string for text; null (or a missing key) means skipped.
///
/// Example:
///
///     const auto q = grpo::study::Questionnaire::paper_default();   // 16 + 7 + 1 items
///     // or: grpo::study::Questionnaire::load("datasets/questionnaires/paper.json")
///     const auto& item = *q.find("matched_speech");
///     grpo::study::parse_answer(item, "A");    // "agree"
///     grpo::study::parse_answer(item, "");     // nullopt (skipped)
///     grpo::study::numeric_value(item, "disagree");   // -1

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

namespace grpo::study {

/// How an item is answered.
enum class Scale {
  Likert5,               ///< "likert5": 1..5 between two anchors
  AgreeNeutralDisagree,  ///< "and": agree / neutral / disagree
  Text,                  ///< "text": free text
};

/// "likert5", "and" or "text".
std::string scale_name(Scale scale);

/// One question.
struct Item {
  std::string id;                    ///< the key of its answer in session files
  std::string text;                  ///< what the participant reads
  Scale scale = Scale::Likert5;
  std::vector<std::string> anchors;  ///< likert5: {low end (1), high end (5)}; empty otherwise

  /// A short label for tables and charts: "Confusing emotions / Clear emotions" for likert5, the
  /// text otherwise.
  std::string label() const;
  /// Whether answers are numbers in statistics (likert5 and and).
  bool numeric() const { return scale != Scale::Text; }
};

/// A checked questionnaire; see the file comment for its JSON form.
class Questionnaire {
 public:
  /// An empty questionnaire (no items); only useful as a placeholder.
  Questionnaire() = default;
  /// Checks the items as the file format does (ids, texts, anchors, duplicates); throws
  /// std::invalid_argument "questionnaire: item 2 (\"x\"): ...".
  Questionnaire(std::string name, std::vector<Item> items);

  int version() const { return 1; }
  const std::string& name() const { return name_; }
  const std::vector<Item>& items() const { return items_; }
  /// The item with this id, or nullptr.
  const Item* find(const std::string& id) const;

  /// The JSON text of the file format, indented by 2, keys in the documented order, ending in '\n'.
  std::string to_json() const;

  /// Parses JSON text; `where` starts every error message ("questionnaire", a path,
  /// "study.json: questionnaire"). Throws std::runtime_error.
  static Questionnaire parse(const std::string& text, const std::string& where = "questionnaire");
  /// Reads a questionnaire file; errors start with the path. Throws std::runtime_error.
  static Questionnaire load(const std::string& path);

  /// The paper's questionnaire (Experiment 3): the paper's own three 5-point items (Confusing /
  /// Clear emotions, Out-of-sync / In-sync emotions, Inconsistent / Consistent personality), 13
  /// Godspeed items (anthropomorphism, animacy, likeability, perceived intelligence, perceived
  /// safety), 7 emotion items on Agree / Neutral / Disagree and one open question. The same as
  /// datasets/questionnaires/paper.json.
  static Questionnaire paper_default();

 private:
  std::string name_;
  std::vector<Item> items_;
};

/// Parses and checks an already parsed questionnaire object (as embedded in a study's
/// study.json); errors as Questionnaire::parse(). Throws std::runtime_error.
Questionnaire parse_questionnaire(const nlohmann::json& j, const std::string& where = "questionnaire");

/// What the terminal shows after an item's text: "[1 = Confusing emotions ... 5 = Clear emotions]",
/// "[a = agree, n = neutral, d = disagree]" or "[free text]".
std::string answer_hint(const Item& item);

/// Reads what a participant typed at the terminal: "" (or only spaces) = skipped (nullopt).
/// likert5: "1".."5" -> 1..5; and: a, n, d, agree, neutral, disagree in any case -> "agree",
/// "neutral", "disagree"; text: the text without surrounding spaces. Anything else throws
/// std::invalid_argument with a short hint: "type 1 to 5 (1 = Confusing emotions, 5 = Clear
/// emotions), or nothing to skip".
std::optional<nlohmann::json> parse_answer(const Item& item, const std::string& typed);

/// Checks a stored answer (null = skipped is valid). Throws std::invalid_argument naming the item:
/// `item "clear_emotions" (likert5): expected an integer 1 to 5, got "4"`.
void check_answer(const Item& item, const nlohmann::json& answer);

/// The number a stored answer stands for in statistics: likert5 1..5, and 1 / 0 / -1 (agree /
/// neutral / disagree); nullopt for text items and skipped answers. Checks the answer as
/// check_answer() does.
std::optional<double> numeric_value(const Item& item, const nlohmann::json& answer);

}  // namespace grpo::study
