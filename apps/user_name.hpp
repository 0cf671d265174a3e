#pragma once
// The "user" of a grpo serve request, as grpo serve and grpo route read it: required, a string, a
// directory name under STATE_ROOT/users.

#include <grpo/online/protocol.hpp>

#include <nlohmann/json.hpp>

#include <string>

namespace grpo::apps {

// 1..64 of [A-Za-z0-9._-], not starting with '.', so that no request can reach outside the state root.
inline bool is_user_name(const std::string& u) {
  return !u.empty() && u.size() <= 64 && u.front() != '.' &&
         u.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-") == std::string::npos;
}

// The request's user; ProtocolError (bad_request) naming what is wrong otherwise.
inline std::string check_user(const nlohmann::json& j) {
  if (!j.contains("user") || j["user"].is_null()) throw online::ProtocolError("missing \"user\" (grpo serve needs it in every request)");
  if (!j["user"].is_string()) throw online::ProtocolError("\"user\" must be a string, got " + j["user"].dump());
  const auto u = j["user"].get<std::string>();
  if (!is_user_name(u))
    throw online::ProtocolError("bad user name \"" + u + "\" (1..64 letters, digits, '.', '_', '-'; not starting with '.')");
  return u;
}

}  // namespace grpo::apps
