#pragma once
/// \file
/// A simulated tutor: which emotions a person accepts for what is said, and how reliably they
/// answer (torch-free, pure given the RNG state). `grpo simulate` drives the online loop with it.
///
/// JSON (`datasets/tutors/*.json`):
///
///     {"version": 1,
///      "name": "likes interest",
///      "description": "calls Joy/Hope turns Interest/Desire",
///      "rules": [                                     first match wins
///        {"when": {"label": "joy_hope"}, "accept": ["interest_desire"]},
///        {"when": {"topic": "animals"}, "accept": ["joy_hope", "interest_desire"]},
///        {"when": {"keywords": ["thunder", "dark"]}, "accept": ["disgust_surprise_alarm_fear"]},
///        {"when": {"utterances": ["Bath time!"]}, "accept": ["joy_hope"]}
///      ],
///      "otherwise": "label",                          or a list of classes accepted for every other turn
///      "noise": {"flip": 0.05, "silence": 0.1, "late": 0.1, "late_by": [1, 4]}}
///
/// A `when` may combine conditions (all must hold). `label` is the synthetic label of the turn's
/// record; `topic` its topic; `keywords` match whole words of the human utterance or the robot's
/// reply, case-insensitively (any of them); `utterances` the human utterance exactly (after trimming,
/// case-insensitively). Classes are named by any spelling the label set accepts. Noise: `flip` is the
/// probability that an answer is the wrong one, `silence` that there is none, `late` that it comes
/// `late_by` (inclusive range) turns later. Unknown keys are errors.
///
/// Example:
///
///     auto tutor = grpo::online::TutorModel::load("datasets/tutors/different-taste.json", labels);
///     std::uint64_t rng = 7;
///     auto answer = tutor.react(record, shown_class, rng);   // truth, approved, silent, late_by

#include "grpo/data/dialogue.hpp"
#include "grpo/data/labels.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace grpo::online {

struct TutorNoise {
  double flip = 0, silence = 0, late = 0;
  int late_min = 1, late_max = 1;
};

struct TutorRule {
  int label = -1;                       ///< -1: any
  std::string topic;                    ///< "": any
  std::vector<std::string> keywords;    ///< lower-case; empty: any
  std::vector<std::string> utterances;  ///< lower-case, trimmed; empty: any
  std::vector<int> accept;              ///< classes accepted when the rule matches
};

/// How the tutor answers one shown emotion.
struct TutorAnswer {
  bool truth = false;     ///< the shown class is among the accepted ones
  bool silent = false;    ///< no answer at all
  bool approved = false;  ///< the answer given (truth unless flipped)
  bool flipped = false;
  int late_by = 0;        ///< turns after the decision at which the answer comes (0: at once)
};

class TutorModel {
 public:
  static TutorModel parse(const std::string& json_text, const data::LabelSet& labels, const std::string& source = "tutor");
  static TutorModel load(const std::string& path, const data::LabelSet& labels);

  /// The classes this tutor accepts for a turn (never empty).
  std::vector<int> accepted(const data::DialogueRecord& record) const;
  /// The tutor's answer to `shown` for `record`; advances `rng_state` (splitmix64).
  TutorAnswer react(const data::DialogueRecord& record, int shown, std::uint64_t& rng_state) const;

  const std::string& name() const { return name_; }
  const std::string& description() const { return description_; }
  const TutorNoise& noise() const { return noise_; }
  const std::vector<TutorRule>& rules() const { return rules_; }

 private:
  std::string name_, description_;
  std::vector<TutorRule> rules_;
  bool otherwise_label_ = true;
  std::vector<int> otherwise_;
  TutorNoise noise_;
};

/// splitmix64 in [0, 1): the same stream on every platform.
double uniform01(std::uint64_t& state);

}  // namespace grpo::online
