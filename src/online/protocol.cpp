#include "grpo/online/protocol.hpp"

#include "detail/text_util.hpp"

#include <algorithm>
#include <cctype>
#include <nlohmann/json.hpp>

namespace grpo::online {
namespace {

using nlohmann::json;

using grpo::detail::lower;
using grpo::detail::trim;

// A value as it appears in an error message: its JSON text, cut short so the message stays readable.
// dump() without indent never holds a raw newline, so the message stays one line.
std::string shown(const json& value) {
  std::string text = value.dump(-1, ' ', false, json::error_handler_t::replace);
  constexpr std::size_t kMax = 40;
  if (text.size() > kMax) text = text.substr(0, kMax) + "...";
  return text;
}

// The recognised answer words; std::nullopt for any other text (the callers word their own errors).
std::optional<bool> answer_word(std::string_view text) {
  const std::string word = lower(trim(text));
  if (word == "y" || word == "yes") return true;
  if (word == "n" || word == "no") return false;
  return std::nullopt;
}

// The member `key`, or nullptr when it is absent or null.
const json* member(const json& object, const char* key) {
  auto it = object.find(key);
  if (it == object.end() || it->is_null()) return nullptr;
  return &*it;
}

[[noreturn]] void fail(const std::string& id, const std::string& message) { throw ProtocolError(message, id); }

}  // namespace

std::string_view request_type_name(RequestType type) {
  switch (type) {
    case RequestType::kTurn: return "turn";
    case RequestType::kFeedback: return "feedback";
    case RequestType::kSave: return "save";
    case RequestType::kStats: return "stats";
  }
  return "unknown";
}

Request parse_request(const std::string& line) {
  json j;
  try {
    j = json::parse(line);
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    // "[json.exception.parse_error.101] parse error at line 1, column 7: syntax error ..." -> from "column".
    if (auto c = what.find("column"); c != std::string::npos) what = what.substr(c);
    throw ProtocolError("not valid JSON: " + what);
  }
  if (!j.is_object()) throw ProtocolError("request must be a JSON object, got " + shown(j));

  Request r;
  // The id first, so that every later error can name the request it belongs to.
  if (const json* id = member(j, "id")) {
    if (id->is_string()) {
      r.id = id->get<std::string>();
    } else if (id->is_number_unsigned()) {
      r.id = std::to_string(id->get<std::uint64_t>());
    } else if (id->is_number_integer()) {
      r.id = std::to_string(id->get<std::int64_t>());
    } else {
      throw ProtocolError("\"id\" must be a string or an integer, got " + shown(*id));
    }
  }
  auto string_member = [&](const char* key) -> std::optional<std::string> {
    const json* v = member(j, key);
    if (!v) return std::nullopt;
    if (!v->is_string()) fail(r.id, std::string("\"") + key + "\" must be a string, got " + shown(*v));
    return v->get<std::string>();
  };

  const json* type = member(j, "type");
  if (!type) fail(r.id, "missing \"type\" (expected turn, feedback, save or stats)");
  if (!type->is_string()) fail(r.id, "\"type\" must be a string, got " + shown(*type));
  const std::string name = type->get<std::string>();
  if (name == "turn") {
    r.type = RequestType::kTurn;
  } else if (name == "feedback") {
    r.type = RequestType::kFeedback;
  } else if (name == "save") {
    r.type = RequestType::kSave;
  } else if (name == "stats") {
    r.type = RequestType::kStats;
  } else {
    fail(r.id, "unknown request type " + shown(*type) + " (expected turn, feedback, save or stats)");
  }

  if (r.type == RequestType::kTurn) {
    const auto human = string_member("human");
    if (!human) fail(r.id, "turn needs \"human\" (the human's utterance)");
    r.human = std::string(trim(*human));
    if (r.human.empty()) fail(r.id, "empty utterance");
    if (const auto robot = string_member("robot")) {
      r.robot = std::string(trim(*robot));
      r.has_robot = !r.robot.empty();
    }
  } else if (r.type == RequestType::kFeedback) {
    if (trim(r.id).empty()) fail(r.id, "feedback needs the id of its turn");
    const json* approved = member(j, "approved");
    const json* answer = member(j, "answer");
    if (approved && answer) fail(r.id, "feedback has both \"approved\" and \"answer\" (give one)");
    if (!approved && !answer) fail(r.id, "feedback needs \"approved\" (true or false) or \"answer\" (yes or no)");
    if (approved) {
      if (!approved->is_boolean()) fail(r.id, "\"approved\" must be true or false, got " + shown(*approved));
      r.approved = approved->get<bool>();
    } else {
      if (!answer->is_string()) fail(r.id, "\"answer\" must be a string (yes, no, y or n), got " + shown(*answer));
      const auto verdict = answer_word(answer->get<std::string>());
      if (!verdict) fail(r.id, "unknown answer " + shown(*answer) + " (expected yes, no, y or n)");
      r.approved = *verdict;
    }
  }
  return r;
}

std::string trim_text(const std::string& text) { return std::string(trim(text)); }

std::optional<bool> parse_answer(const std::string& text) {
  if (trim(text).empty()) return std::nullopt;
  if (auto verdict = answer_word(text)) return verdict;
  throw std::invalid_argument("unknown answer " + shown(json(std::string(trim(text)))) +
                              " (expected y, yes, n or no; empty to skip)");
}

}  // namespace grpo::online
