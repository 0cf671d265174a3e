#pragma once
// What flows through the robot pipeline: one event per turn (or per answer), each stage filling in
// its part; the last stage writes it to the per-turn log record.

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/session.hpp>
#include <grpo/robot/behavior.hpp>
#include <grpo/robot/executor.hpp>

#include <nlohmann/json.hpp>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace grpo::robot_app {

using Clock = std::chrono::steady_clock;

inline double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct TurnEvent {
  enum class Kind { kTurn, kFeedback };
  Kind kind = Kind::kTurn;
  std::string id;                      // the turn's id (the emotion manager's); feedback: "" = the last turn
  Clock::time_point committed_at = Clock::now();

  // input
  std::vector<std::string> words;      // as recognised / typed, in order (revoked ones gone)
  std::string utterance;
  std::string input;                   // "stdin" or "retico"

  // reply
  std::string reply, reply_error;
  double reply_ms = 0;

  // emotion
  std::optional<online::Decision> decision;
  std::string decision_error;

  // behaviour
  robot::Behavior behavior;
  std::string behavior_source;         // synthesized | gred | fallback
  std::string gred_text;               // what the GRED model gave, before parsing
  std::vector<std::string> behavior_notes;

  // robot
  std::vector<robot::TimedAction> executed;
  std::string executor_error;

  // feedback
  bool approved = false;
  std::string feedback_via;            // keyboard | spoken | zmq
  std::string feedback_text;           // what was said or typed
  std::optional<online::FeedbackResult> feedback;
  std::string feedback_error;

  double total_ms = 0;                 // from the utterance's commit to the end of execution
};

// A reply of the protocol (grpo/online/session.hpp) without what the turn record says itself.
inline nlohmann::json without_type_and_id(nlohmann::json reply) {
  reply.erase("type");
  reply.erase("id");
  return reply;
}

inline nlohmann::json executed_json(const std::vector<robot::TimedAction>& t) {
  auto a = nlohmann::json::array();
  for (const auto& s : t)
    a.push_back({{"start", s.start}, {"duration", s.duration}, {"action", robot::action_name(s.action.kind)},
                 {"token", robot::to_string(s.action)}, {"description", s.description}});
  return a;
}

// The per-turn log record: every stage's output. `answer` is the event that answered it, if any.
inline nlohmann::json turn_record(const TurnEvent& t, const TurnEvent* answer) {
  nlohmann::json j = {{"type", "robot_turn"}, {"id", t.id}, {"input", t.input}, {"words", t.words},
                      {"utterance", t.utterance}, {"reply", t.reply}};
  if (!t.reply_error.empty()) j["reply_error"] = t.reply_error;
  j["reply_ms"] = t.reply_ms;
  j["decision"] = t.decision ? without_type_and_id(online::decision_reply(*t.decision)) : nlohmann::json(nullptr);
  if (!t.decision_error.empty()) j["decision_error"] = t.decision_error;
  j["behavior"] = t.decision ? nlohmann::json(robot::to_string(t.behavior)) : nlohmann::json(nullptr);
  j["behavior_source"] = t.behavior_source;
  if (!t.gred_text.empty()) j["gred_text"] = t.gred_text;
  j["behavior_notes"] = t.behavior_notes;
  j["executed"] = executed_json(t.executed);
  if (!t.executor_error.empty()) j["executor_error"] = t.executor_error;
  j["total_ms"] = t.total_ms;
  if (answer == nullptr) {
    j["feedback"] = nullptr;
  } else {
    // approved, rewards, buffered, update_started as the protocol's ack; only approved when refused
    nlohmann::json f = answer->feedback ? without_type_and_id(online::ack_reply(*answer->feedback))
                                        : nlohmann::json{{"approved", answer->approved}};
    f["via"] = answer->feedback_via;
    f["text"] = answer->feedback_text;
    if (!answer->feedback_error.empty()) f["error"] = answer->feedback_error;
    j["feedback"] = f;
  }
  return j;
}

}  // namespace grpo::robot_app
