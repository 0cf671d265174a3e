#pragma once
/// \file
/// The requests of `grpo online --mode jsonl` (torch-free): one JSON object per line on stdin.
///
///     {"type": "turn", "id": "t1", "human": "Should we draw a circle?", "robot": "Yes! Let's color it!"}
///     {"type": "feedback", "id": "t1", "approved": true}
///     {"type": "feedback", "id": "t1", "answer": "no"}
///     {"type": "save", "id": "s1"}
///     {"type": "stats"}
///
/// - `type` (required): "turn", "feedback", "save" or "stats".
/// - `id` (optional, required for feedback): a string, or an integer that is read as its decimal
///   string (`"id": 7` is `"7"`; other numbers are errors). A turn without one gets an id from the
///   loop; save and stats echo it in their reply when given. An empty id is the same as none.
/// - `human` (turn, required): the human's utterance, not empty or all whitespace.
/// - `robot` (turn, optional): the robot's reply. One that is empty or all whitespace counts as
///   absent (`has_robot == false`).
/// - `approved` (feedback): true or false; or instead `answer` (feedback): "yes", "no", "y" or
///   "n", any case, surrounding whitespace ignored. Exactly one of the two.
///
/// `human` and `robot` are stored with surrounding whitespace trimmed. A key whose value is `null`
/// counts as absent. Keys not listed here are ignored, so that newer clients can send fields an
/// older server does not know (forward compatibility). Blank lines are the caller's to skip:
/// parse_request() rejects them as "not valid JSON".
///
/// A request that cannot be served raises ProtocolError, a one-line message plus the request's id
/// when it could be read (the id is read before any other field, so every later error carries it).
///
/// Example:
///
///     auto r = grpo::online::parse_request(R"({"type": "feedback", "id": "t1", "answer": "Y"})");
///     // r.type == RequestType::kFeedback, r.id == "t1", r.approved == true
///     try {
///       grpo::online::parse_request(R"({"type": "turn", "id": "t2", "human": "  "})");
///     } catch (const grpo::online::ProtocolError& e) {
///       // e.what() == "empty utterance", e.id() == "t2"
///     }

#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace grpo::online {

/// The version of the request/reply protocol; replies and logs carry it.
constexpr int kProtocolVersion = 1;

enum class RequestType { kTurn, kFeedback, kSave, kStats };

/// The wire spelling of a request type ("turn", "feedback", "save", "stats").
std::string_view request_type_name(RequestType type);

/// One parsed request.
struct Request {
  RequestType type = RequestType::kTurn;
  std::string id;           ///< "" when absent (turn: the loop assigns one; save/stats: echoed when given)
  std::string human;        ///< turn: the utterance, trimmed, never empty
  std::string robot;        ///< turn: the reply, trimmed ("" when absent)
  bool has_robot = false;   ///< turn: whether a non-empty `robot` was given
  bool approved = false;    ///< feedback: the person's verdict
};

/// A request that cannot be served; `id()` is the request's id when it could be read ("" otherwise).
class ProtocolError : public std::runtime_error {
 public:
  explicit ProtocolError(const std::string& message, std::string id = "")
      : std::runtime_error(message), id_(std::move(id)) {}
  const std::string& id() const { return id_; }

 private:
  std::string id_;
};

/// Parses one request line. Throws ProtocolError with a one-line message: "not valid JSON: ...",
/// "request must be a JSON object, got ...", "missing \"type\" ...", "unknown request type \"foo\"
/// (expected turn, feedback, save or stats)", "turn needs \"human\"", "empty utterance",
/// "feedback needs the id of its turn", "\"KEY\" must be ..., got VALUE", and so on.
Request parse_request(const std::string& line);

/// Parses an answer typed by a person: "y"/"yes" -> true, "n"/"no" -> false (any case, surrounding
/// whitespace ignored); "" or all whitespace -> std::nullopt (skipped). Anything else throws
/// std::invalid_argument("unknown answer \"maybe\" (expected y, yes, n or no; empty to skip)").
std::optional<bool> parse_answer(const std::string& text);

/// `text` without the whitespace around it (spaces, tabs, newlines), as requests store an utterance
/// and a reply.
std::string trim_text(const std::string& text);

}  // namespace grpo::online
