// An EmotionManager (its state: manager_impl.hpp): opening a state, decisions, answers and the
// facade. The update side is in manager_updates.cpp.

#include "online/manager_impl.hpp"

#include "io/file_util.hpp"
#include "online/decision_priority.hpp"
#include "online/log_scan.hpp"
#include "online/manager_options.hpp"
#include "online/shared_base.hpp"
#include "online/state_restore.hpp"
#include "online/trainable_state.hpp"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>
#include <tuple>
#include <unordered_set>
#include <utility>

namespace grpo::online {
namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;
using detail::FrozenBatch;
using detail::PreparedTurn;
using detail::ms_since;
using detail::Turn;
using detail::turn_key;
using detail::turn_text;

policy::LoadedPolicy load_checked(const OnlineOptions& o) {  // after lock_state, which checked the options
  return o.shared_base ? detail::share_base(*o.shared_base, o) : detail::load_online_policy(o);
}

// The state's lock, taken before anything is loaded so that a second writer is refused at once
// (a manager that only evaluates reads the state and takes none).
std::unique_ptr<StateLock> lock_state(const OnlineOptions& o) {
  detail::check_options(o);  // a bad option is reported as such, also on a state in use
  if (o.state_dir.empty() || o.no_update) return nullptr;
  try {
    io::create_directories_durably(o.state_dir);  // its name survives a power cut, as what is synced into it
  } catch (const std::exception& e) {
    throw std::runtime_error("state " + o.state_dir + ": " + e.what());
  }
  return std::make_unique<StateLock>(o.state_dir);
}
}  // namespace

EmotionManager::Impl::Impl(const OnlineOptions& o) : state_lock(lock_state(o)), options(o), loaded(load_checked(o)) {
  sampler.group_size = options.group_size;
  sampler.temperature = options.temperature;
  sampler.display = options.display;
  sampler.with_replacement = options.candidates == rl::CandidateDraw::kSampled;

  report.fingerprint = loaded.fingerprint;
  for (std::size_t k = 0; k < loaded.labels.size(); ++k) label_names.push_back(loaded.labels.display(k));
  if (!sampler.with_replacement && options.group_size > static_cast<std::int64_t>(label_names.size()))
    throw std::invalid_argument("online: distinct candidates need a group size of at most " +
                                std::to_string(label_names.size()) + " (the classes), got " +
                                std::to_string(options.group_size));
  similar = options.reward_config.empty() ? rl::SimilarityRewardConfig::paper_default(loaded.labels)
                                          : rl::SimilarityRewardConfig::load(options.reward_config, loaded.labels);
  gen = at::make_generator<at::CPUGeneratorImpl>(options.seed);
  if (!options.state_dir.empty() && (!options.no_update || fs::is_directory(options.state_dir)))
    store = std::make_unique<CheckpointStore>(options.state_dir);

  open_state();
}

EmotionManager::Impl::~Impl() {
  {
    std::lock_guard<std::mutex> lock(m);
    stopping = true;
  }
  work_cv.notify_all();
  if (worker.joinable()) worker.join();
}

