#pragma once
/// \file
/// The online protocol without its transport (torch-free header): the one JSON form of every reply
/// and event (docs/protocol.md), and a session that serves one manager's requests as replies.
/// `grpo online` (stdin), `grpo serve` (ZeroMQ), `grpo study` and a robot project's own loop keep
/// only how lines arrive and leave.
///
/// Example (a loop over stdin; docs/protocol.md has the requests and replies):
///
///     grpo::online::EmotionManager manager(options);
///     grpo::online::ProtocolSession session(manager);
///     manager.on_update([](const auto& r) { std::cout << grpo::online::update_event(r).dump() << "\n"; });
///     std::cout << grpo::online::ready_event(manager).dump() << "\n";
///     std::int64_t line_no = 0;
///     for (std::string line; std::getline(std::cin, line);)
///       std::cout << session.serve_line(line, ++line_no).dump() << "\n";

#include "grpo/online/emotion_manager.hpp"
#include "grpo/online/protocol.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <exception>
#include <string>
#include <vector>

namespace grpo::online {

/// {"type": "ready", "protocol", "session", "labels", "policy_step", "checkpoint", "rebuilt_turns", "notes"}
nlohmann::json ready_event(EmotionManager& manager);
/// {"type": "decision", "id", "emotion", "candidates", "shown", "probs" (label -> p), "policy_step",
/// "truncated", "latency_ms"; "batch" when other turns shared its pass}
nlohmann::json decision_reply(const Decision& d);
/// A decision's probabilities as its replies give them: {label: p}.
nlohmann::json probabilities_json(const Decision& d);
/// {"type": "ack", "id", "approved", "rewards", "buffered", "update_started"}
nlohmann::json ack_reply(const FeedbackResult& r);
/// {"type": "ack", "saved", "updates"} after a save (saved: false with no_update, which never writes)
nlohmann::json save_reply(EmotionManager& manager);
/// {"type": TYPE ("stats", or "summary" at the end), "session", "this_session", "all_sessions",
/// "updates", "applied_turns", "buffered", "pending", "kl", "update_running", "log_syncs"}
nlohmann::json stats_reply(const Stats& s, const std::string& type = "stats");
/// {"type": "update", "step", "turns", "batch", "loss", ..., "ms"; "discarded", "error" when set}
nlohmann::json update_event(const UpdateReport& r);
/// {"type": "error", "code", "message"; "line" when line > 0, "id" when not empty}
nlohmann::json error_reply(const std::string& id, std::int64_t line, const std::string& code, const std::string& message);
/// The error reply for a request that failed with `e`: a ProtocolError is bad_request (with the id
/// it read), an OnlineError its own code, anything else internal (the message's first line).
nlohmann::json error_reply_for(const std::exception& e, const std::string& id, std::int64_t line);

/// A request and the line it came on (0: the transport has no lines).
struct NumberedRequest {
  Request request;
  std::int64_t line = 0;
};

/// Serves one manager's requests, in order. No call throws for a request that fails: its reply is
/// an error reply. Thread safety: the manager's (one dialogue thread at a time).
class ProtocolSession {
 public:
  explicit ProtocolSession(EmotionManager& manager) : manager_(manager) {}

  /// Parses one request line and serves it (a line that does not parse: a bad_request error).
  nlohmann::json serve_line(const std::string& line, std::int64_t line_no = 0);
  /// The reply to one request: a turn's decision, an answer's ack, a save's ack (after the
  /// checkpoint is written), the stats.
  nlohmann::json serve(const NumberedRequest& r);
  /// Answers (feedback requests) given together: the manager takes them as one batch, so that one
  /// log sync makes them durable; one reply each, in their order. A failed log write refuses them
  /// all (internal): none was acknowledged.
  std::vector<nlohmann::json> answer(const std::vector<NumberedRequest>& answers);

 private:
  EmotionManager& manager_;
};

}  // namespace grpo::online
