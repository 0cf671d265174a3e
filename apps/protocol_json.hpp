#pragma once
// The JSON of the online protocol's replies and events (docs/protocol.md), shared by `grpo online`
// (stdin/stdout) and `grpo serve` (ZeroMQ).

#include <grpo/online/emotion_manager.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

namespace grpo::apps {

using nlohmann::json;

inline json decision_json(const online::Decision& d) {
  json probs = json::object();
  for (std::size_t k = 0; k < d.labels.size(); ++k) probs[d.labels[k]] = d.probs[k];
  json j = {{"type", "decision"}, {"id", d.id}, {"emotion", d.emotion}, {"candidates", d.candidates},
            {"shown", d.shown}, {"probs", probs}, {"policy_step", d.policy_step}, {"truncated", d.truncated},
            {"latency_ms", d.latency_ms}};
  if (d.pass_turns > 1) j["batch"] = d.pass_turns;  // turns that shared its pass through the frozen layers
  return j;
}

inline json update_json(const online::UpdateReport& r) {
  json j = {{"type", "update"}, {"step", r.step}, {"turns", r.turns}, {"batch", r.batch}, {"loss", r.loss},
            {"kl", r.kl}, {"kl_max", r.kl_max}, {"clip_frac", r.clip_frac}, {"entropy", r.entropy},
            {"zero_std_frac", r.zero_std_frac}, {"grad_norm", r.grad_norm}, {"reward_mean", r.reward_mean},
            {"replayed", r.replayed}, {"gradient_turns", r.gradient_turns}, {"ms", r.ms}};
  if (r.discarded) j["discarded"] = true;
  if (!r.error.empty()) j["error"] = r.error;
  return j;
}

inline json counts_json(const online::Counts& c) {
  return {{"turns", c.turns}, {"answered", c.answered}, {"approved", c.approved}, {"approval", c.approval()}};
}

inline json stats_json(const online::Stats& s, const char* type) {
  return {{"type", type},           {"session", s.session},           {"this_session", counts_json(s.this_session)},
          {"all_sessions", counts_json(s.all_sessions)}, {"updates", s.updates}, {"applied_turns", s.applied_turns},
          {"buffered", s.buffered}, {"pending", s.pending},           {"kl", s.last_kl},
          {"update_running", s.update_running}, {"log_syncs", s.log_syncs}};
}

// libtorch's messages carry a stack trace after the first line.
inline std::string first_line(const char* what) {
  std::string s = what;
  const auto nl = s.find('\n');
  return nl == std::string::npos ? s : s.substr(0, nl);
}

inline json error_json(const std::string& id, std::int64_t line, const std::string& code, const std::string& message) {
  json j = {{"type", "error"}, {"line", line}, {"code", code}, {"message", message}};
  if (!id.empty()) j["id"] = id;
  return j;
}

inline json ack_json(const online::FeedbackResult& r) {
  return {{"type", "ack"}, {"id", r.id}, {"approved", r.approved}, {"rewards", r.rewards},
          {"buffered", r.buffered}, {"update_started", r.update_started}};
}

}  // namespace grpo::apps