void EmotionManager::Impl::open_state() {
  auto& serving = *loaded.policy;
  std::optional<detail::RestoredState> state;
  if (store) state = detail::restore_state(*store, options, serving, loaded.fingerprint, report.notes);
  if (state) {
    adapter_options = state->adapters;
    report.checkpoint = state->learner.checkpoint;
  } else if (!options.init_adapters.empty()) {
    adapter_options = policy::load_adapters(serving, options.init_adapters, loaded.fingerprint);
  } else {
    // Fresh adapters of the options' rank, alpha and top layers.
    adapter_options.lora = nn::LoraOptions(options.lora_rank).alpha(options.lora_alpha);
    adapter_options.top_layers = options.top_layers;
    // A new state's adapters are drawn from its seed, on a stream of their own (not the sampling one).
    policy::inject_adapters(serving, adapter_options, policy::adapter_init_generator(options.seed));
  }
  first = policy::first_adapted_layer(serving);
  serving.eval();
  serving.set_adapters_enabled(true);

  trainer = detail::make_trainer(serving, adapter_options, first, options);
  optimizer = std::make_unique<torch::optim::AdamW>(
      policy::adapter_parameters(*trainer),
      torch::optim::AdamWOptions(options.learning_rate).weight_decay(options.weight_decay));
  frozen_projections = detail::frozen_relative_projections(options.shared_base.get(), serving);
  projections = serving.deberta->encoder->relative_projections(first, frozen_projections);

  if (state) {
    const auto& s = state->learner;
    optimizer_step = s.optimizer_step;
    detail::apply_optimizer(*optimizer, policy::adapter_state(*trainer), state->moments, s.optimizer_step);
    gen.set_state(detail::hex_to_bytes(s.rng_hex, state->dir));
    policy_step = published_step = s.policy_step;
    applied = s.applied;
    applied_turns = static_cast<std::int64_t>(applied.size());
    last_kl = s.last_kl;
    checkpoint_number = std::max(s.checkpoint, store->current());
    session = s.session + 1;
  } else if (store) {
    checkpoint_number = store->current();
  }
  open_log_and_rebuild(state ? &state->learner : nullptr);
  report.session = session;
}

FrozenBatch EmotionManager::Impl::frozen_hidden(const std::vector<std::string>& texts) {
  FrozenBatch out;
  std::vector<std::vector<std::int64_t>> ids;
  std::size_t longest = 0;
  for (const auto& text : texts) {
    ids.push_back(loaded.tokenizer.encode(text));
    longest = std::max(longest, ids.back().size());
    out.lengths.push_back(static_cast<std::int64_t>(ids.back().size()));
    out.truncated.push_back(static_cast<std::int64_t>(loaded.tokenizer.token_ids(text).size()) + 2 >
                            loaded.tokenizer.options().max_length);
  }
  const auto B = static_cast<std::int64_t>(texts.size());
  const auto L = static_cast<std::int64_t>(longest);
  // Right-padded to the longest turn; the padded keys are masked out, so each turn's rows equal
  // its own forward alone (to float32 rounding).
  auto input = at::full({B, L}, loaded.tokenizer.pad_id(), at::kLong);
  auto mask = at::zeros({B, L}, at::kLong);
  for (std::int64_t b = 0; b < B; ++b) {
    const auto& row = ids[static_cast<std::size_t>(b)];
    const auto n = static_cast<std::int64_t>(row.size());
    input[b].slice(0, 0, n).copy_(at::tensor(row, at::kLong));
    mask[b].slice(0, 0, n).fill_(1);
  }
  const auto device = loaded.policy->classifier->weight.device();
  out.mask = mask.to(device);
  std::vector<model::RelativeProjections> proj;
  {
    std::lock_guard<std::mutex> lock(serving_mutex);  // publish replaces the vector
    proj = projections;
  }
  at::NoGradGuard no_grad;
  out.hidden = loaded.policy->hidden_below(input.to(device), out.mask, first, proj);  // frozen layers: no lock needed
  return out;
}

at::Tensor EmotionManager::Impl::frozen_hidden(const std::string& text) { return frozen_hidden(std::vector<std::string>{text}).hidden[0]; }

