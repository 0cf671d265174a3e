#include "grpo/online/log_records.hpp"

#include "io/json_fields.hpp"

#include <iterator>
#include <stdexcept>
#include <type_traits>
#include <utility>

namespace grpo::online {
namespace {

using json = nlohmann::json;

// Each record's messages name it: "WHERE (TYPE): ...".
using Fields = io::JsonFields;

// Each record's own fields, read in the order its messages should name them ("v", "type" and
// "session", every record's, are parse_log_record's and to_json's).
SessionRecord read_session(const Fields& f, std::int64_t session) {
  SessionRecord r;
  r.session = session;
  r.policy = f.opt_string("policy");
  r.fingerprint = f.opt_string("fingerprint");
  r.checkpoint = f.opt_integer("checkpoint");
  r.policy_step = f.opt_integer("policy_step");
  r.rebuilt_turns = f.opt_integer("rebuilt_turns");
  r.no_update = f.opt_boolean("no_update");
  return r;
}

TurnRecord read_turn(const Fields& f, std::int64_t session) {
  TurnRecord r;
  r.session = session;
  r.id = f.string("id");
  r.emotion = f.string("emotion");
  r.latency_ms = f.number("latency_ms");
  r.human = f.opt_string("human");
  r.robot = f.maybe_string("robot");
  r.truncated = f.opt_boolean("truncated");
  r.seq = f.maybe_integer("seq");
  r.text = f.opt_string("text");
  r.candidates = f.opt_strings("candidates");
  r.candidate_ids = f.opt_integers("candidate_ids");
  r.shown = static_cast<int>(f.opt_integer("shown"));
  r.logp = f.opt_numbers("logp");
  r.policy_step = f.opt_integer("policy_step");
  r.batch = f.opt_integer("batch", 1);
  r.no_update = f.opt_boolean("no_update");
  return r;
}

FeedbackRecord read_feedback(const Fields& f, std::int64_t session) {
  FeedbackRecord r;
  r.session = session;
  r.id = f.string("id");
  r.approved = f.boolean("approved");
  r.emotion = f.maybe_string("emotion");
  r.rewards = f.opt_numbers("rewards");
  r.no_update = f.opt_boolean("no_update");
  return r;
}

UpdateRecord read_update(const Fields& f, std::int64_t session) {
  UpdateRecord r;
  r.session = session;
  r.discarded = f.opt_boolean("discarded");
  r.turn_keys = f.opt_strings("turn_keys");
  if (r.discarded) {
    r.step = f.opt_integer("step", -1);
    r.reason = f.opt_string("reason");
    r.ms = f.opt_number("ms");
    return r;
  }
  r.step = f.integer("step");
  r.kl = f.number("kl");
  r.kl_max = f.number("kl_max");
  r.loss = f.number("loss");
  r.clip_frac = f.number("clip_frac");
  r.entropy = f.number("entropy");
  r.ms = f.number("ms");
  r.batch = f.opt_integer("batch");
  r.replayed = f.opt_integer("replayed");
  r.gradient_turns = f.maybe_integer("gradient_turns");
  r.turns = f.opt_integer("turns");
  r.zero_std_frac = f.opt_number("zero_std_frac");
  r.grad_norm = f.opt_number("grad_norm");
  r.reward_mean = f.opt_number("reward_mean");
  r.checkpoint_error = f.opt_string("checkpoint_error");
  return r;
}

EndRecord read_end(const Fields& f, std::int64_t session) {
  EndRecord r;
  r.session = session;
  r.turns = f.opt_integer("turns");
  r.answered = f.opt_integer("answered");
  r.approved = f.opt_integer("approved");
  r.updates = f.opt_integer("updates");
  r.buffered = f.opt_integer("buffered");
  r.checkpoint_error = f.opt_string("checkpoint_error");
  return r;
}

TutorRecord read_tutor(const Fields& f, std::int64_t session) {
  TutorRecord r;
  r.session = session;
  r.id = f.string("id");
  r.truth = f.boolean("truth");
  r.answer = f.string("answer");
  if (r.answer != "yes" && r.answer != "no" && r.answer != "silent")
    f.fail("\"answer\" must be \"yes\", \"no\" or \"silent\", got \"" + r.answer + "\"");
  r.accepted = f.opt_strings("accepted");
  r.late_by = f.opt_integer("late_by");
  r.flipped = f.opt_boolean("flipped");
  r.record = f.opt_string("record");
  return r;
}

QuestionnaireRecord read_questionnaire(const Fields& f, std::int64_t session) {
  QuestionnaireRecord r;
  r.session = session;
  r.name = f.opt_string("name");
  const auto& answers = f.need("answers");
  if (!answers.is_object()) f.fail("\"answers\" must be an object");
  r.answers = answers;
  return r;
}

json to_json_of(const SessionRecord& r) {
  return {{"policy", r.policy}, {"fingerprint", r.fingerprint}, {"checkpoint", r.checkpoint},
          {"policy_step", r.policy_step}, {"rebuilt_turns", r.rebuilt_turns}, {"no_update", r.no_update}};
}

json to_json_of(const TurnRecord& r) {
  json j = {{"id", r.id}, {"human", r.human}, {"robot", r.robot ? json(*r.robot) : json(nullptr)}, {"text", r.text},
            {"candidates", r.candidates}, {"candidate_ids", r.candidate_ids}, {"shown", r.shown},
            {"emotion", r.emotion}, {"logp", r.logp}, {"policy_step", r.policy_step}, {"truncated", r.truncated},
            {"latency_ms", r.latency_ms}};
  if (r.seq) j["seq"] = *r.seq;
  if (r.batch > 1) j["batch"] = r.batch;
  if (r.no_update) j["no_update"] = true;
  return j;
}

json to_json_of(const FeedbackRecord& r) {
  json j = {{"id", r.id}, {"approved", r.approved}, {"rewards", r.rewards}};
  if (r.emotion) j["emotion"] = *r.emotion;
  if (r.no_update) j["no_update"] = true;
  return j;
}

json to_json_of(const UpdateRecord& r) {
  if (r.discarded)
    return {{"discarded", true}, {"reason", r.reason}, {"step", r.step}, {"turn_keys", r.turn_keys}, {"ms", r.ms}};
  json j = {{"step", r.step}, {"turns", r.turns}, {"batch", r.batch}, {"turn_keys", r.turn_keys}, {"loss", r.loss},
            {"kl", r.kl}, {"kl_max", r.kl_max}, {"clip_frac", r.clip_frac}, {"entropy", r.entropy},
            {"zero_std_frac", r.zero_std_frac}, {"grad_norm", r.grad_norm}, {"reward_mean", r.reward_mean},
            {"replayed", r.replayed}, {"ms", r.ms}, {"checkpoint_error", r.checkpoint_error}};
  if (r.gradient_turns) j["gradient_turns"] = *r.gradient_turns;
  return j;
}

json to_json_of(const EndRecord& r) {
  return {{"turns", r.turns}, {"answered", r.answered}, {"approved", r.approved}, {"updates", r.updates},
          {"buffered", r.buffered}, {"checkpoint_error", r.checkpoint_error}};
}

json to_json_of(const TutorRecord& r) {
  return {{"id", r.id}, {"accepted", r.accepted}, {"truth", r.truth}, {"answer", r.answer}, {"flipped", r.flipped},
          {"late_by", r.late_by}, {"record", r.record}};
}

json to_json_of(const QuestionnaireRecord& r) {
  return {{"name", r.name}, {"answers", r.answers}};
}

// The variant's types in its order: their "type" names and their readers.
constexpr const char* kTypes[] = {"session", "turn", "feedback", "update", "end", "tutor", "questionnaire"};
using Reader = LogRecord (*)(const Fields&, std::int64_t);
constexpr Reader kReaders[] = {
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_session(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_turn(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_feedback(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_update(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_end(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_tutor(f, s); },
    [](const Fields& f, std::int64_t s) -> LogRecord { return read_questionnaire(f, s); },
};
static_assert(std::size(kTypes) == std::variant_size_v<LogRecord> && std::size(kReaders) == std::size(kTypes));

}  // namespace

const char* log_record_type(const LogRecord& record) { return kTypes[record.index()]; }

json to_json(const LogRecord& record) {
  auto j = std::visit([](const auto& r) { return to_json_of(r); }, record);
  j["v"] = kLogFormatVersion;
  j["type"] = log_record_type(record);
  j["session"] = std::visit([](const auto& r) { return r.session; }, record);
  return j;
}

std::optional<LogRecord> parse_log_record(const json& r, const std::string& where) {
  if (!r.is_object()) throw std::runtime_error(where + ": not a JSON object");
  const auto type_it = r.find("type");
  if (type_it == r.end()) throw std::runtime_error(where + ": missing \"type\"");
  if (!type_it->is_string()) throw std::runtime_error(where + ": \"type\" must be a string, got " + type_it->type_name());
  const auto type = type_it->get<std::string>();
  for (std::size_t i = 0; i < std::size(kTypes); ++i) {
    if (type != kTypes[i]) continue;
    const Fields f(r, where + " (" + type + ")");
    const auto version = f.opt_integer("v", 1);
    if (version < 1 || version > kLogFormatVersion)
      f.fail("log format version " + std::to_string(version) + " (this grpo reads 1 to " +
             std::to_string(kLogFormatVersion) + ")");
    return kReaders[i](f, f.integer("session"));
  }
  return std::nullopt;  // another tool's record, or a type added later
}

}  // namespace grpo::online
