#pragma once
/// \file
/// The session report of an online run (torch-free): what the paper's Experiment 2 reports
/// (Tables 2-3, Figures 2-3), computed from the interaction log that `grpo online` writes
/// (docs/online.md, "Interaction log"; the figures are explained in docs/report.md).
///
/// Records read (every one an object with "type" and an integer "session"; other types are
/// ignored):
///
///     turn      id (string), emotion (string, the shown one), latency_ms (number); if present:
///               human (string), robot (string or null), truncated (bool)
///     feedback  id (string), approved (bool); if present: emotion (string, must be the turn's)
///     update    step (integer), kl, kl_max, loss, clip_frac, entropy, ms (numbers);
///               or discarded (true) with an optional reason (string)
///     tutor     id (string), truth (bool), answer ("yes", "no" or "silent"); if present:
///               accepted (strings), late_by (integer)   -- written by a simulated tutor
///     session, end
///
/// A turn is identified by (session, id); interactions are the turns in log order, numbered from 1.
/// feedback and tutor records may come anywhere in the log but must name a turn of it; a second
/// turn, feedback or tutor record for the same turn is an error. Approval always counts answered
/// turns only (a turn without feedback is "silent").
///
/// to_json() layout (version 1; ratios are numbers in [0, 1] or null when there is nothing to
/// divide by; interaction numbers are 1-based):
///
///     {"version": 1, "source": "out/state/log.jsonl",
///      "options": {"bin_size": 50, "window": 30, "target": 0.9},
///      "totals": {"interactions": 542, "answered": 542, "approved": 463, "rejected": 79,
///                 "silent": 0, "approval": 0.854, "sessions": 18, "truncated": 0},
///      "bins": [{"first": 1, "last": 50, "turns": 50, "answered": 50, "approved": 37,
///                "silent": 0, "approval": 0.74, "tutor_turns": 0, "true_approval": null}, ...],
///      "cumulative": [1.0, 0.5, ...],              // one per interaction
///      "rolling": [null, ..., 0.9, ...],           // one per interaction; null before `window` answers
///      "target": {"value": 0.9, "window": 30, "reached_at": 151, "stays_above_from": 180},
///      "sessions": [{"session": 1, "turns": 30, "answered": 30, "approved": 20, "approval": 0.667}, ...],
///      "first_session": {...} | null, "last_session": {...} | null,   // copies of sessions[...]
///      "emotions": [{"emotion": "Joy/Hope", "shown": 101, "answered": 101, "approved": 86,
///                    "approval": 0.851}, ...],     // most shown first, ties by name
///      "updates": {"count": 61, "discarded": 0, "mean_kl": 0.376, "max_kl": 0.923,
///                  "max_kl_max": 1.4, "mean_loss": 0.149, "mean_clip_frac": 0.743,
///                  "mean_entropy": 0.8,
///                  "steps": [{"session": 1, "step": 1, "kl": ..., "kl_max": ..., "loss": ...,
///                             "clip_frac": ..., "entropy": ..., "ms": ...}, ...],
///                  "discarded_steps": [{"session": 3, "step": 12, "reason": "..."}, ...]},
///      "latency": {"decision_ms": {"count": 542, "p50": ..., "p90": ..., "p99": ..., "max": ...},
///                  "update_ms": {...}},
///      "tutor": null | {"records": 240, "truthful": 200, "true_approval": 0.833, "answered": 230,
///                       "flipped": 12, "flip_rate": 0.052, "silent": 10, "silence_rate": 0.042},
///      "rejected_turns": [{"interaction": 17, "session": 1, "id": "t16", "emotion": "Joy/Hope",
///                          "human": "...", "robot": "..." | null}, ...],   // the last ones, oldest first
///      "questionnaires": [{"interaction": 50, "session": 2, "name": "...", "answers": {"clear_emotions": 4, ...}}, ...]}
///
/// Example:
///
///     const auto report = grpo::online::load_report("robot-state/log.jsonl");
///     report.totals.approval;        // 0.854
///     report.bins[3].approval;       // 0.90 (interactions 151-200)
///     std::ofstream("report.html") << grpo::online::to_html(report);

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace grpo::online {

/// How the report groups and smooths the interactions.
struct ReportOptions {
  int bin_size = 50;           ///< interactions per bin (the paper's Table 2: 50)
  int window = 30;             ///< answered interactions in the rolling window (Figure 2: 30)
  double target = 0.9;         ///< the approval the rolling window is checked against (in [0, 1])
  int rejected_examples = 10;  ///< how many of the last rejected turns the report quotes (0: none)
};

/// Whole-run counts.
struct ReportTotals {
  std::size_t interactions = 0;    ///< turns
  std::size_t answered = 0;        ///< turns with feedback
  std::size_t approved = 0;        ///< answered with yes
  std::size_t silent = 0;          ///< turns without feedback
  std::size_t sessions = 0;        ///< distinct session numbers in the log
  std::size_t truncated = 0;       ///< turns whose policy input was truncated
  std::optional<double> approval;  ///< approved / answered
};

/// One bin of consecutive interactions (Table 2).
struct ApprovalBin {
  std::size_t first = 0;                ///< first interaction (1-based)
  std::size_t last = 0;                 ///< last interaction (inclusive)
  std::size_t answered = 0;
  std::size_t approved = 0;
  std::optional<double> approval;       ///< approved / answered; none without answers
  std::size_t tutor_turns = 0;          ///< turns of the bin with a tutor record
  std::size_t truthful = 0;             ///< ... whose shown emotion the tutor accepted (truth)
  std::optional<double> true_approval;  ///< truthful / tutor_turns
  std::size_t turns() const { return last - first + 1; }
};

/// When the rolling approval reaches the target (Figure 2's "after about 150 interactions").
struct TargetCrossing {
  std::optional<std::size_t> reached_at;        ///< first interaction whose rolling approval >= target
  std::optional<std::size_t> stays_above_from;  ///< first interaction from which it never drops below again
};

/// Approval within one session (one `grpo online` run).
struct SessionApproval {
  std::int64_t session = 0;
  std::size_t turns = 0;
  std::size_t answered = 0;
  std::size_t approved = 0;
  std::optional<double> approval;
};

/// Approval of one shown emotion (Table 3).
struct EmotionApproval {
  std::string emotion;  ///< display name as logged
  std::size_t shown = 0;
  std::size_t answered = 0;
  std::size_t approved = 0;
  std::optional<double> approval;
};

/// One applied update (Figure 3).
struct UpdatePoint {
  std::int64_t session = 0;
  std::int64_t step = 0;  ///< the policy step after the update
  double kl = 0.0;        ///< mean KL to the reference over the batch
  double kl_max = 0.0;    ///< largest per-turn KL of the batch
  double loss = 0.0;
  double clip_frac = 0.0;
  double entropy = 0.0;
  double ms = 0.0;        ///< wall time of the update
  std::int64_t batch = 0;           ///< new answered turns (0 in logs before it was recorded)
  std::int64_t replayed = 0;        ///< earlier turns replayed beside them
  std::int64_t gradient_turns = 0;  ///< turns (new and replayed) whose rewards differed: the ones with a gradient
};

/// A discarded update (non-finite loss or weights).
struct DiscardedUpdate {
  std::int64_t session = 0;
  std::int64_t step = 0;  ///< the policy step it left unchanged (-1 when not logged)
  std::string reason;
};

/// Training stability over the run (the paper: 61 updates, mean KL 0.376, max 0.923, mean loss
/// 0.149, mean clip fraction 0.743). Means and maxima are over applied updates; none without.
struct UpdateSummary {
  std::size_t count = 0;  ///< applied updates
  std::size_t discarded = 0;
  std::optional<double> mean_kl, max_kl, max_kl_max, mean_loss, mean_clip_frac, mean_entropy;
  /// Over applied updates: new turns, replayed turns, and turns that carried a gradient (new and
  /// replayed); none when the log does not record them (logs before they were recorded).
  std::optional<std::int64_t> new_turns, replayed_turns, gradient_turns;
  std::vector<UpdatePoint> steps;
  std::vector<DiscardedUpdate> discarded_steps;
};

/// Nearest-rank percentiles (the smallest value with at least p% of the values at or below it).
struct LatencyStats {
  std::size_t count = 0;
  std::optional<double> p50, p90, p99, max;
};

/// The simulated tutor's ground truth (only when the log has tutor records).
struct TutorSummary {
  std::size_t records = 0;              ///< turns with a tutor record
  std::size_t truthful = 0;             ///< ... whose shown emotion was in the tutor's accepted set
  std::optional<double> true_approval;  ///< truthful / records
  std::size_t answered = 0;             ///< records whose answer was yes or no
  std::size_t flipped = 0;              ///< answered records whose answer disagrees with the truth
  std::optional<double> flip_rate;      ///< flipped / answered
  std::size_t silent = 0;               ///< records whose answer was "silent"
  std::optional<double> silence_rate;   ///< silent / records
};

/// A questionnaire the person filled in during an online run (`grpo online --questionnaire`): a
/// log record {"type": "questionnaire", "session", "name", "answers": {item id: value}}.
struct QuestionnaireRound {
  std::size_t interaction = 0;  ///< turns in the log before it
  std::int64_t session = 0;
  std::string name;
  nlohmann::json answers = nlohmann::json::object();
};

/// A rejected turn quoted in the report.
struct TurnQuote {
  std::size_t interaction = 0;  ///< 1-based
  std::int64_t session = 0;
  std::string id;
  std::string emotion;
  std::string human;
  std::optional<std::string> robot;
};

/// Where the turns of a session begin (the session separators of the approval chart).
struct SessionStart {
  std::size_t interaction = 0;  ///< 1-based
  std::int64_t session = 0;
};

/// Everything the report shows; see the file comment for the JSON form.
struct Report {
  ReportOptions options;
  std::string source;  ///< the log's path (load_report), or empty
  ReportTotals totals;
  std::vector<ApprovalBin> bins;
  std::vector<std::optional<double>> cumulative;  ///< approval after each interaction; none before an answer
  std::vector<std::optional<double>> rolling;     ///< approval of the last `window` answers; none before `window`
  TargetCrossing target;
  std::vector<SessionApproval> sessions;          ///< in order of first appearance
  std::optional<SessionApproval> first_session;   ///< the first session with an answer
  std::optional<SessionApproval> last_session;    ///< the last session with an answer
  std::vector<EmotionApproval> emotions;          ///< most shown first, ties by name
  UpdateSummary updates;
  LatencyStats decision_latency;                  ///< turn.latency_ms
  LatencyStats update_latency;                    ///< ms of applied updates
  std::optional<TutorSummary> tutor;              ///< only with tutor records
  std::vector<TurnQuote> rejected;                ///< the last rejected turns, oldest first
  std::vector<QuestionnaireRound> questionnaires; ///< in log order (JSON key "questionnaires")
  std::vector<SessionStart> session_starts;       ///< where the turns of each session begin
};

/// Computes the report from the log's records (read_log()). Throws std::invalid_argument for
/// options out of range, and std::runtime_error "record N: ..." (1-based) for a malformed record
/// (not an object, a missing field, a wrong type, a duplicate, a feedback or tutor record for a
/// turn the log does not have).
Report compute_report(const std::vector<nlohmann::json>& records, const ReportOptions& options = {});

/// Reads a log as read_log() does (blank lines skipped, a torn last line ignored) and computes its
/// report, with errors "PATH:LINE: ..."; a missing file is an error. Sets Report::source to `path`.
Report load_report(const std::string& path, const ReportOptions& options = {});

/// The JSON text described in the file comment (indented, keys in the documented order).
std::string to_json(const Report& report);
/// A Markdown summary: totals, the bins table, the target crossing, sessions, emotions, updates,
/// latency, the tutor's truth.
std::string to_markdown(const Report& report);
/// A self-contained HTML page (inline CSS and SVG, no script, nothing fetched) with tables and
/// charts; with `baseline`, its rolling approval is drawn dashed in the approval chart. Every text
/// taken from the log is HTML-escaped.
std::string to_html(const Report& report, const Report* baseline = nullptr);

}  // namespace grpo::online
