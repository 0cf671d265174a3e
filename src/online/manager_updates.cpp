// The update side of an EmotionManager (its state: manager_impl.hpp): the queue of answered
// turns, the update thread (its own or a shared UpdateThread), one update (train, publish,
// checkpoint, log record), the replay memory, the checkpoint's files.

#include "online/manager_impl.hpp"

#include "grpo/online/update_thread.hpp"
#include "data/random.hpp"
#include "detail/text_util.hpp"
#include "io/file_util.hpp"
#include "online/decision_priority.hpp"
#include "online/fault_points.hpp"
#include "online/manager_options.hpp"
#include "online/state_restore.hpp"
#include "online/trainable_state.hpp"
#include "online/update_step.hpp"

#include <torch/csrc/autograd/grad_mode.h>

#include <malloc.h>

#include <algorithm>
#include <filesystem>
#include <numeric>
#include <optional>

namespace grpo::online {
namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;
using detail::ms_since;
using detail::Turn;
using grpo::detail::first_line;

// An update's log record: its report, the session and its new turns' keys.
UpdateRecord update_record(const UpdateReport& rep, std::int64_t session, const std::vector<std::string>& keys) {
  UpdateRecord r;
  r.session = session;
  r.step = rep.step;
  r.turn_keys = keys;
  r.ms = rep.ms;
  if (rep.discarded) {
    r.discarded = true;
    r.reason = rep.error;
    return r;
  }
  r.turns = rep.turns;
  r.batch = rep.batch;
  r.loss = rep.loss;
  r.kl = rep.kl;
  r.kl_max = rep.kl_max;
  r.clip_frac = rep.clip_frac;
  r.entropy = rep.entropy;
  r.zero_std_frac = rep.zero_std_frac;
  r.grad_norm = rep.grad_norm;
  r.reward_mean = rep.reward_mean;
  r.replayed = rep.replayed;
  r.gradient_turns = rep.gradient_turns;
  r.checkpoint_error = rep.error;
  return r;
}

}  // namespace

void EmotionManager::Impl::start_updates(std::unique_lock<std::mutex>& lock) {
  if (!options.sync_updates) {
    maybe_start_locked(lock);
    return;
  }
  // In the foreground, before the caller goes on; run_update never throws after taking a batch.
  while (!running && book.buffered() >= static_cast<std::size_t>(options.batch_turns)) {
    auto batch = book.take_buffered(static_cast<std::size_t>(options.batch_turns));
    running = true;
    auto cb = callback;
    lock.unlock();
    auto rep = run_update(std::move(batch));
    if (cb) {
      try {
        cb(rep);
      } catch (...) {  // a caller's callback must not wedge the loop
      }
    }
    lock.lock();
    running = false;
    idle_cv.notify_all();
  }
}

void EmotionManager::Impl::maybe_start_locked(std::unique_lock<std::mutex>& /*lock*/) {
  if (running || stopping || book.buffered() < static_cast<std::size_t>(options.batch_turns)) return;
  job = book.take_buffered(detail::max_batch_turns(options));  // behind: every waiting turn, up to the maximum
  running = true;
  if (options.update_thread) {  // a thread shared with other managers (grpo serve): wait_idle() waits for the job
    options.update_thread->post([this] { run_job(); });
    return;
  }
  if (!worker.joinable()) worker = std::thread([this] { worker_loop(); });
  work_cv.notify_all();
}

void EmotionManager::Impl::worker_loop() {
  std::unique_lock<std::mutex> lock(m);
  for (;;) {
    work_cv.wait(lock, [&] { return stopping || !job.empty(); });
    if (job.empty()) return;  // stopping
    lock.unlock();
    run_job();
    lock.lock();
  }
}

void EmotionManager::Impl::run_job() {
  std::unique_lock<std::mutex> lock(m);
  auto batch = std::move(job);
  job.clear();
  lock.unlock();
  UpdateReport rep;
  try {
    rep = run_update(std::move(batch));
  } catch (const std::exception& e) {
    rep.discarded = true;
    rep.error = std::string("update failed: ") + e.what();
  }
  // An update frees tensors of sizes that change with every batch; glibc keeps the freed pages
  // inside its heaps, fragmented, so the resident size ratchets up over a session. Handing the
  // free pages back once per update (off the decision's path) keeps it flat.
  ::malloc_trim(0);
  lock.lock();
  auto cb = callback;
  lock.unlock();
  if (cb) {
    try {
      cb(rep);
    } catch (...) {  // a caller's callback must not stop the update thread
    }
  }
  lock.lock();
  running = false;
  maybe_start_locked(lock);  // a full batch may have accumulated meanwhile
  idle_cv.notify_all();
}

