#include "online/learner_state.hpp"

#include "grpo/online/checkpoint_store.hpp"
#include "io/file_util.hpp"
#include "io/json_fields.hpp"

#include <filesystem>

#include <stdexcept>

namespace grpo::online::detail {

using nlohmann::json;

LearnerState LearnerState::parse(const std::string& text, const std::string& source) {
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error(source + ": not a valid JSON object");
  const io::JsonFields f(j, source);
  LearnerState s;
  s.format_version = static_cast<int>(f.integer("format_version"));
  if (s.format_version != 1)
    f.fail("format_version " + std::to_string(s.format_version) + " is not supported (expected 1)");
  s.fingerprint = f.string("fingerprint");
  s.policy_dir = f.opt_string("policy_dir");
  s.session = f.integer("session");
  s.checkpoint = f.integer("checkpoint");
  s.policy_step = f.integer("policy_step");
  s.optimizer_step = f.integer("optimizer_step");
  s.next_seq = f.integer("next_seq");
  s.last_kl = f.opt_number("last_kl");
  f.array("applied");
  s.applied = f.opt_strings("applied");
  s.rng_hex = f.string("rng");
  if (f.has("options")) {
    s.options = f.need("options");
    if (!s.options.is_object()) f.fail("\"options\" is not an object");
  }
  if (s.session < 0 || s.checkpoint < 0 || s.policy_step < 0 || s.optimizer_step < 0 || s.next_seq < 0)
    f.fail("a negative counter (session, checkpoint, policy_step, optimizer_step or next_seq)");
  if (s.fingerprint.empty()) f.fail("an empty fingerprint");
  if (s.rng_hex.size() % 2 != 0 || s.rng_hex.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos)
    f.fail("\"rng\" is not an even number of hex digits");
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

namespace grpo::online {

namespace fs = std::filesystem;

std::string state_policy_dir(const std::string& state_dir) {
  if (!fs::is_directory(state_dir)) throw std::runtime_error("state " + state_dir + " is not a directory");
  CheckpointStore store(state_dir);
  for (const auto& c : store.candidates()) {
    const auto path = (fs::path(c.path) / "learner.json").string();
    try {
      return detail::LearnerState::parse(io::read_text_file(path), path).policy_dir;
    } catch (const std::exception&) {
    }
  }
  throw std::runtime_error("state " + state_dir + " holds no readable checkpoint");
}

}  // namespace grpo::online
