#pragma once
/// \file
/// The report of a within-subjects study (the paper's Experiment 3, Tables 4-5 and Figure 5):
/// questionnaire answers per condition, approval per condition, order effects and paired
/// Wilcoxon tests, computed from the study directory that `grpo study` writes (docs/study.md).
/// Torch-free.
///
/// Study directory (version 1):
///
///     STUDY/study.json
///         {"version": 1, "name": "pilot",
///          "conditions": [{"name": "baseline", "policy": "...", "adapters": "..."},
///                         {"name": "grpo", "policy": "...", "state": "..."}],
///          "questionnaire": {...a questionnaire, questionnaire.hpp...},
///          "participants": [{"id": "P01", "order": [0, 1], "sequence": 0}, ...],
///          "imbalance": ""}
///     STUDY/P01/session-1.json
///         {"participant": "P01", "session": 1, "condition": 0, "label": "robot A",
///          "started": "...", "finished": "...", "turns": 14, "answered": 12, "approved": 9,
///          "answers": {"clear_emotions": 4, "matched_speech": "agree", "random_emotions": "..."}}
///     STUDY/P01/session-1.log.jsonl   the session's interaction log (docs/online.md; not read here:
///                                     `grpo report` on it gives the session's own report)
///
/// What is checked (errors are std::runtime_error "PATH: what"):
///   study.json   version 1; name a string; at least 2 conditions, each with a unique non-empty
///                name, policy, adapters and state strings or null when present; the questionnaire
///                (strict, questionnaire.hpp); participants with unique non-empty ids (letters,
///                digits, '_', '-', '.'), order a permutation of the conditions, sequence an
///                integer >= 0; imbalance a string when present.
///   session-S    participant, session (S) and condition (order[S-1]) must match study.json;
///                turns, answered, approved integers with 0 <= approved <= answered <= turns;
///                label, started, finished strings (or null) when present; answers an object
///                (when present) whose keys are questionnaire item ids and whose values are valid
///                for the item's scale (null = skipped).
/// Other keys of study.json and the session files are ignored (files of later versions may add
/// some). A missing session file is not an error: the session is reported as missing and the
/// participant's other sessions still count.
///
/// Statistics (numbers: likert5 1..5, and agree/neutral/disagree = 1/0/-1; skipped answers left out):
///   per condition and item   n, mean, sd (sample, n - 1; none for n < 2), median, the count of
///                            every scale value (likert5 "1".."5", and "agree"/"neutral"/"disagree")
///   approval per condition   sum of approved / sum of answered over the condition's sessions
///   order effects            per numeric item: n and mean at each position (session 1, 2, ...)
///                            over all participants, and per condition x position
///   paired tests             per numeric item and pair of conditions (a, b), a < b in study.json's
///                            order: participants who answered the item in both sessions;
///                            wilcoxon_signed_rank(x = answers under a, y = answers under b)
///   text answers             non-empty answers to text items, per condition
///
/// to_json() layout (version 1; numbers that cannot be computed are null):
///
///     {"version": 1, "source": "STUDY", "name": "pilot",
///      "conditions": [{"index": 0, "name": "baseline", "policy": "...", "adapters": "...", "state": null,
///                      "sessions": 10, "turns": 140, "answered": 120, "approved": 70,
///                      "approval": 0.583}, ...],
///      "design": {"participants": 10, "complete": 9, "expected_sessions": 20, "sessions": 19,
///                 "missing": [{"participant": "P07", "session": 2, "condition": 1}],
///                 "imbalance": ""},
///      "participants": [{"id": "P01", "sequence": 0, "order": [0, 1],
///                        "sessions": [{"session": 1, "condition": 0, "label": "robot A",
///                                      "present": true, "turns": 14, "answered": 12, "approved": 9,
///                                      "approval": 0.75, "started": "...", "finished": "..."}, ...]}],
///      "items": [{"id": "clear_emotions", "text": "...", "scale": "likert5", "label": "...",
///                 "conditions": [{"condition": 0, "n": 10, "mean": 2.2, "sd": 0.92, "median": 2,
///                                 "distribution": {"1": 2, "2": 5, "3": 2, "4": 1, "5": 0}}, ...]}],
///      "order_effects": [{"item": "clear_emotions",
///                         "positions": [{"position": 1, "n": 10, "mean": 2.3}, ...],
///                         "by_condition": [{"condition": 0, "positions": [{...}, ...]}, ...]}],
///      "tests": [{"item": "clear_emotions", "a": 0, "b": 1, "pairs": 10, "mean_a": 2.2,
///                 "mean_b": 2.7, "nonzero": 7, "w_plus": 6, "w_minus": 22, "statistic": 6,
///                 "z": null, "p_value": 0.22, "method": "exact"}],
///      "text_answers": [{"item": "random_emotions", "condition": 1, "participant": "P03",
///                        "session": 2, "text": "..."}]}
///
/// Example:
///
///     const auto r = grpo::study::compute_study_report("studies/pilot");
///     r.conditions[1].approval;           // 0.81
///     std::ofstream("study.html") << grpo::study::to_html(r);