void EmotionManager::Impl::open_log_and_rebuild(const detail::LearnerState* learner) {
  std::string path = options.log_path;
  if (path.empty() && !options.no_update) path = (fs::path(options.state_dir) / "log.jsonl").string();
  const std::int64_t learner_seq = learner != nullptr ? learner->next_seq : 0;
  if (path.empty()) {  // no log: the learner's sequence, no earlier counts
    book.resume(learner_seq, Counts());
    return;
  }
  log = std::make_unique<InteractionLog>(path);
  if (log->repaired_bytes() > 0)
    report.notes.push_back(path + ": cut off a torn last line (" + std::to_string(log->repaired_bytes()) + " bytes)");
  if (log->debris_lines() > 0)
    report.notes.push_back(path + ": skipped " + std::to_string(log->debris_lines()) +
                           " line(s) of crash debris (NUL bytes where unsynced records never reached the disk)");

  // What the log knows: every session's counts, the answered turns, and the turns already consumed.
  const auto scan = detail::scan_log(log->existing_records(), applied, learner != nullptr ? learner->session : 0, path);
  session = std::max(session, scan.max_session + 1);
  book.resume(std::max(learner_seq, scan.next_seq), scan.counts);
  if (scan.orphans > 0)
    report.notes.push_back(std::to_string(scan.orphans) + " answer(s) in the log without their turn's record (lost in a crash "
                           "before either was synced, so never acknowledged): not counted");
  if (options.no_update) return;

  // An answered turn as the update needs it, from its log records; nullopt (and a note) when the
  // record does not fit this policy.
  auto rebuild = [&](const std::string& key, bool approved) -> std::optional<Turn> {
    const auto it = scan.turns.find(key);
    if (it == scan.turns.end()) return std::nullopt;
    try {
      return detail::turn_from_record(it->second, key, approved, loaded.policy->num_classes(), options.group_size,
                                      [this](const std::string& text) { return frozen_hidden(text); });
    } catch (const std::exception& e) {
      report.notes.push_back("answered turn " + key + " could not be rebuilt from the log: " + e.what());
      return std::nullopt;
    }
  };
  // Answered turns that no loaded checkpoint applied go back into the buffer; the newest applied
  // ones into the replay memory.
  for (const auto& [key, approved] : scan.unapplied)
    if (auto t = rebuild(key, approved)) book.buffer(std::move(*t));
  report.rebuilt_turns = book.buffered();
  if (report.rebuilt_turns > 0)
    report.notes.push_back(std::to_string(report.rebuilt_turns) + " answered turn(s) not applied by the checkpoint were put back into the buffer");
  if (options.replay_turns > 0) {
    const auto keep = std::min(scan.applied.size(), static_cast<std::size_t>(options.replay_memory));
    for (auto it = scan.applied.end() - static_cast<std::ptrdiff_t>(keep); it != scan.applied.end(); ++it)
      if (auto t = rebuild(it->first, it->second)) replay.push_back(std::move(*t));
    if (!replay.empty())
      report.notes.push_back(std::to_string(replay.size()) + " applied turn(s) rebuilt from the log for replay");
  }
}

std::vector<PreparedTurn> EmotionManager::Impl::prepare_turns(const std::vector<TurnInput>& inputs) {
  std::vector<PreparedTurn> turns;
  for (const auto& in : inputs) turns.push_back({turn_text(in.human, in.robot), in.id});
  std::unique_lock<std::mutex> lock(m);
  if (finished) throw OnlineError("bad_request", "the session is finished");
  start_updates(lock);  // e.g. a full batch rebuilt from the log at start
  book.assign_ids(turns, session);
  return turns;
}

std::vector<Decision> EmotionManager::Impl::decide(const std::vector<TurnInput>& inputs) {
  const auto t0 = Clock::now();
  if (inputs.empty()) return {};
  detail::Deciding deciding;                 // updates that yield wait for it
  const auto turns = prepare_turns(inputs);  // a batch is decided whole or not at all
  return decide_prepared(turns, frozen_hidden(texts_of(turns)), t0, static_cast<std::int64_t>(turns.size()));
}

std::vector<Decision> EmotionManager::Impl::decide_prepared(const std::vector<PreparedTurn>& turns, const FrozenBatch& frozen,
                                                            Clock::time_point t0, std::int64_t pass_turns) {
  at::Tensor logits;
  std::int64_t step = 0;
  {
    at::NoGradGuard no_grad;
    std::lock_guard<std::mutex> lock(serving_mutex);
    logits = loaded.policy->logits_from(frozen.hidden, frozen.mask, first, projections);
    step = published_step;
  }
  return decide_from_logits(turns, frozen, logits, step, t0, pass_turns);
}

