#include "grpo/study/blind_session.hpp"

#include "detail/text_util.hpp"
#include "grpo/online/protocol.hpp"
#include "grpo/online/session.hpp"

#include <stdexcept>
#include <utility>

namespace grpo::study {
namespace {

using nlohmann::json;

json error_line(std::int64_t line, const std::string& id, const std::string& code, const std::string& message) {
  json j = {{"type", "error"}, {"line", line}, {"code", code}, {"message", message}};
  if (!id.empty()) j["id"] = id;
  return j;
}

}  // namespace

BlindSession::BlindSession(online::EmotionManager& manager, const Questionnaire& questionnaire, BlindSessionOptions options)
    : manager_(manager), questionnaire_(questionnaire), options_(std::move(options)), started_(std::chrono::steady_clock::now()) {}

json BlindSession::opening() const {
  return {{"type", "session"}, {"session", options_.session}, {"of", options_.sessions}, {"label", options_.label},
          {"first_utterances", options_.first_utterances}, {"labels", manager_.labels()}};
}

std::vector<json> BlindSession::serve_line(const std::string& line, std::int64_t line_no) {
  if (detail::trim(line).empty() || phase_ == Phase::kDone) return {};
  if (phase_ == Phase::kQuestionnaire) return {take_answers(line, line_no)};
  const auto j = json::parse(line, nullptr, false);
  if (j.is_object() && j.contains("type") && j.at("type") == "end") {
    phase_ = Phase::kQuestionnaire;
    return {questionnaire_message()};
  }
  return {talk(line, line_no)};
}

json BlindSession::talk(const std::string& line, std::int64_t line_no) {
  std::string id;
  try {
    const auto req = online::parse_request(line);
    id = req.id;
    switch (req.type) {
      case online::RequestType::kTurn: {
        const auto d = turn(req.human, req.has_robot ? std::optional<std::string>(req.robot) : std::nullopt, req.id);
        // Blinded: nothing that tells the condition apart (no candidates, policy step).
        return {{"type", "decision"}, {"id", d.id}, {"label", options_.label}, {"emotion", d.emotion},
                {"probs", online::probabilities_json(d)}, {"latency_ms", d.latency_ms}};
      }
      case online::RequestType::kFeedback: {
        const auto f = answer(req.id, req.approved);
        return {{"type", "ack"}, {"id", f.id}, {"approved", f.approved}};
      }
      case online::RequestType::kStats: {
        json s = {{"type", "stats"}, {"session", options_.session}, {"label", options_.label}, {"turns", tally_.turns},
                  {"answered", tally_.answered}, {"approved", tally_.approved}};
        if (!req.id.empty()) s["id"] = req.id;
        return s;
      }
      default:
        return error_line(line_no, id, "bad_request", "a study session takes turn, feedback, stats and end");
    }
  } catch (const online::ProtocolError& e) {
    return error_line(line_no, e.id(), "bad_request", e.what());
  } catch (const online::OnlineError& e) {
    return error_line(line_no, id, e.code(), e.what());
  }
}

std::optional<online::OnlineError> BlindSession::limit_reached() const {
  const double minutes = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count() / 60;
  if (options_.max_minutes > 0 && minutes >= options_.max_minutes)
    return online::OnlineError("time_up", "this session's " + std::to_string(options_.max_minutes) +
                                              " minutes are over; send {\"type\": \"end\"}");
  if (options_.max_turns > 0 && tally_.turns >= options_.max_turns)
    return online::OnlineError("session_full", "this session has its " + std::to_string(options_.max_turns) +
                                                   " turns; send {\"type\": \"end\"}");
  return std::nullopt;
}

online::Decision BlindSession::turn(const std::string& human, const std::optional<std::string>& robot, const std::string& id) {
  if (auto limit = limit_reached()) throw *limit;
  auto d = manager_.decide(human, robot, id);
  ++tally_.turns;
  tally_.utterances.push_back(online::trim_text(human));
  return d;
}

online::FeedbackResult BlindSession::answer(const std::string& id, bool approved) {
  auto f = manager_.feedback(id, approved);
  ++tally_.answered;
  tally_.approved += approved;
  return f;
}

void BlindSession::finish_with(json answers) {
  tally_.answers = std::move(answers);
  phase_ = Phase::kDone;
}

json BlindSession::questionnaire_message() const {
  json items = json::array();
  for (const auto& item : questionnaire_.items()) {
    json it = {{"id", item.id}, {"text", item.text}, {"scale", scale_name(item.scale)}};
    if (!item.anchors.empty()) it["anchors"] = item.anchors;
    items.push_back(it);
  }
  return {{"type", "questionnaire"}, {"session", options_.session}, {"label", options_.label}, {"items", items}};
}

json BlindSession::take_answers(const std::string& line, std::int64_t line_no) {
  const auto j = json::parse(line, nullptr, false);
  if (!j.is_object() || j.value("type", "") != "answers" || !j.contains("answers") || !j.at("answers").is_object())
    return error_line(line_no, "", "bad_request", "expected {\"type\": \"answers\", \"answers\": {item id: answer}}");
  try {
    for (const auto& kv : j.at("answers").items()) {
      const auto* item = questionnaire_.find(kv.key());
      if (item == nullptr) throw std::invalid_argument("no item \"" + kv.key() + "\" in the questionnaire");
      check_answer(*item, kv.value());
    }
  } catch (const std::invalid_argument& e) {
    return error_line(line_no, "", "bad_answer", e.what());
  }
  finish_with(j.at("answers"));
  return {{"type", "ack"}, {"session", options_.session}, {"saved", true}};
}

}  // namespace grpo::study
