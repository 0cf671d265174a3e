#pragma once
/// \file
/// The interaction log's records as typed values (torch-free): what grpo::online::EmotionManager
/// writes into STATE/log.jsonl, what reopening a state and `grpo report` read back. Each record has
/// one JSON form, a line of the log:
///
///     {"v":2,"type":"session","session":3,"policy":"models/default/policy","fingerprint":"9f..","checkpoint":7,
///      "policy_step":12,"rebuilt_turns":0,"no_update":false}
///     {"v":2,"type":"turn","session":3,"id":"s3-t1","seq":96,"human":"Look, a rainbow!","robot":null,
///      "text":"HUMAN: Look, a rainbow! ROBOT:","candidates":["Joy/Hope","Interest/Desire"],"candidate_ids":[0,1],
///      "shown":0,"emotion":"Joy/Hope","logp":[-0.4,-1.6,...],"policy_step":12,"truncated":false,"latency_ms":31.2}
///     {"v":2,"type":"feedback","session":3,"id":"s3-t1","approved":true,"emotion":"Joy/Hope","rewards":[3,2]}
///     {"v":2,"type":"update","session":3,"step":13,"turns":104,"batch":8,"turn_keys":["s3/s3-t1",...],"loss":-0.8,
///      "kl":0.01,"kl_max":0.05,"clip_frac":0.0,"entropy":1.2,"zero_std_frac":0.0,"grad_norm":0.7,"reward_mean":1.9,
///      "replayed":32,"gradient_turns":40,"ms":1400.5,"checkpoint_error":""}
///     {"v":2,"type":"update","session":3,"discarded":true,"reason":"the loss is not finite (nan)","step":13,
///      "turn_keys":[...],"ms":12.0}
///     {"v":2,"type":"end","session":3,"turns":20,"answered":19,"approved":14,"updates":2,"buffered":3,"checkpoint_error":""}
///     {"v":2,"type":"tutor","session":3,"id":"s3-t1","accepted":["Joy/Hope"],"truth":true,"answer":"yes",
///      "flipped":false,"late_by":0,"record":"synth-17"}
///     {"v":2,"type":"questionnaire","session":3,"name":"godspeed","answers":{"likeable":4}}
///
/// Versions: "v" is kLogFormatVersion in every record written since it was added; a record without
/// it is version 1 (the same fields, logs written before the version existed) and reads the same.
/// A version above kLogFormatVersion is refused (a newer grpo wrote it). Reading is strict where a
/// reader relies on a field and lenient where old logs may lack one: `session`, and per type the
/// fields marked "required" below, must be present; every field that is present must have its type.
/// Records of other types (another tool's, or added later) are not log records: parse_log_record
/// returns nullopt and readers skip them.

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace grpo::online {

/// The version every record written now carries as "v".
inline constexpr int kLogFormatVersion = 2;

/// A manager opened the state (its first record of a session).
struct SessionRecord {
  std::int64_t session = 0;  ///< required
  std::string policy, fingerprint;
  std::int64_t checkpoint = 0, policy_step = 0, rebuilt_turns = 0;
  bool no_update = false;
};

/// A decided turn. Required: id, emotion, latency_ms; an update rebuilt from the log also needs
/// text, candidate_ids, shown and logp.
struct TurnRecord {
  std::int64_t session = 0;
  std::string id;
  std::optional<std::int64_t> seq;    ///< the turn's number across sessions
  std::string human;
  std::optional<std::string> robot;   ///< null: no reply
  std::string text;                   ///< the policy's input
  std::vector<std::string> candidates;
  std::vector<std::int64_t> candidate_ids;
  int shown = 0;                      ///< index into candidates
  std::string emotion;                ///< the shown candidate's name
  std::vector<double> logp;           ///< the sampling distribution, every class (log)
  std::int64_t policy_step = 0;
  bool truncated = false;
  double latency_ms = 0;
  std::int64_t batch = 1;             ///< turns that shared its pass ("batch", written when > 1)
  bool no_update = false;             ///< an evaluation's: never learned from
};

/// A person's answer about a turn's shown emotion. Required: id, approved.
struct FeedbackRecord {
  std::int64_t session = 0;
  std::string id;
  bool approved = false;
  std::optional<std::string> emotion;  ///< the shown emotion (checked against the turn's by readers)
  std::vector<double> rewards;         ///< one per candidate
  bool no_update = false;
};

/// One update, applied or discarded. Required when applied: step, loss, kl, kl_max, clip_frac,
/// entropy, ms.
struct UpdateRecord {
  std::int64_t session = 0;
  bool discarded = false;
  std::string reason;                 ///< why it was discarded
  std::int64_t step = -1;             ///< the policy step after it (discarded: the step it left; -1 when absent)
  std::int64_t turns = 0;             ///< turns applied so far
  std::int64_t batch = 0;             ///< new turns in it (0 when absent)
  std::vector<std::string> turn_keys; ///< its new turns ("s3/ID")
  double loss = 0, kl = 0, kl_max = 0, clip_frac = 0, entropy = 0, zero_std_frac = 0, grad_norm = 0, reward_mean = 0;
  std::int64_t replayed = 0;
  std::optional<std::int64_t> gradient_turns;  ///< turns that carried a gradient (absent in old logs)
  double ms = 0;
  std::string checkpoint_error;       ///< "" when its checkpoint was written
};

/// A manager finished its session.
struct EndRecord {
  std::int64_t session = 0;
  std::int64_t turns = 0, answered = 0, approved = 0, updates = 0, buffered = 0;
  std::string checkpoint_error;
};

/// What a simulated tutor made of a turn (grpo simulate). Required: id, truth, answer.
struct TutorRecord {
  std::int64_t session = 0;
  std::string id;
  std::vector<std::string> accepted;  ///< the emotions it accepts for the turn
  bool truth = false;                 ///< whether the shown emotion was one of them
  std::string answer;                 ///< "yes", "no" or "silent"
  bool flipped = false;               ///< the answer contradicts the truth (noise)
  std::int64_t late_by = 0;           ///< turns after its own that the answer came
  std::string record;                 ///< the data set record played
};

/// A questionnaire's answers at a point of the dialogue (grpo online --questionnaire). Required:
/// answers (an object).
struct QuestionnaireRecord {
  std::int64_t session = 0;
  std::string name;
  nlohmann::json answers = nlohmann::json::object();
};

using LogRecord = std::variant<SessionRecord, TurnRecord, FeedbackRecord, UpdateRecord, EndRecord, TutorRecord,
                               QuestionnaireRecord>;

/// The record's "type": "session", "turn", "feedback", "update", "end", "tutor", "questionnaire".
const char* log_record_type(const LogRecord& record);

/// The record as one log line's object, with "v" = kLogFormatVersion.
nlohmann::json to_json(const LogRecord& record);

/// Reads one record of a log. nullopt for a JSON object of another type; throws std::runtime_error
/// "WHERE (TYPE): ..." in one line for a log record with a field missing or mistyped, "WHERE: ..."
/// for an object without a string "type" or of a newer version. `where` names it ("PATH:12").
std::optional<LogRecord> parse_log_record(const nlohmann::json& record, const std::string& where);

}  // namespace grpo::online