UpdateReport EmotionManager::Impl::run_update(std::vector<Turn> batch) {
  const auto t0 = Clock::now();
  std::lock_guard<std::mutex> train_lock(train_mutex);
  UpdateReport rep;
  rep.batch = static_cast<std::int64_t>(batch.size());
  std::vector<std::string> keys;
  for (const auto& t : batch) keys.push_back(t.key);
  {
    // Decisions first: every operation of the update waits while a decision computes (no lock a
    // decision takes is held here; publishing, after this block, never waits).
    std::optional<detail::UpdateYields> yields;
    if (options.yield_to_decisions) yields.emplace(options.update_min_share);
    try {
      train_step(batch, rep);  // on failure the trainer is as before and rep.discarded is set
      if (!rep.discarded) remember(batch);
    } catch (const std::exception& e) {
      rep.discarded = true;
      rep.error = "update failed: " + first_line(e.what());
    }
    if (yields) {
      rep.times.paused = yields->paused_ms();
      rep.times.pauses = yields->pauses();
    }
  }
  auto safe_log = [&](const LogRecord& record) {
    try {
      log_record(record);
    } catch (const std::exception& e) {
      rep.error += (rep.error.empty() ? "" : "; ") + std::string("log failed: ") + first_line(e.what());
    }
  };
  if (rep.discarded) {
    {
      std::lock_guard<std::mutex> lock(m);
      rep.step = policy_step;
      rep.turns = applied_turns;
    }
    rep.ms = ms_since(t0);
    safe_log(update_record(rep, session, keys));
    return rep;
  }
  optimizer_step += options.update_epochs;

  // Publish: the new relative projections come from the trainer (same values; the frozen products
  // were computed once, only the adapters' branches are added), then one short locked copy into
  // the deciding policy.
  const auto publish_start = Clock::now();
  auto& policy = *trainer;
  auto named = policy::adapter_state(policy);
  auto new_proj = policy.deberta->encoder->relative_projections(first, frozen_projections);
  {
    at::NoGradGuard no_grad;
    std::lock_guard<std::mutex> lock(serving_mutex);
    auto serving_state = policy::adapter_state(*loaded.policy);
    for (auto& [k, t] : named) serving_state.at(k).copy_(t);
    projections = std::move(new_proj);
    ++published_step;
  }
  {
    std::lock_guard<std::mutex> lock(m);
    ++policy_step;
    applied_turns += rep.batch;
    last_kl = rep.kl;
    rep.step = policy_step;
    rep.turns = applied_turns;
  }
  applied.insert(applied.end(), keys.begin(), keys.end());
  rep.times.publish = ms_since(publish_start);
  const auto checkpoint_start = Clock::now();
  try {
    write_checkpoint_locked();
  } catch (const std::exception& e) {
    rep.error = std::string("checkpoint failed: ") + first_line(e.what());
  }
  rep.times.checkpoint = ms_since(checkpoint_start);
  rep.ms = ms_since(t0);
  safe_log(update_record(rep, session, keys));
  return rep;
}

std::vector<Turn*> EmotionManager::Impl::replay_sample() {
  const auto n = replay.size();
  const auto k = std::min(n, static_cast<std::size_t>(options.replay_turns));
  if (k == 0) return {};
  // Partial Fisher-Yates on indices, seeded by the state's optimizer step: a resumed state draws
  // what an uninterrupted one would have.
  std::vector<std::size_t> idx(n);
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  std::uint64_t rng = options.seed * 0x9e3779b97f4a7c15ULL + static_cast<std::uint64_t>(optimizer_step);
  std::vector<Turn*> out;
  for (std::size_t i = 0; i < k; ++i) {
    std::swap(idx[i], idx[i + data::detail::splitmix64(rng) % (n - i)]);
    out.push_back(&replay[idx[i]]);
  }
  return out;
}

void EmotionManager::Impl::remember(std::vector<Turn>& batch) {
  if (options.replay_turns <= 0) return;
  for (auto& t : batch) replay.push_back(std::move(t));
  while (replay.size() > static_cast<std::size_t>(options.replay_memory)) replay.pop_front();
}

void EmotionManager::Impl::train_step(std::vector<Turn>& new_turns, UpdateReport& rep) {
  detail::slow_update_hook();
  // The new turns, then the replayed ones.
  std::vector<Turn*> batch;
  for (auto& t : new_turns) batch.push_back(&t);
  const auto replayed = replay_sample();
  batch.insert(batch.end(), replayed.begin(), replayed.end());
  rep.replayed = static_cast<std::int64_t>(replayed.size());
  detail::update_on_turns(*trainer, *optimizer, first, options, similar, batch, static_cast<std::int64_t>(new_turns.size()), rep);
}

void EmotionManager::Impl::write_checkpoint_locked() {
  if (!store || options.no_update) return;
  // The log first: a checkpoint must never count answers (or name turns) that a power cut could
  // take out of the log, whatever answer_durability says.
  if (log) log->sync();
  detail::LearnerState s;
  s.fingerprint = loaded.fingerprint;
  s.policy_dir = fs::absolute(options.policy_dir).lexically_normal().string();
  s.session = session;
  s.checkpoint = ++checkpoint_number;
  s.optimizer_step = optimizer_step;
  s.applied = applied;
  s.options = detail::state_options(options, adapter_options, loaded.policy->config().num_hidden_layers);
  {
    std::lock_guard<std::mutex> lock(serving_mutex);
    s.rng_hex = detail::bytes_to_hex(gen.get_state());
  }
  {
    std::lock_guard<std::mutex> lock(m);
    s.policy_step = policy_step;
    s.next_seq = book.next_seq();
    s.last_kl = last_kl;
  }
  const auto dir = fs::path(store->begin(s.checkpoint));
  policy::save_adapters(*trainer, adapter_options, (dir / "adapters").string(), options.policy_dir, loaded.fingerprint);
  detail::fault_point("checkpoint-files");
  detail::save_optimizer((dir / "optimizer.safetensors").string(), *optimizer, policy::adapter_state(*trainer));
  io::write_file_atomic((dir / "learner.json").string(), s.to_json());
  detail::fault_point("before-current");
  store->commit(s.checkpoint);
  detail::fault_point("after-current");
}

void EmotionManager::Impl::wait_idle() {
  std::unique_lock<std::mutex> lock(m);
  idle_cv.wait(lock, [&] { return !running; });
}

}  // namespace grpo::online
