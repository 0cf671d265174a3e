#pragma once
/// \file
/// Retico's ZeroMQ wire format (retico-zmq, JSON mode), read and written exactly (torch-free).
///
/// Each message is one frame, a string `TOPIC_!_JSON`, where JSON is the object
///
///     {"originatingTime": "2026-12-13T00:14:51.697636", "message": <payload>, "update_type": "UpdateType.ADD"}
///
/// with the keys in that order, Python's default separators (", " and ": ") and non-ASCII text
/// escaped (`"h\u00e9llo"`); `update_type` is one of UpdateType.ADD, .UPDATE, .REVOKE, .COMMIT.
/// A reader splits on the first `_!_` only. Retico's reader dies on a frame without `update_type`
/// or with a second `_!_`, so format_retico_frame() refuses to write either.
///
/// Example:
///
///     auto m = grpo::robot::parse_retico_frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", )"
///                                              R"("message": "hello", "update_type": "UpdateType.ADD"})");
///     // m.topic == "asr", m.message == "hello", m.update_type == UpdateType::kAdd
///     std::string frame = grpo::robot::format_retico_frame(m);  // the same bytes

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>

namespace grpo::robot {

enum class UpdateType { kAdd, kUpdate, kRevoke, kCommit };

/// "UpdateType.ADD", ... and back; parse throws std::invalid_argument for another text.
const char* update_type_name(UpdateType type);
UpdateType parse_update_type(std::string_view name);

struct ReticoMessage {
  std::string topic;
  std::string originating_time;  ///< naive local ISO-8601 with microseconds
  nlohmann::ordered_json message;  ///< the payload (keys keep their order): often a string, sometimes JSON text inside a string
  UpdateType update_type = UpdateType::kAdd;
};

/// Parses one frame; throws std::invalid_argument saying what is wrong (no `_!_`, an empty topic,
/// not a JSON object, a missing or unknown update_type, no message).
ReticoMessage parse_retico_frame(std::string_view frame);

/// The frame Retico's writer would send, byte for byte. Throws std::invalid_argument for a topic
/// that is empty or holds `_!_`, or a frame whose JSON would hold `_!_`.
std::string format_retico_frame(const ReticoMessage& message);

/// JSON text as Python's json.dumps writes it by default (", " and ": " separators, ASCII only,
/// keys in the object's order).
std::string python_json_dumps(const nlohmann::ordered_json& value);

/// The current local time as Retico writes it: "2026-12-13T00:14:51.697636".
std::string retico_time_now();

}  // namespace grpo::robot