std::vector<Decision> EmotionManager::Impl::decide_from_logits(const std::vector<PreparedTurn>& turns,
                                                               const FrozenBatch& frozen, const at::Tensor& logits,
                                                               std::int64_t step, Clock::time_point t0,
                                                               std::int64_t pass_turns) {
  rl::GroupSample sample;
  {
    at::NoGradGuard no_grad;
    std::lock_guard<std::mutex> lock(serving_mutex);                 // the generator
    sample = rl::sample_groups(logits.to(at::kCPU), sampler, gen);  // the generator is a CPU one
  }
  const auto log_probs = sample.log_probs.to(at::kCPU).to(at::kFloat);
  const auto candidates = sample.candidates.to(at::kCPU);
  const auto displayed = sample.displayed.to(at::kCPU);

  std::vector<Decision> decisions;
  std::vector<Turn> decided;
  for (std::size_t b = 0; b < turns.size(); ++b) {
    const auto row = static_cast<std::int64_t>(b);
    Turn turn;
    turn.id = turns[b].id;
    turn.session = session;
    turn.key = turn_key(session, turn.id);
    // Its own rows; copied out of a batch so that a kept turn does not hold the whole batch alive.
    turn.hidden = turns.size() == 1 ? frozen.hidden[0] : frozen.hidden[row].slice(0, 0, frozen.lengths[b]).clone();
    turn.logp_old = log_probs[row].clone();
    for (std::int64_t g = 0; g < candidates.size(1); ++g) turn.candidates.push_back(candidates[row][g].item<std::int64_t>());
    turn.shown = static_cast<int>(displayed[row].item<std::int64_t>());

    Decision d;
    d.id = turn.id;
    d.emotion_index = static_cast<int>(turn.candidates[static_cast<std::size_t>(turn.shown)]);
    d.emotion = label_names[static_cast<std::size_t>(d.emotion_index)];
    for (auto c : turn.candidates) {
      d.candidate_ids.push_back(static_cast<int>(c));
      d.candidates.push_back(label_names[static_cast<std::size_t>(c)]);
    }
    d.shown = turn.shown;
    d.labels = label_names;
    const auto probs = turn.logp_old.exp();
    for (std::int64_t k = 0; k < probs.size(0); ++k) d.probs.push_back(probs[k].item<double>());
    d.policy_step = step;
    d.truncated = frozen.truncated[b];
    d.pass_turns = pass_turns;
    decisions.push_back(std::move(d));
    decided.push_back(std::move(turn));
  }

  std::lock_guard<std::mutex> lock(m);
  for (const auto& d : decisions) book.check_unused(d.id);  // by a decision of another thread meanwhile
  const double latency = ms_since(t0);
  for (std::size_t b = 0; b < decided.size(); ++b) {
    auto& turn = decided[b];
    auto& d = decisions[b];
    const auto& p = turns[b];
    turn.seq = book.next_seq();
    d.latency_ms = latency;
    TurnRecord record;
    record.session = session;
    record.id = d.id;
    record.seq = turn.seq;
    record.human = p.human;
    record.robot = p.robot;
    record.text = p.text;
    record.candidates = d.candidates;
    record.candidate_ids = turn.candidates;
    record.shown = d.shown;
    record.emotion = d.emotion;
    for (std::int64_t k = 0; k < turn.logp_old.size(0); ++k) record.logp.push_back(turn.logp_old[k].item<double>());
    record.policy_step = step;
    record.truncated = d.truncated;
    record.latency_ms = d.latency_ms;
    record.batch = pass_turns;
    record.no_update = options.no_update;
    log_record(record);  // on record first: a failed write changes nothing for this turn
    book.add_decided(std::move(turn));
  }
  return decisions;
}