#include <grpo/study/questionnaire.hpp>
#include <grpo/study/wilcoxon.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace grpo::study {

/// One condition (a model the participants meet) with its approval over the study.
struct StudyCondition {
  std::string name;
  std::optional<std::string> policy, adapters, state;  ///< as in study.json (absent or null: none)
  std::size_t sessions = 0;                     ///< session files found for it
  std::size_t turns = 0, answered = 0, approved = 0;
  std::optional<double> approval;               ///< approved / answered
};

/// One session of a participant, found or missing.
struct StudySession {
  int session = 0;    ///< 1-based position in the participant's order
  int condition = 0;  ///< order[session - 1]
  bool present = false;
  std::string label;  ///< "robot A", ... (from the file; blind_label(session - 1) when missing)
  std::optional<std::string> started, finished;
  std::size_t turns = 0, answered = 0, approved = 0;
  std::optional<double> approval;
  nlohmann::json answers = nlohmann::json::object();  ///< item id -> answer, as stored
};

struct StudyParticipant {
  std::string id;
  int sequence = 0;
  std::vector<int> order;
  std::vector<StudySession> sessions;  ///< one per condition, in the participant's order
  bool complete() const;               ///< every session present
};

/// Answers to one item under one condition.
struct ItemConditionStats {
  int condition = 0;
  std::size_t n = 0;  ///< answers (skipped ones left out)
  std::optional<double> mean, sd, median;
  /// Count of every scale value in scale order (likert5 "1".."5", and "agree", "neutral",
  /// "disagree"); empty for text items.
  std::vector<std::pair<std::string, std::size_t>> distribution;
};

struct ItemSummary {
  Item item;
  std::vector<ItemConditionStats> conditions;  ///< one per condition, in study.json's order
};

/// n and mean of a numeric item's answers at one position.
struct PositionStats {
  int position = 0;  ///< 1-based (session number)
  std::size_t n = 0;
  std::optional<double> mean;
};

/// Order effects of one numeric item: does the session's position change the answers?
struct OrderEffect {
  std::string item;
  std::vector<PositionStats> positions;                  ///< over all participants
  std::vector<std::vector<PositionStats>> by_condition;  ///< [condition][position - 1]
};

/// A paired test of one numeric item between two conditions.
struct PairedTest {
  std::string item;
  int a = 0, b = 1;       ///< conditions, a < b; x = answers under a, y = under b
  std::size_t pairs = 0;  ///< participants who answered the item in both sessions
  std::optional<double> mean_a, mean_b;  ///< over those participants
  WilcoxonResult result;
};

struct TextAnswer {
  std::string item;
  int condition = 0;
  std::string participant;
  int session = 0;
  std::string text;
};

/// Everything the study report shows; see the file comment.
struct StudyReport {
  std::string source;  ///< the study directory as given
  std::string name;
  std::vector<StudyCondition> conditions;
  Questionnaire questionnaire;
  std::string imbalance;  ///< from study.json
  std::vector<StudyParticipant> participants;
  std::size_t expected_sessions = 0, present_sessions = 0, complete_participants = 0;
  std::vector<ItemSummary> items;  ///< in questionnaire order, text items included
  std::vector<OrderEffect> order_effects;
  std::vector<PairedTest> tests;  ///< by item (questionnaire order), then pair
  std::vector<TextAnswer> text_answers;  ///< by condition, then participant order
};

/// Reads STUDY/study.json and every STUDY/ID/session-S.json and computes the report. Throws
/// std::runtime_error "PATH: ..." for a missing or malformed study.json and for a malformed session
/// file; missing session files are reported, not errors.
StudyReport compute_study_report(const std::string& study_dir);

/// The JSON text described in the file comment (indented, keys in the documented order).
std::string to_json(const StudyReport& report);
/// A Markdown summary: design, approval, per item tables, paired tests, order effects, text answers.
std::string to_markdown(const StudyReport& report);
/// A self-contained HTML page in the look of the online report (cards, tables, an SVG chart of the
/// mean per item and condition with error bars of one standard error). Every text taken from the
/// study (names, questions, answers) is HTML-escaped.
std::string to_html(const StudyReport& report);

}  // namespace grpo::study
