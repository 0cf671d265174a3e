#pragma once
/// \file
/// A simulated tutor session: the real online loop (grpo::online::EmotionManager, the code path of
/// `grpo online`) driven in process by a TutorModel over the turns of a dialogue file, for N turns
/// per session and S sessions, writing the same state directory and interaction log (plus one
/// `tutor` record per turn: what the tutor accepts, the truth, its answer). torch-free header.
///
/// Example:
///
///     grpo::online::SimulationOptions sim;
///     sim.online.policy_dir = "models/default/policy";
///     sim.online.init_adapters = "models/default/grpo";
///     sim.online.state_dir = "out/sim";
///     sim.tutor_path = "datasets/tutors/different-taste.json";
///     sim.data_path = "models/default/data/grpo.jsonl";
///     sim.turns = 150;
///     auto result = grpo::online::simulate(sim);   // result.sessions[i].approval, result.outcomes

#include "grpo/online/emotion_manager.hpp"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace grpo::online {

struct SimulationOptions {
  /// The online loop's settings. sync_updates defaults to true here: a script answers in
  /// microseconds, a person takes seconds, long enough for each update to finish before the next turn.
  OnlineOptions online = [] {
    OnlineOptions o;
    o.sync_updates = true;
    return o;
  }();
  std::string tutor_path;   ///< a tutor JSON file (grpo/online/tutor.hpp)
  std::string data_path;    ///< dialogue records (JSONL/CSV with human, robot, emotion, topic)
  int turns = 150;          ///< per session
  int sessions = 1;
  std::uint64_t seed = 1;   ///< the order of the records and the tutor's noise
  /// A person's pace: 0 = every turn at once (script speed); > 0 = a turn every 1 / turns_per_second
  /// seconds, the answer at once, so that asynchronous updates (online.sync_updates = false) run
  /// beside the dialogue as they do with a person.
  double turns_per_second = 0;
};

/// What happened at one turn.
struct TurnOutcome {
  std::int64_t session = 0;
  std::string id;
  int shown = 0;
  bool truth = false;     ///< the shown emotion was one the tutor accepts
  bool silent = false;
  bool approved = false;  ///< the answer given (meaningless when silent)
  int late_by = 0;
  bool expired = false;   ///< a late answer that arrived after the feedback window
  std::size_t record = 0; ///< index of the record said, in the data file
  std::int64_t policy_step = 0;  ///< updates published when the turn was decided
};

struct SimulatedSession {
  std::int64_t session = 0;
  int turns = 0, answered = 0, approved = 0, silent = 0, late = 0, expired = 0, truth = 0;
  std::int64_t updates = 0;  ///< after the session (all sessions)
  double approval() const { return answered > 0 ? static_cast<double>(approved) / answered : 0.0; }
  double true_approval() const { return turns > 0 ? static_cast<double>(truth) / turns : 0.0; }
};

struct SimulationResult {
  std::vector<SimulatedSession> sessions;
  std::vector<TurnOutcome> outcomes;  ///< every turn, in order
  std::string tutor_name;
  std::string log_path;
  /// Approval (answered turns only) over outcomes [first, last).
  double approval(std::size_t first, std::size_t last) const;
};

/// The order in which simulate() says `records` records for `seed`: a seeded shuffle (splitmix64
/// Fisher-Yates), cycled when the turns outnumber the records. A peer run over the same turns uses it.
std::vector<std::size_t> dialogue_order(std::size_t records, std::uint64_t seed);

/// The state of the tutor's noise stream at the start of simulate() for `seed` (TutorModel::react
/// draws the same number of values every turn, so turn t of any run sees the same noise).
std::uint64_t tutor_noise_state(std::uint64_t seed);

/// Runs the sessions; `on_session` is called after each. Throws std::runtime_error naming the file
/// for a bad tutor or data file, and what EmotionManager throws.
SimulationResult simulate(const SimulationOptions& options,
                          const std::function<void(const SimulatedSession&)>& on_session = {});

}  // namespace grpo::online