std::vector<FeedbackOutcome> EmotionManager::Impl::feedback(const std::vector<Answer>& answers) {
  // 1. Every answer checked and its record appended, in order; nothing changes in memory yet.
  std::vector<FeedbackOutcome> out(answers.size());
  std::vector<std::size_t> recorded;  // indices of the answers whose records were appended
  std::uint64_t log_position = 0;     // the end of the last record
  std::exception_ptr failed;          // a log write that failed: the answers before it stand, none is acknowledged
  {
    std::lock_guard<std::mutex> lock(m);
    std::unordered_set<std::string> in_batch;
    for (std::size_t i = 0; i < answers.size(); ++i) {
      try {
        if (in_batch.count(answers[i].id))
          throw OnlineError("already_answered", "turn '" + answers[i].id + "' already has its answer");
        out[i] = record_answer_locked(answers[i], log_position);
        in_batch.insert(answers[i].id);
        recorded.push_back(i);
      } catch (const OnlineError& e) {
        out[i] = e;
      } catch (...) {
        failed = std::current_exception();
        break;
      }
    }
  }
  // 2. Durable before acknowledged, and before an update may apply them: one sync for the batch.
  if (log && log_position > 0 && options.answer_durability == AnswerDurability::kDisk && !failed)
    log->sync_through(log_position);
  // 3. Each answer takes effect in order, as if given alone (an update may start after any of them).
  std::unique_lock<std::mutex> lock(m);
  for (const std::size_t i : recorded) apply_answer_locked(std::get<FeedbackResult>(out[i]), lock);
  if (failed) std::rethrow_exception(failed);
  return out;
}

FeedbackResult EmotionManager::Impl::record_answer_locked(const Answer& a, std::uint64_t& log_position) {
  const std::string& id = a.id;
  if (finished) throw OnlineError("bad_request", "the session is finished");
  const auto& waiting = book.waiting(id);
  const auto G = static_cast<std::int64_t>(waiting.candidates.size());
  const auto shown = waiting.candidates[static_cast<std::size_t>(waiting.shown)];
  auto cands = at::tensor(waiting.candidates, at::kLong).view({1, G});
  auto rewards = rl::similarity_rewards(cands, at::tensor(std::vector<std::int64_t>{shown}, at::kLong),
                                        at::full({1}, a.approved, at::kBool), similar)[0];
  FeedbackResult r;
  r.id = id;
  r.approved = a.approved;
  for (std::int64_t g = 0; g < G; ++g) r.rewards.push_back(rewards[g].item<double>());
  FeedbackRecord record;
  record.session = waiting.session;
  record.id = id;
  record.approved = a.approved;
  record.emotion = label_names[static_cast<std::size_t>(shown)];
  record.rewards = r.rewards;
  record.no_update = options.no_update;  // never rebuilt into a learning run's buffer
  if (log) log_position = log->append(to_json(record));  // the answer is on record before anything changes
  return r;
}

void EmotionManager::Impl::apply_answer_locked(FeedbackResult& r, std::unique_lock<std::mutex>& lock) {
  // Still waiting: only the dialogue thread answers or expires turns.
  Turn turn = book.take_answered(r.id, r.approved);
  if (options.no_update) return;
  book.buffer(std::move(turn));
  r.update_started = book.buffered() >= static_cast<std::size_t>(options.batch_turns);
  start_updates(lock);
  r.buffered = book.buffered();
}


// -------------------------------------------------------------------------------------------------

EmotionManager::EmotionManager(const OnlineOptions& options) : impl_(std::make_unique<Impl>(options)) {
  SessionRecord record;
  record.session = impl_->session;
  record.policy = options.policy_dir;
  record.fingerprint = impl_->loaded.fingerprint;
  record.checkpoint = impl_->report.checkpoint;
  record.policy_step = impl_->policy_step;
  record.rebuilt_turns = static_cast<std::int64_t>(impl_->report.rebuilt_turns);
  record.no_update = options.no_update;
  impl_->log_record(record);
}

EmotionManager::~EmotionManager() {
  try {
    finish();
  } catch (...) {
  }
}

