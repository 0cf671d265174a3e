#pragma once
// Private, torch-free: CHECKPOINT/learner.json, what an online checkpoint holds besides the
// adapters and the optimizer's moments: counters, the sampling RNG's state, the applied turns and
// the options that must not change between the sessions of a state.

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace grpo::online::detail {

struct LearnerState {
  int format_version = 1;
  std::string fingerprint;            // of the SFT policy
  std::string policy_dir;             // where it was loaded from (informational)
  std::int64_t session = 0;           // the session that wrote the checkpoint
  std::int64_t checkpoint = 0;        // this checkpoint's number
  std::int64_t policy_step = 0;       // updates applied
  std::int64_t optimizer_step = 0;    // AdamW steps (update_epochs per update)
  std::int64_t next_seq = 0;          // turns decided so far, all sessions
  double last_kl = 0;
  std::vector<std::string> applied;   // keys "s<session>/<id>" of every turn an update applied
  std::string rng_hex;                // the sampling generator's state
  nlohmann::json options = nlohmann::json::object();

  /// Strict: every field present with its type, counters not negative, the RNG state as an even
  /// number of hex digits. Throws std::runtime_error "SOURCE: ..." in one line.
  static LearnerState parse(const std::string& text, const std::string& source);
  std::string to_json() const;
};

}  // namespace grpo::online::detail
