#pragma once
// A grpo serve request as grpo serve and grpo route read it: the protocol's request plus a required
// "user", a directory name under STATE_ROOT/users.

#include <grpo/online/protocol.hpp>
#include <grpo/online/service.hpp>

#include <nlohmann/json.hpp>

#include <optional>
#include <string>

namespace grpo::apps {

// The request's user; ProtocolError (bad_request) naming what is wrong otherwise.
inline std::string check_user(const nlohmann::json& j) {
  if (!j.contains("user") || j["user"].is_null()) throw online::ProtocolError("missing \"user\" (grpo serve needs it in every request)");
  if (!j["user"].is_string()) throw online::ProtocolError("\"user\" must be a string, got " + j["user"].dump());
  const auto u = j["user"].get<std::string>();
  if (!online::is_user_name(u))
    throw online::ProtocolError("bad user name \"" + u + "\" (1..64 letters, digits, '.', '_', '-'; not starting with '.')");
  return u;
}

// One request message read whole: the request and its user, or the bad_request reply it gets
// (the protocol's one-line message; the id and the user echoed whenever they could be read).
struct ServeRequest {
  online::Request request;
  std::string user;
  std::optional<nlohmann::json> refusal;
};

inline ServeRequest read_serve_request(const std::string& body) {
  ServeRequest out;
  std::string id;
  std::optional<std::string> user;  // echoed when it could be read, also when it is ""
  try {
    const auto j = nlohmann::json::parse(body, nullptr, /*allow_exceptions=*/false);
    if (j.is_object() && j.contains("id") && j["id"].is_string()) id = j["id"].get<std::string>();
    if (j.is_object() && j.contains("user") && j["user"].is_string()) user = j["user"].get<std::string>();
    out.request = online::parse_request(body);  // the one-line errors of grpo online's protocol
    id = out.request.id;
    out.user = check_user(j);
  } catch (const online::ProtocolError& e) {
    nlohmann::json r = {{"type", "error"}, {"code", "bad_request"}, {"message", e.what()}};
    if (!e.id().empty() || !id.empty()) r["id"] = e.id().empty() ? id : e.id();
    if (user) r["user"] = *user;
    out.refusal = std::move(r);
  }
  return out;
}

}  // namespace grpo::apps