const OpenReport& EmotionManager::open_report() const { return impl_->report; }
const OnlineOptions& EmotionManager::options() const { return impl_->options; }
const std::vector<std::string>& EmotionManager::labels() const { return impl_->label_names; }

Decision EmotionManager::decide(const std::string& human, const std::optional<std::string>& robot, const std::string& id) {
  return impl_->decide({TurnInput{human, robot, id}}).front();
}

std::vector<Decision> EmotionManager::decide_batch(const std::vector<TurnInput>& turns) { return impl_->decide(turns); }

// The logits of each manager's turns (`counts[j]` rows of `frozen` each, in order) and the policy
// step they were computed at: one pass through the adapted layers for all (policy::logits_across),
// every manager's serving_mutex held for it (taken in address order, so that two passes over
// overlapping managers cannot deadlock).
std::pair<std::vector<at::Tensor>, std::vector<std::int64_t>> EmotionManager::Impl::logits_across(
    const std::vector<Impl*>& impls, const std::vector<std::int64_t>& counts, const FrozenBatch& frozen) {
  auto order = impls;
  std::sort(order.begin(), order.end(), std::less<Impl*>());
  std::vector<std::unique_lock<std::mutex>> locks;
  for (auto* impl : order) locks.emplace_back(impl->serving_mutex);

  std::vector<policy::PolicyRows> rows;
  std::vector<std::int64_t> steps;
  std::int64_t begin = 0;
  for (std::size_t j = 0; j < impls.size(); ++j) {
    rows.push_back({impls[j]->loaded.policy.get(), &impls[j]->projections, begin, counts[j]});
    steps.push_back(impls[j]->published_step);
    begin += counts[j];
  }
  at::NoGradGuard no_grad;
  return {policy::logits_across(rows, frozen.hidden, frozen.mask, impls.front()->first), steps};
}

void EmotionManager::Impl::decide_group(const std::vector<Impl*>& impls, const std::vector<const std::vector<PreparedTurn>*>& turns,
                                       const std::vector<ManagerDecisions*>& out, Clock::time_point t0) {
  std::vector<std::string> texts;
  std::vector<std::int64_t> counts;
  for (const auto* t : turns) {
    for (const auto& turn : *t) texts.push_back(turn.text);
    counts.push_back(static_cast<std::int64_t>(t->size()));
  }
  const auto pass_turns = static_cast<std::int64_t>(texts.size());
  const auto fail_all = [&] {
    for (auto* o : out) o->error = std::current_exception();
  };
  FrozenBatch frozen;
  try {
    frozen = impls.front()->frozen_hidden(texts);
  } catch (...) {
    fail_all();
    return;
  }
  if (impls.size() == 1) {  // alone: exactly its own decide()
    try {
      out.front()->decisions = impls.front()->decide_prepared(*turns.front(), frozen, t0, pass_turns);
    } catch (...) {
      out.front()->error = std::current_exception();
    }
    return;
  }
  // The adapted layers across the members too: their frozen products once, each one's adapters on
  // its own rows, with every member's deciding copy held still meanwhile.
  std::vector<at::Tensor> logits;
  std::vector<std::int64_t> steps;
  try {
    std::tie(logits, steps) = logits_across(impls, counts, frozen);
  } catch (...) {
    fail_all();
    return;
  }
  std::int64_t begin = 0;
  for (std::size_t j = 0; j < impls.size(); ++j) {
    try {
      out[j]->decisions =
          impls[j]->decide_from_logits(*turns[j], rows_of(frozen, begin, counts[j]), logits[j], steps[j], t0, pass_turns);
    } catch (...) {
      out[j]->error = std::current_exception();
    }
    begin += counts[j];
  }
}

