#pragma once
// Private: the state of one EmotionManager, shared by the files that implement it:
// emotion_manager.cpp (opening a state, decisions, answers, the facade) and manager_updates.cpp
// (the update queue and thread, an update, publishing, checkpoints). Three locks: m (the
// dialogue's book and the queue), serving_mutex (the deciding copy), train_mutex (the trainer).
// Only train_mutex is ever held while another is taken (an update publishing and counting, a
// checkpoint reading the generator); m and serving_mutex are never held together.

#include "grpo/online/checkpoint_store.hpp"
#include "grpo/online/emotion_manager.hpp"
#include "grpo/online/interaction_log.hpp"
#include "grpo/online/log_records.hpp"
#include "grpo/online/state_lock.hpp"
#include "grpo/policy/adapters.hpp"
#include "grpo/policy/policy_io.hpp"
#include "grpo/rl/rewards.hpp"
#include "grpo/rl/sampler.hpp"
#include "online/dialogue_book.hpp"
#include "online/learner_state.hpp"
#include "online/turn.hpp"

#include <ATen/core/Generator.h>
#include <torch/optim/adamw.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace grpo::online {
namespace detail {

/// Milliseconds since `t` on the steady clock: the latencies and update times the manager reports.
inline double ms_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace detail

struct EmotionManager::Impl {
  // First, so that it goes last: the state is written by this manager alone while it lives.
  std::unique_ptr<StateLock> state_lock;
  OnlineOptions options;
  OpenReport report;
  std::vector<std::string> label_names;

  // --- read-only after construction
  policy::LoadedPolicy loaded;   // loaded.policy is the serving (deciding) copy
  policy::EmotionPolicy trainer{nullptr};
  policy::AdapterOptions adapter_options;
  std::int64_t first = 0;        // lowest adapted layer
  rl::SamplerOptions sampler;
  rl::SimilarityRewardConfig similar;
  std::unique_ptr<CheckpointStore> store;
  std::unique_ptr<InteractionLog> log;
  std::int64_t session = 1;

  // --- the deciding copy: guarded by serving_mutex (decisions, publish, RNG)
  std::mutex serving_mutex;
  std::vector<model::RelativeProjections> projections;
  std::vector<model::RelativeProjections> frozen_projections;  // without adapters, set once: updates add theirs
  at::Generator gen;
  std::int64_t published_step = 0;

  // --- the trainer: guarded by train_mutex (updates, checkpoints)
  std::mutex train_mutex;
  std::unique_ptr<torch::optim::AdamW> optimizer;
  std::int64_t optimizer_step = 0;
  std::int64_t checkpoint_number = 0;
  std::vector<std::string> applied;  // keys of applied turns (all sessions)
  std::deque<detail::Turn> replay;           // the last replay_memory applied turns (with replay_turns > 0)

  // --- the dialogue's book and the update queue: guarded by m
  mutable std::mutex m;
  std::condition_variable idle_cv;
  std::condition_variable work_cv;
  detail::DialogueBook book{options.feedback_window};
  std::int64_t policy_step = 0, applied_turns = 0;
  double last_kl = 0;
  std::vector<detail::Turn> job;
  bool running = false, stopping = false, finished = false;
  std::string finish_error;
  std::thread worker;
  std::function<void(const UpdateReport&)> callback;

  explicit Impl(const OnlineOptions& o);
  ~Impl();

  void open_state();
  void open_log_and_rebuild(const detail::LearnerState* learner);
  detail::FrozenBatch frozen_hidden(const std::vector<std::string>& texts);  // the frozen layers, batched
  at::Tensor frozen_hidden(const std::string& text);                  // one turn: [L, H]
  std::vector<Decision> decide(const std::vector<TurnInput>& turns);
  // decide() in its two halves, so that decide_across() can run several managers' turns through
  // the shared frozen layers in one pass between them: the checks and ids (m), then the adapted
  // layers, the sampling and the log records of the turns' rows of a frozen pass of pass_turns.
  std::vector<detail::PreparedTurn> prepare_turns(const std::vector<TurnInput>& inputs);
  std::vector<Decision> decide_prepared(const std::vector<detail::PreparedTurn>& turns, const detail::FrozenBatch& frozen,
                                        std::chrono::steady_clock::time_point t0, std::int64_t pass_turns);
  // decide_prepared() from logits of the turns that a pass across managers computed with this
  // manager's adapters of `step` (serving_mutex held for both while they were computed).
  std::vector<Decision> decide_from_logits(const std::vector<detail::PreparedTurn>& turns, const detail::FrozenBatch& frozen,
                                           const at::Tensor& logits, std::int64_t step,
                                           std::chrono::steady_clock::time_point t0, std::int64_t pass_turns);
  // The logits of several managers' turns, `counts[j]` rows of `frozen` each, through their adapted
  // layers in one pass (policy::logits_across), and the policy step of each.
  static std::pair<std::vector<at::Tensor>, std::vector<std::int64_t>> logits_across(
      const std::vector<Impl*>& impls, const std::vector<std::int64_t>& counts, const detail::FrozenBatch& frozen);
  // decide_across() for one group of managers on one base: their turns through the frozen layers
  // in one pass, then the adapted layers across them (alone: the manager's own decide_prepared);
  // each manager's decisions or error into its `out` entry.
  static void decide_group(const std::vector<Impl*>& impls, const std::vector<const std::vector<detail::PreparedTurn>*>& turns,
                           const std::vector<ManagerDecisions*>& out, std::chrono::steady_clock::time_point t0);
  std::vector<FeedbackOutcome> feedback(const std::vector<Answer>& answers);
  FeedbackResult record_answer_locked(const Answer& a, std::uint64_t& log_position);  // m held: checked, logged
  void apply_answer_locked(FeedbackResult& r, std::unique_lock<std::mutex>& lock);       // m held: takes effect
  void maybe_start_locked(std::unique_lock<std::mutex>& lock);
  void start_updates(std::unique_lock<std::mutex>& lock);  // m held
  void worker_loop();
  void run_job();  // the queued job: update, callback, the next job if one is due
  UpdateReport run_update(std::vector<detail::Turn> batch);        // never throws
  void train_step(std::vector<detail::Turn>& batch, UpdateReport& rep);  // train_mutex held
  std::vector<detail::Turn*> replay_sample();  // train_mutex held; deterministic given the optimizer step
  void remember(std::vector<detail::Turn>& batch);   // train_mutex held: applied turns into the replay memory
  void write_checkpoint_locked();  // train_mutex held
  void wait_idle();
  Stats stats_locked() const;  // m held
  void log_record(const nlohmann::json& j) {
    if (log) log->append(j);
  }
  void log_record(const LogRecord& r) {
    if (log) log->append(to_json(r));
  }
};

}  // namespace grpo::online
