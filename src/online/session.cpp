#include "grpo/online/session.hpp"

#include "detail/text_util.hpp"

#include <stdexcept>

namespace grpo::online {

using nlohmann::json;
using grpo::detail::first_line;

json ready_event(EmotionManager& manager) {
  const auto& report = manager.open_report();
  return {{"type", "ready"},
          {"protocol", kProtocolVersion},
          {"session", report.session},
          {"labels", manager.labels()},
          {"policy_step", manager.stats().updates},
          {"checkpoint", report.checkpoint},
          {"rebuilt_turns", report.rebuilt_turns},
          {"notes", report.notes}};
}

json probabilities_json(const Decision& d) {
  json probs = json::object();
  for (std::size_t k = 0; k < d.labels.size(); ++k) probs[d.labels[k]] = d.probs[k];
  return probs;
}

json decision_reply(const Decision& d) {
  json j = {{"type", "decision"}, {"id", d.id}, {"emotion", d.emotion}, {"candidates", d.candidates},
            {"shown", d.shown}, {"probs", probabilities_json(d)}, {"policy_step", d.policy_step},
            {"truncated", d.truncated}, {"latency_ms", d.latency_ms}};
  if (d.pass_turns > 1) j["batch"] = d.pass_turns;  // turns that shared its pass through the frozen layers
  return j;
}

json ack_reply(const FeedbackResult& r) {
  return {{"type", "ack"}, {"id", r.id}, {"approved", r.approved}, {"rewards", r.rewards},
          {"buffered", r.buffered}, {"update_started", r.update_started}};
}

json save_reply(EmotionManager& manager) {
  return {{"type", "ack"}, {"saved", !manager.options().no_update}, {"updates", manager.stats().updates}};
}

namespace {
json counts_json(const Counts& c) {
  return {{"turns", c.turns}, {"answered", c.answered}, {"approved", c.approved}, {"approval", c.approval()}};
}
}  // namespace

json stats_reply(const Stats& s, const std::string& type) {
  return {{"type", type},
          {"session", s.session},
          {"this_session", counts_json(s.this_session)},
          {"all_sessions", counts_json(s.all_sessions)},
          {"updates", s.updates},
          {"applied_turns", s.applied_turns},
          {"buffered", s.buffered},
          {"pending", s.pending},
          {"kl", s.last_kl},
          {"update_running", s.update_running},
          {"log_syncs", s.log_syncs}};
}

json update_event(const UpdateReport& r) {
  json j = {{"type", "update"}, {"step", r.step}, {"turns", r.turns}, {"batch", r.batch}, {"loss", r.loss},
            {"kl", r.kl}, {"kl_max", r.kl_max}, {"clip_frac", r.clip_frac}, {"entropy", r.entropy},
            {"zero_std_frac", r.zero_std_frac}, {"grad_norm", r.grad_norm}, {"reward_mean", r.reward_mean},
            {"replayed", r.replayed}, {"gradient_turns", r.gradient_turns}, {"ms", r.ms}};
  if (r.discarded) j["discarded"] = true;
  if (!r.error.empty()) j["error"] = r.error;
  return j;
}

json error_reply(const std::string& id, std::int64_t line, const std::string& code, const std::string& message) {
  json j = {{"type", "error"}, {"code", code}, {"message", message}};
  if (line > 0) j["line"] = line;
  if (!id.empty()) j["id"] = id;
  return j;
}

json error_reply_for(const std::exception& e, const std::string& id, std::int64_t line) {
  if (const auto* p = dynamic_cast<const ProtocolError*>(&e)) return error_reply(p->id(), line, "bad_request", p->what());
  if (const auto* o = dynamic_cast<const OnlineError*>(&e)) return error_reply(id, line, o->code(), o->what());
  return error_reply(id, line, "internal", first_line(e.what()));
}

json ProtocolSession::serve_line(const std::string& line, std::int64_t line_no) {
  NumberedRequest r;
  r.line = line_no;
  try {
    r.request = parse_request(line);
  } catch (const std::exception& e) {
    return error_reply_for(e, "", line_no);
  }
  return serve(r);
}

json ProtocolSession::serve(const NumberedRequest& r) {
  const auto& req = r.request;
  try {
    switch (req.type) {
      case RequestType::kTurn:
        return decision_reply(
            manager_.decide(req.human, req.has_robot ? std::optional<std::string>(req.robot) : std::nullopt, req.id));
      case RequestType::kFeedback:
        return answer({r}).front();
      case RequestType::kSave: {
        manager_.save();
        auto j = save_reply(manager_);
        if (!req.id.empty()) j["id"] = req.id;
        return j;
      }
      case RequestType::kStats: {
        auto j = stats_reply(manager_.stats());
        if (!req.id.empty()) j["id"] = req.id;
        return j;
      }
    }
    throw std::logic_error("a request type without a reply");
  } catch (const std::exception& e) {
    return error_reply_for(e, req.id, r.line);
  }
}

std::vector<json> ProtocolSession::answer(const std::vector<NumberedRequest>& answers) {
  std::vector<Answer> inputs;
  for (const auto& a : answers) inputs.push_back({a.request.id, a.request.approved});
  std::vector<json> out;
  std::vector<FeedbackOutcome> outcomes;
  try {
    outcomes = manager_.feedback_batch(inputs);
  } catch (const std::exception& e) {  // the log failed: none of them is acknowledged
    for (const auto& a : answers) out.push_back(error_reply(a.request.id, a.line, "internal", first_line(e.what())));
    return out;
  }
  for (std::size_t i = 0; i < answers.size(); ++i) {
    if (const auto* r = std::get_if<FeedbackResult>(&outcomes[i])) {
      out.push_back(ack_reply(*r));
    } else {
      const auto& e = std::get<OnlineError>(outcomes[i]);
      out.push_back(error_reply(answers[i].request.id, answers[i].line, e.code(), e.what()));
    }
  }
  return out;
}

}  // namespace grpo::online