std::vector<ManagerDecisions> decide_across(const std::vector<ManagerTurns>& managers) {
  const auto t0 = Clock::now();
  detail::Deciding deciding;  // updates that yield wait for it
  std::set<const EmotionManager*> named;
  for (std::size_t i = 0; i < managers.size(); ++i) {
    if (managers[i].manager == nullptr) throw std::invalid_argument("decide_across: entry " + std::to_string(i) + " has no manager");
    if (!named.insert(managers[i].manager).second)
      throw std::invalid_argument("decide_across: entry " + std::to_string(i) + " names a manager of an earlier entry again");
  }
  std::vector<ManagerDecisions> out(managers.size());
  // Each manager's turns checked and given their ids: a refused turn is its manager's error alone.
  std::vector<std::vector<PreparedTurn>> prepared(managers.size());
  for (std::size_t i = 0; i < managers.size(); ++i) {
    if (managers[i].turns.empty()) continue;
    try {
      prepared[i] = managers[i].manager->impl_->prepare_turns(managers[i].turns);
    } catch (...) {
      out[i].error = std::current_exception();
    }
  }
  // Who can share a pass: the same frozen tensors (one SharedBase) below the same adapted layer.
  // A manager with a base of its own is a group of its own.
  std::map<std::pair<const void*, std::int64_t>, std::vector<std::size_t>> groups;
  for (std::size_t i = 0; i < managers.size(); ++i) {
    if (prepared[i].empty()) continue;
    const auto& impl = *managers[i].manager->impl_;
    const void* base = impl.options.shared_base ? static_cast<const void*>(impl.options.shared_base.get()) : &impl;
    groups[{base, impl.first}].push_back(i);
  }
  for (const auto& [key, members] : groups) {
    std::vector<EmotionManager::Impl*> impls;
    std::vector<const std::vector<PreparedTurn>*> turns;
    std::vector<ManagerDecisions*> results;
    for (const auto i : members) {
      impls.push_back(managers[i].manager->impl_.get());
      turns.push_back(&prepared[i]);
      results.push_back(&out[i]);
    }
    EmotionManager::Impl::decide_group(impls, turns, results, t0);
  }
  return out;
}

FeedbackResult EmotionManager::feedback(const std::string& id, bool approved) {
  auto outcome = std::move(impl_->feedback({Answer{id, approved}}).front());
  if (auto* e = std::get_if<OnlineError>(&outcome)) throw *e;
  return std::get<FeedbackResult>(std::move(outcome));
}

std::vector<FeedbackOutcome> EmotionManager::feedback_batch(const std::vector<Answer>& answers) {
  if (answers.empty()) return {};
  return impl_->feedback(answers);
}

std::vector<double> EmotionManager::probabilities(const std::string& human, const std::optional<std::string>& robot) {
  auto& impl = *impl_;
  detail::Deciding deciding;  // updates that yield wait for it
  auto hidden = impl.frozen_hidden(turn_text(human, robot).text).unsqueeze(0);
  auto mask = at::ones({1, hidden.size(1)}, at::TensorOptions().dtype(at::kLong).device(hidden.device()));
  at::NoGradGuard no_grad;
  std::lock_guard<std::mutex> lock(impl.serving_mutex);
  auto p = at::softmax(impl.loaded.policy->logits_from(hidden, mask, impl.first, impl.projections) / impl.sampler.temperature, -1)[0]
               .to(at::kCPU).to(at::kDouble);
  return std::vector<double>(p.data_ptr<double>(), p.data_ptr<double>() + p.numel());
}

void EmotionManager::log_extra(const nlohmann::json& record) {
  if (!record.is_object() || !record.contains("type"))
    throw std::invalid_argument("log_extra: a record is a JSON object with a \"type\"");
  auto r = record;
  r["session"] = impl_->session;
  // One of the log's own types (a tutor's record, a questionnaire) is checked and written in its
  // one form; another tool's record goes in as it is, with the version and the session.
  if (const auto typed = parse_log_record(r, "log_extra")) {
    impl_->log_record(*typed);
    return;
  }
  r["v"] = kLogFormatVersion;
  impl_->log_record(r);
}

void EmotionManager::save() {
  if (impl_->options.no_update || !impl_->store) return;
  impl_->wait_idle();
  std::lock_guard<std::mutex> lock(impl_->train_mutex);
  impl_->write_checkpoint_locked();
}

