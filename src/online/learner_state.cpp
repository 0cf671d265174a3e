#include "online/learner_state.hpp"

#include <stdexcept>

namespace grpo::online::detail {

using nlohmann::json;

LearnerState LearnerState::parse(const std::string& text, const std::string& source) {
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error(source + ": not a valid JSON object");
  LearnerState s;
  try {
    s.format_version = j.at("format_version").get<int>();
    if (s.format_version != 1)
      throw std::runtime_error("format_version " + std::to_string(s.format_version) + " is not supported (expected 1)");
    s.fingerprint = j.at("fingerprint").get<std::string>();
    s.policy_dir = j.value("policy_dir", "");
    s.session = j.at("session").get<std::int64_t>();
    s.checkpoint = j.at("checkpoint").get<std::int64_t>();
    s.policy_step = j.at("policy_step").get<std::int64_t>();
    s.optimizer_step = j.at("optimizer_step").get<std::int64_t>();
    s.next_seq = j.at("next_seq").get<std::int64_t>();
    s.last_kl = j.value("last_kl", 0.0);
    s.applied = j.at("applied").get<std::vector<std::string>>();
    s.rng_hex = j.at("rng").get<std::string>();
    s.options = j.value("options", json::object());
  } catch (const json::exception& e) {
    throw std::runtime_error(source + ": " + e.what());
  }
  const auto fail = [&](const std::string& what) { throw std::runtime_error(source + ": " + what); };
  if (s.session < 0 || s.checkpoint < 0 || s.policy_step < 0 || s.optimizer_step < 0 || s.next_seq < 0)
    fail("a negative counter (session, checkpoint, policy_step, optimizer_step or next_seq)");
  if (s.fingerprint.empty()) fail("an empty fingerprint");
  if (s.rng_hex.size() % 2 != 0 || s.rng_hex.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos)
    fail("\"rng\" is not an even number of hex digits");
  if (!s.options.is_object()) fail("\"options\" is not an object");
  return s;
}

std::string LearnerState::to_json() const {
  json j;
  j["format_version"] = format_version;
  j["fingerprint"] = fingerprint;
  j["policy_dir"] = policy_dir;
  j["session"] = session;
  j["checkpoint"] = checkpoint;
  j["policy_step"] = policy_step;
  j["optimizer_step"] = optimizer_step;
  j["next_seq"] = next_seq;
  j["last_kl"] = last_kl;
  j["applied"] = applied;
  j["rng"] = rng_hex;
  j["options"] = options;
  return j.dump(1) + "\n";
}

}  // namespace grpo::online::detail
