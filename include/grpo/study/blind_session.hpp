#pragma once
/// \file
/// One blinded study session without its transport (torch-free header; in grpo::grpo, since it
/// drives an EmotionManager): the JSON-lines protocol of `grpo study run --mode jsonl`
/// (docs/study.md, "Driving a study from a robot stack"). Turns, answers and stats as in
/// docs/protocol.md but blinded: a decision names the session's label ("robot A"), never the
/// condition, and carries neither candidates nor policy step; then `{"type": "end"}`, the
/// questionnaire, and the participant's `{"type": "answers", "answers": {item id: answer}}`.
/// `grpo study run` keeps how lines arrive (stdin) and leave (stdout), and its interactive prompt.
///
///     grpo::study::BlindSessionOptions so;
///     so.session = 1; so.sessions = 2; so.label = "robot A";
///     grpo::study::BlindSession session(manager, questionnaire, so);
///     write(session.opening());
///     std::int64_t line_no = 0;
///     for (std::string line; !session.done() && std::getline(std::cin, line);)
///       for (const auto& reply : session.serve_line(line, ++line_no)) write(reply);
///     session.tally();  // turns, answers, YES, what was said, the questionnaire's answers

#include "grpo/online/emotion_manager.hpp"
#include "grpo/study/questionnaire.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace grpo::study {

struct BlindSessionOptions {
  int session = 1;                            ///< 1-based position in the participant's order
  std::size_t sessions = 1;                   ///< how many sessions the participant has
  std::string label;                          ///< the blind label shown ("robot A")
  std::vector<std::string> first_utterances;  ///< what they said in their first session (a reminder)
  int max_turns = 0;                          ///< turns this session takes (0: no limit)
  double max_minutes = 0;                     ///< minutes from the session's start (0: no limit)
};

/// What a session gathered.
struct BlindSessionTally {
  int turns = 0, answered = 0, approved = 0;
  std::vector<std::string> utterances;                ///< the human's, in order
  nlohmann::json answers = nlohmann::json::object();  ///< the questionnaire's, once taken
};

class BlindSession {
 public:
  /// The clock of max_minutes starts here. `manager` and `questionnaire` must outlive the session.
  BlindSession(online::EmotionManager& manager, const Questionnaire& questionnaire, BlindSessionOptions options);

  /// {"type": "session", "session", "of", "label", "first_utterances", "labels"}: the first line.
  nlohmann::json opening() const;

  /// The replies to one input line, in order: a decision, an ack, the stats, the questionnaire
  /// after "end", the answers' ack, or an error `{"type": "error", "line", "code", "message"[, "id"]}`
  /// (codes: bad_request, time_up, session_full, bad_answer, and the manager's own). A blank line
  /// has none. Never throws for a line it cannot take.
  std::vector<nlohmann::json> serve_line(const std::string& line, std::int64_t line_no);

  // The same session typed, for a transport of its own (`grpo study run`'s prompt): what
  // serve_line() does with a turn and an answer, the limits and the counting included.
  /// Why the session takes no more turns: OnlineError time_up or session_full; nullopt when it does.
  std::optional<online::OnlineError> limit_reached() const;
  /// One turn decided and counted. Throws OnlineError: limit_reached()'s, or the manager's
  /// (empty_utterance, duplicate_id).
  online::Decision turn(const std::string& human, const std::optional<std::string>& robot, const std::string& id = "");
  /// One answer given and counted. Throws OnlineError (unknown_turn, already_answered, expired).
  online::FeedbackResult answer(const std::string& id, bool approved);
  /// The questionnaire's answers, checked by the caller (ask_questionnaire): the session is done.
  void finish_with(nlohmann::json answers);

  /// The questionnaire's answers were taken: the session is over.
  bool done() const { return phase_ == Phase::kDone; }
  const BlindSessionTally& tally() const { return tally_; }

 private:
  enum class Phase { kTalking, kQuestionnaire, kDone };
  nlohmann::json talk(const std::string& line, std::int64_t line_no);
  nlohmann::json questionnaire_message() const;
  nlohmann::json take_answers(const std::string& line, std::int64_t line_no);

  online::EmotionManager& manager_;
  const Questionnaire& questionnaire_;
  BlindSessionOptions options_;
  std::chrono::steady_clock::time_point started_;
  Phase phase_ = Phase::kTalking;
  BlindSessionTally tally_;
};

}  // namespace grpo::study