std::string EmotionManager::export_policy(const std::string& out_dir, bool merge) {
  auto& impl = *impl_;
  std::lock_guard<std::mutex> lock(impl.serving_mutex);
  auto& s = *impl.loaded.policy;
  // The base comes from the policy's directory again: the deciding copy keeps some frozen weights
  // only in oneDNN's packed layout. The fingerprint proves it is the base this session learned on.
  auto base = policy::load_policy(impl.loaded.dir, "cpu");
  if (base.fingerprint != impl.loaded.fingerprint)
    throw std::runtime_error("cannot export: " + impl.loaded.dir + " changed since this session loaded it (fingerprint " +
                             base.fingerprint + ", loaded " + impl.loaded.fingerprint + ")");
  auto copy = base.policy;
  {
    at::NoGradGuard no_grad;
    if (merge) {
      std::map<std::string, nn::LoraLinear> targets;
      for (auto& [name, lin] : copy->lora_layers()) targets.emplace(name, lin);
      for (auto& [name, lin] : s.lora_layers())
        if (name != "trainable_classifier" && lin->has_adapter()) targets.at(name)->weight.add_(lin->delta_weight().to(at::kCPU));
      if (s.trainable_classifier) {
        copy->classifier->weight.copy_(s.trainable_classifier->weight);
        copy->classifier->bias.copy_(s.trainable_classifier->bias);
      }
    }
  }
  const auto spm = (fs::path(impl.loaded.dir) / "spm.model").string();
  const auto fingerprint = policy::save_policy(*copy, spm, impl.loaded.labels, impl.loaded.max_length, out_dir);
  if (!merge)
    policy::save_adapters(s, impl.adapter_options, (fs::path(out_dir) / "adapters").string(), out_dir, fingerprint);
  return fingerprint;
}

Stats EmotionManager::Impl::stats_locked() const {
  Stats s;
  s.session = session;
  s.this_session = book.session_counts();
  s.all_sessions = book.all_counts();
  s.updates = policy_step;
  s.applied_turns = applied_turns;
  s.buffered = book.buffered();
  s.pending = book.pending();
  s.last_kl = last_kl;
  s.update_running = running;
  s.log_syncs = log ? log->syncs() : 0;
  return s;
}

Stats EmotionManager::stats() const {
  std::lock_guard<std::mutex> lock(impl_->m);
  return impl_->stats_locked();
}

void EmotionManager::on_update(std::function<void(const UpdateReport&)> callback) {
  std::lock_guard<std::mutex> lock(impl_->m);
  impl_->callback = std::move(callback);
}

Stats EmotionManager::finish() {
  auto& impl = *impl_;
  {
    std::lock_guard<std::mutex> lock(impl.m);
    if (impl.finished) {  // again: what the first call said, now
      auto s = impl.stats_locked();
      s.checkpoint_error = impl.finish_error;
      return s;
    }
  }
  impl.wait_idle();
  {
    std::lock_guard<std::mutex> lock(impl.m);
    impl.stopping = true;
  }
  impl.work_cv.notify_all();
  if (impl.worker.joinable()) impl.worker.join();
  std::string error;
  try {
    save();
  } catch (const std::exception& e) {
    error = e.what();
  }
  auto s = stats();
  s.checkpoint_error = error;
  {
    std::lock_guard<std::mutex> lock(impl.m);
    impl.finished = true;
    impl.finish_error = error;
    impl.callback = nullptr;  // the caller's callback may capture what is about to go away
  }
  try {
    EndRecord record;
    record.session = s.session;
    record.turns = s.this_session.turns;
    record.answered = s.this_session.answered;
    record.approved = s.this_session.approved;
    record.updates = s.updates;
    record.buffered = static_cast<std::int64_t>(s.buffered);
    record.checkpoint_error = error;
    impl.log_record(record);
  } catch (const std::exception&) {
  }
  return s;
}

}  // namespace grpo::online
