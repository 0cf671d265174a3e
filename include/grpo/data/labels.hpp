#pragma once
/// \file
/// The emotion label set: ordered classes, each with a machine name, a display name and aliases.
///
/// The default is the paper's six clusters in EMRO's class-index order for Cozmo, with the
/// GRED/EMRO label strings as machine names:
///
///     0 anger_frustration               Anger/Frustration
///     1 confusion_sorrow_boredom        Confusion/Sorrow/Boredom
///     2 disgust_surprise_alarm_fear     Disgust/Surprise/Fear      (alias disgust_surprise_fear)
///     3 interest_desire                 Interest/Desire
///     4 joy_hope                        Joy/Hope
///     5 understanding_gratitude_relief  Understanding/Gratitude    (alias understanding_gratitude)
///
/// A label is looked up by its machine name, its display name or an alias, case-insensitively and
/// with surrounding whitespace ignored ("  JOY/HOPE " and "joy_hope" are both class 4).
///
/// labels.json (version 1), the file a policy directory or a project carries for another set:
///
///     {
///       "version": 1,
///       "labels": [
///         {"name": "anger_frustration", "display": "Anger/Frustration", "aliases": ["anger"]},
///         {"name": "neutral"}
///       ]
///     }
///
/// - `version` (required): the integer 1.
/// - `labels` (required): the classes in index order, at least two.
/// - `name` (required): the machine name written to data files; not empty, no surrounding spaces.
/// - `display` (optional, default `name`): the name shown in reports.
/// - `aliases` (optional, default none): further spellings accepted when reading.
/// - No other keys are allowed. Two spellings (names, displays, aliases) that compare equal
///   case-insensitively but belong to different classes are an error; so is a repeated name.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::data {

/// One class of a LabelSet.
///
/// Example:
///
///     grpo::data::Label joy{"joy_hope", "Joy/Hope", {"happy"}};  // display "" means: same as name
struct Label {
  std::string name;                  ///< machine name, e.g. "anger_frustration"
  std::string display;               ///< display name, e.g. "Anger/Frustration"
  std::vector<std::string> aliases;  ///< other accepted spellings, e.g. "anger"

  bool operator==(const Label& other) const {
    return name == other.name && display == other.display && aliases == other.aliases;
  }
};

/// An ordered set of emotion classes; the class index is the position in the set.
///
/// Example:
///
///     const auto labels = grpo::data::LabelSet::paper_default();
///     int k = labels.index_of("Joy/Hope");            // 4
///     k = labels.index_of(" UNDERSTANDING_GRATITUDE "); // 5 (an alias)
///     labels.name(2);                                 // "disgust_surprise_alarm_fear"
///     labels.display(2);                              // "Disgust/Surprise/Fear"
///     labels.index_of("neutral");                     // throws std::invalid_argument
///     const auto custom = grpo::data::LabelSet::load("labels.json");
class LabelSet {
 public:
  /// An empty set (size() == 0); index_of always throws.
  LabelSet() = default;
  /// Validates the classes as labels.json does (see the file comment); throws std::invalid_argument.
  explicit LabelSet(std::vector<Label> labels);

  /// The paper's six clusters in EMRO's order, with the aliases listed in the file comment.
  static LabelSet paper_default();
  /// Reads a labels.json file; errors name the file.
  static LabelSet load(const std::string& path);
  /// Parses labels.json text; `source` names it in errors.
  static LabelSet parse(const std::string& json_text, const std::string& source = "labels.json");

  /// labels.json text (version 1) that parse() reads back to an equal set.
  std::string to_json() const;
  /// Writes to_json() to `path` atomically.
  void save(const std::string& path) const;

  std::size_t size() const { return labels_.size(); }
  bool empty() const { return labels_.empty(); }
  /// Machine name of class `index`; throws std::out_of_range.
  const std::string& name(std::size_t index) const;
  /// Display name of class `index`; throws std::out_of_range.
  const std::string& display(std::size_t index) const;
  /// Every class, in index order.
  const std::vector<Label>& labels() const { return labels_; }
  /// Machine names in index order.
  std::vector<std::string> names() const;

  /// Class index of a machine name, display name or alias (case-insensitive, surrounding
  /// whitespace ignored); throws std::invalid_argument listing the valid names.
  int index_of(std::string_view label) const;
  /// As index_of, but std::nullopt for an unknown label.
  std::optional<int> find(std::string_view label) const;

  bool operator==(const LabelSet& other) const { return labels_ == other.labels_; }
  bool operator!=(const LabelSet& other) const { return !(*this == other); }

 private:
  std::vector<Label> labels_;
  std::vector<std::pair<std::string, int>> lookup_;  // normalised spelling -> index, sorted
};

/// The normalised form used for label lookup: surrounding whitespace removed, ASCII lowercased.
std::string normalize_label(std::string_view label);

}  // namespace grpo::data
