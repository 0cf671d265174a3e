#pragma once
/// \file
/// The online emotion manager: decide an emotion per dialogue turn, learn from yes/no answers
/// (torch-free facade; the engine is in src/online). See docs/online.md and docs/protocol.md.
///
/// Each turn the policy (the SFT model plus LoRA adapters and a trained head copy) samples a group
/// of G candidate emotions, one is shown, and the answer about it scores every candidate with the
/// similarity-aware reward. Answered turns wait in a buffer; when it holds `batch_turns` of them
/// (more, up to `max_batch_turns`, when the learner fell behind), a GRPO update (clipped surrogate + KL to the frozen SFT policy) runs in a background thread on a
/// private copy of the trainable tensors, which is then published to the deciding copy in one short
/// locked copy: decide() never waits for an update. After every update the state directory gets a
/// checkpoint (adapters in PEFT layout, optimizer, RNG, counters) and the update is logged.
///
/// Thread safety: decide(), feedback(), save(), stats() and finish() may be called from one thread
/// at a time (the dialogue thread); save() may also run on another thread beside the dialogue
/// thread's calls (it waits for the running update and writes a checkpoint, as the update thread
/// does), but not beside finish(). The update callback runs on the update thread.
///
/// Example:
///
///     grpo::online::OnlineOptions options;
///     options.policy_dir = "models/default/policy";
///     options.init_adapters = "models/default/grpo";   // continue the offline GRPO model
///     options.state_dir = "robot-state";
///     grpo::online::EmotionManager manager(options);
///     auto d = manager.decide("Should we draw a circle?", "Together? Yes! Let's color them!");
///     show_on_robot(d.emotion);
///     manager.feedback(d.id, /*approved=*/true);        // may start an update in the background
///     manager.finish();                                 // waits for it, checkpoints, closes the log

#include "grpo/rl/choices.hpp"
#include "grpo/runtime.hpp"

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace grpo::online {

class EmotionManager;
class SharedBase;
class UpdateThread;

/// When feedback() acknowledges an answer (returns). A person's answers are the one thing the
/// system cannot recompute, so by default they are on disk first.
enum class AnswerDurability {
  kDisk,  ///< after its log record is on disk (fdatasync; answers given together share one): a power cut loses no acknowledged answer
  kOs,    ///< once the operating system has it (write(2)): a killed process loses nothing, a power cut may lose the last answers
};
/// "disk" | "os"; anything else throws std::invalid_argument naming the accepted values.
AnswerDurability parse_answer_durability(const std::string& name);
const char* answer_durability_name(AnswerDurability durability);
/// {"disk", "os"}: the names parse_answer_durability takes.
std::vector<std::string> answer_durability_names();

/// Settings of an online run. The defaults are those that measured best on the natural kit's dev
/// split (docs/online.md "Learning from every answer"): G = 4 distinct candidates, the most probable
/// shown, the all-classes objective with unscaled advantages, 32 replayed turns per update, KL
/// coefficient 0.04, learning rate 5e-3; LoRA on the top two layers, an update batch of 8 turns. The
/// paper's Experiment 2 is use_paper_learner() (grpo online --paper-learner).
struct OnlineOptions {
  std::string policy_dir;       ///< the SFT policy directory (also the frozen reference)
  std::string init_adapters;    ///< adapters to start from (e.g. offline GRPO's); "" = fresh ones
  std::string state_dir;        ///< checkpoints; "" only with no_update (nothing is saved)
  std::string log_path;         ///< interaction log; "" = STATE/log.jsonl, or none with no_update

  std::int64_t group_size = 4;        ///< G candidates per turn
  double temperature = 1.0;           ///< sampling softmax(logits / T)
  /// Which candidate is shown: most-probable (the default, docs/online.md "Learning from every
  /// answer"), uniform (the paper) or sampled (in proportion to its probability).
  rl::DisplayRule display = rl::DisplayRule::kMostProbable;
  int batch_turns = 8;                ///< answered turns per update
  /// A learner that fell behind (turns answered faster than updates run) takes every waiting turn,
  /// up to this many, into its next update: each update's fixed cost (the checkpoint) is paid once
  /// for several batches, which slows the backlog's growth (it does not bound it when every turn
  /// costs the learner more than the time between turns; docs/reliability.md). Fewer optimizer
  /// steps per turn then, and a discarded update (a non-finite loss) drops all its turns.
  /// 0 = 4 x batch_turns; batch_turns = fixed batches. With sync_updates every update holds
  /// batch_turns turns.
  int max_batch_turns = 0;
  int update_epochs = 4;              ///< optimizer passes over each batch
  double learning_rate = 5e-3;        ///< AdamW (docs/online.md: how it was chosen)
  double weight_decay = 0.0;
  double max_grad_norm = 1.0;         ///< <= 0: no clipping
  double clip_epsilon = 0.2;
  double kl_coef = 0.04;              ///< beta (the paper's online value)
  /// How advantages are scaled (grpo/rl/loss.hpp): none (the default: a confident policy gets small
  /// advantages, not ever larger ones; docs/online.md "Advantage scaling"), group (the paper) or batch.
  rl::AdvantageScaling scale_rewards = rl::AdvantageScaling::kNone;
  /// sampled: the paper's loss over the G sampled candidates; all-classes: the answer about the
  /// shown class scores every class, and the update maximises the exact expectation over classes
  /// under the decision-time policy (grpo/rl/loss.hpp grpo_loss_all_classes).
  rl::GrpoObjective objective = rl::GrpoObjective::kAllClasses;
  /// How the G candidates are drawn: sampled (independently from the policy, the paper; a confident
  /// policy draws one class G times, all G rewards are equal and the turn carries no gradient) or
  /// distinct (without replacement: G different classes, each drawn in proportion to its
  /// probability among those not drawn yet; needs G <= the number of classes).
  rl::CandidateDraw candidates = rl::CandidateDraw::kDistinct;
  /// Replay: each update also trains on up to this many earlier answered turns of this state, drawn
  /// uniformly from the last `replay_memory` applied ones (their frozen-layer outputs stay in memory:
  /// about L x H x 4 bytes a turn; rebuilt from the interaction log when a state is opened, so a new
  /// session keeps learning from old answers). 0 = only the new turns (the paper). An update
  /// minimises the new turns' loss plus the replayed turns' loss, each the mean over its own turns,
  /// so that replay adds what earlier answers said without diluting the new ones. A replayed turn
  /// was decided by an older policy: the sampled objective weighs it by the clipped importance ratio
  /// against its decision-time probabilities; the all-classes objective, an exact expectation over
  /// the classes, scores it under the policy at the start of the update (ratios start at 1).
  int replay_turns = 32;
  int replay_memory = 256;
  std::string reward_config;          ///< similarity relation JSON; "" = the paper's six clusters
  int feedback_window = 32;           ///< turns a decision waits for its answer
  std::int64_t lora_rank = 8, top_layers = 2;  ///< fresh adapters only
  double lora_alpha = 8;
  bool sync_updates = false;          ///< run each update before returning from feedback() (reproducible)
  /// Decisions first: while a decision of any manager of this process computes, this manager's
  /// update pauses at its next libtorch operation, so that the decision has every core (an update
  /// loses about one operation's time per decision, and its results do not change). false: the
  /// two share the cores.
  bool yield_to_decisions = true;
  /// When decisions never stop (a loaded server), an update still keeps this share of the wall
  /// time (0 < share < 1), running beside the decisions once it has waited 1 s plus
  /// (1 / share - 1) times what it has run: learning slows under load but never stops.
  double update_min_share = 0.25;
  /// When an answer is acknowledged (docs/reliability.md measures what each costs). Whatever this
  /// says, a checkpoint is written only after the log records of the answers it applied are on disk.
  AnswerDurability answer_durability = AnswerDurability::kDisk;
  bool no_update = false;             ///< evaluate only: never train, never write the state
  std::uint64_t seed = 1;             ///< sampling RNG of a new state (a resumed state restores its own)
  std::string device = "cpu";
  int num_threads = 0;                ///< libtorch intra-op threads; 0 = OMP_NUM_THREADS, else one per core
  MatmulKernels kernels = MatmulKernels::kAuto;  ///< matmul kernels (grpo/runtime.hpp)
  /// Storage of the word-embedding table (grpo/runtime.hpp EmbeddingStorage): float16 halves its
  /// memory, float32 keeps it exact.
  EmbeddingStorage embeddings = EmbeddingStorage::kFloat16;
  /// The frozen linear layers' packed weights (grpo/runtime.hpp Precision): float32 (exact) or
  /// bfloat16 (opt-in: about twice as fast a decision at base size, probabilities move by about 1e-2;
  /// CPU with oneDNN kernels only; docs/performance.md).
  Precision precision = Precision::kFloat32;
  /// Run this manager's updates on a thread shared with other managers (grpo/online/update_thread.hpp;
  /// grpo serve: one learner for every user) instead of a thread of its own; null = its own.
  std::shared_ptr<UpdateThread> update_thread;
  /// Decide and learn with this process-wide copy of the policy's frozen weights
  /// (grpo/online/shared_base.hpp; grpo serve: one for every user) instead of loading the policy
  /// again; it must have been loaded with this policy_dir, device, kernels, embeddings and
  /// precision. null = load its own.
  std::shared_ptr<const SharedBase> shared_base;
};

/// The paper's Experiment 2 learner in `o`: G = 4 candidates sampled independently, one shown
/// uniformly, the sampled objective with group-scaled advantages, no replay, the paper's KL
/// coefficient 0.04, and learning rate 5e-3 (the paper gives none online: the library's rate before;
/// grpo online --paper-learner); every other field is left as it is.
void use_paper_learner(OnlineOptions& o);

/// What decide() returns.
struct Decision {
  std::string id;                       ///< the turn's id (given, or assigned: "s3-t17")
  std::string emotion;                  ///< display name of the shown candidate
  int emotion_index = 0;
  std::vector<std::string> candidates;  ///< display names of the G candidates
  std::vector<int> candidate_ids;
  int shown = 0;                        ///< index into candidates
  std::vector<std::string> labels;      ///< display names of every class, in class order
  std::vector<double> probs;            ///< the policy's probabilities over the classes
  std::int64_t policy_step = 0;         ///< updates published when the decision was made
  bool truncated = false;               ///< the turn was longer than the policy's max_length
  double latency_ms = 0;
  /// Turns that went through the frozen layers in the same pass as this one: this manager's
  /// (decide_batch) and other managers' (decide_across); 1 for a turn decided alone.
  std::int64_t pass_turns = 1;
};

/// One turn of decide_batch().
struct TurnInput {
  std::string human;
  std::optional<std::string> robot;
  std::string id;  ///< "" = assigned
};

/// One manager's pending turns for decide_across().
struct ManagerTurns {
  EmotionManager* manager = nullptr;
  std::vector<TurnInput> turns;
};

/// What decide_across() made of one manager's turns.
struct ManagerDecisions {
  std::vector<Decision> decisions;  ///< in the turns' order; empty when `error` is set
  /// Why none (or not all) of them was decided, exactly as decide_batch() would have thrown it: an
  /// OnlineError when a turn was refused (none of this manager's turns was decided), another
  /// exception for a log write that failed part-way (the turns logged before it are pending).
  std::exception_ptr error;
};

/// What feedback() returns.
struct FeedbackResult {
  std::string id;
  bool approved = false;
  std::vector<double> rewards;  ///< one per candidate
  std::size_t buffered = 0;     ///< answered turns waiting for an update
  bool update_started = false;  ///< this answer completed a batch (its update runs now, or after the running one)
};

/// One GRPO update, reported after its checkpoint is on disk.
struct UpdateReport {
  std::int64_t step = 0;     ///< updates applied so far (all sessions)
  std::int64_t turns = 0;    ///< answered turns applied so far (all sessions)
  std::int64_t batch = 0;    ///< turns in this update
  double loss = 0, kl = 0, kl_max = 0, clip_frac = 0, entropy = 0, zero_std_frac = 0, grad_norm = 0;
  double reward_mean = 0, ms = 0;
  std::int64_t replayed = 0;        ///< earlier turns replayed in this update, besides the `batch` new ones
  std::int64_t gradient_turns = 0;  ///< turns (new and replayed) whose rewards differ between candidates
  bool discarded = false;    ///< the loss or a gradient was not finite: nothing was published or saved
  std::string error;         ///< why it was discarded, or why its checkpoint failed
  /// Where `ms` went (milliseconds): the batch put together (frozen outputs, rewards, advantages),
  /// the reference's pass (adapters off, over the turns that have no reference yet: each turn's is
  /// computed by the first update that trains on it and kept, so replayed turns need none), each optimizer pass (forward, loss, backward, clipping,
  /// AdamW), the new adapters copied into the deciding policy, the checkpoint written (its fsyncs
  /// included). grpo bench reports them (docs/performance.md). The parts include the time the
  /// update waited for decisions (OnlineOptions::yield_to_decisions): `paused`, in `pauses` waits.
  struct Times {
    double prepare = 0, reference = 0, publish = 0, checkpoint = 0;
    std::vector<double> passes;
    double paused = 0;
    std::int64_t pauses = 0;
  } times;
};

/// One answer of feedback_batch().
struct Answer {
  std::string id;
  bool approved = false;
};

/// Counters for stats(); approval counts answered turns only.
struct Counts {
  std::int64_t turns = 0, answered = 0, approved = 0;
  double approval() const { return answered > 0 ? static_cast<double>(approved) / static_cast<double>(answered) : 0.0; }
};

struct Stats {
  std::int64_t session = 0;
  Counts this_session, all_sessions;
  std::int64_t updates = 0;       ///< policy step
  std::int64_t applied_turns = 0; ///< answered turns the updates have applied (all sessions)
  std::size_t buffered = 0;       ///< answered turns not yet applied
  std::size_t pending = 0;        ///< turns waiting for an answer
  double last_kl = 0;             ///< KL to the reference at the last update
  bool update_running = false;
  std::uint64_t log_syncs = 0;    ///< fdatasync calls on the log this session (answers made durable, checkpoints)
  std::string checkpoint_error;   ///< finish(): why the final checkpoint could not be written ("" = written)
};

/// A request the manager refuses; `code` is one of: empty_utterance, duplicate_id, unknown_turn,
/// expired, already_answered, bad_request.
class OnlineError : public std::runtime_error {
 public:
  OnlineError(std::string code, const std::string& message) : std::runtime_error(message), code_(std::move(code)) {}
  const std::string& code() const { return code_; }

 private:
  std::string code_;
};

/// What feedback_batch() made of one answer: its result, or why it was refused.
using FeedbackOutcome = std::variant<FeedbackResult, OnlineError>;

/// What opening a state found.
struct OpenReport {
  std::int64_t session = 1;         ///< this session's number
  std::int64_t checkpoint = 0;      ///< the checkpoint loaded (0: a new state)
  std::vector<std::string> notes;   ///< fallbacks, a repaired log, rebuilt turns: one line each
  std::size_t rebuilt_turns = 0;    ///< answered turns put back into the buffer from the log
  std::string fingerprint;          ///< of the SFT policy
};

/// The seed of one user's new state among many that share a `seed` (grpo serve: every user gets
/// their own sampling and adapter draws, not the same candidates for the same turns): a 64-bit mix
/// of `seed` and the user's name, the same in every run.
std::uint64_t user_seed(std::uint64_t seed, const std::string& user);

/// The policy directory a state was trained on, as recorded in its newest readable checkpoint;
/// throws std::runtime_error when the directory holds no checkpoint.
std::string state_policy_dir(const std::string& state_dir);

class EmotionManager {
 public:
  /// Loads the policy, the adapters and the state (a new one when `state_dir` has no checkpoint)
  /// and opens a new session. Throws std::runtime_error naming the file and the problem (a state made
  /// for another policy, adapters for another base, a malformed log line before the last, ...).
  explicit EmotionManager(const OnlineOptions& options);
  ~EmotionManager();  ///< finish() when not done yet (errors are swallowed: call finish() to see them)
  EmotionManager(const EmotionManager&) = delete;
  EmotionManager& operator=(const EmotionManager&) = delete;

  const OpenReport& open_report() const;
  const OnlineOptions& options() const;
  /// Display names of the classes, in class order.
  const std::vector<std::string>& labels() const;

  /// Chooses the emotion for a turn. `robot` absent: the input is "HUMAN: {human} ROBOT:". An empty
  /// `id` gets one assigned. Throws OnlineError (empty_utterance, duplicate_id).
  Decision decide(const std::string& human, const std::optional<std::string>& robot = std::nullopt,
                  const std::string& id = "");
  /// Decides several pending turns at once (several robots or users waiting, as in `grpo serve`):
  /// one forward pass over the turns right-padded to the longest, so the frozen layers' weights are
  /// streamed once for all of them. Each decision equals deciding its turn alone (probabilities to
  /// float32 rounding, 1e-5; the candidates are drawn from the same generator, in turn order, but
  /// from one batched draw, so a batch and single calls sample differently). Every turn is checked
  /// before any is decided: one bad turn (empty utterance, an id used before or twice in the batch)
  /// throws OnlineError and decides none. Returns the decisions in the turns' order; each
  /// latency_ms is the batch's. A log write that fails part-way throws: the turns logged before it
  /// are decided and pending (answerable by their ids), the rest are not.
  std::vector<Decision> decide_batch(const std::vector<TurnInput>& turns);
  /// The current policy's probabilities over the classes for a turn, without sampling, logging or
  /// any other effect (for evaluation and display).
  std::vector<double> probabilities(const std::string& human, const std::optional<std::string>& robot = std::nullopt);
  /// The answer about turn `id`'s shown emotion. Returns once the answer is durable as
  /// OnlineOptions::answer_durability says (by default: its log record is on disk). Throws
  /// OnlineError (unknown_turn, expired, already_answered) and std::runtime_error when the log
  /// cannot be written or synced (the answer is then not acknowledged; the log refuses further
  /// records after a failed sync, see grpo/online/interaction_log.hpp). May start an update (in the
  /// background unless sync_updates).
  FeedbackResult feedback(const std::string& id, bool approved);
  /// Several answers that arrived together (a client that sent them back to back): each is taken
  /// as feedback() would take it, in order, and one log sync makes them all durable. A refused
  /// answer (unknown_turn, ...) is returned as its OnlineError and does not stop the others. A log
  /// write or sync that fails throws std::runtime_error: none of the batch is acknowledged (the
  /// answers recorded before the failure are answered in memory; asked again they are
  /// already_answered).
  std::vector<FeedbackOutcome> feedback_batch(const std::vector<Answer>& answers);
  /// Appends a record of the caller's to the interaction log (e.g. a simulated tutor's truth); the
  /// session number is added. `record` must be a JSON object with a "type"; one of the log's own
  /// types (grpo/online/log_records.hpp: "tutor", "questionnaire", ...) is checked against its
  /// definition (std::runtime_error naming the field) and written in its one form, another type as
  /// it is with "v" added. Nothing without a log.
  void log_extra(const nlohmann::json& record);
  /// Waits for a running update and writes a checkpoint. Nothing happens with no_update.
  void save();
  Stats stats() const;
  /// Called on the update thread (or inside feedback() with sync_updates) after each update's
  /// checkpoint is on disk, and for discarded updates.
  void on_update(std::function<void(const UpdateReport&)> callback);
  /// Waits for a running update, checkpoints, logs the end of the session. Idempotent. A final
  /// checkpoint that cannot be written is reported in Stats::checkpoint_error, not thrown (the
  /// answers are in the log and come back at the next start).
  Stats finish();

  /// Writes the adapted policy as a policy directory (grpo/policy/policy_io.hpp): with `merge`, the
  /// LoRA updates folded into the encoder weights and the trained head copy as the head (a plain
  /// policy, usable wherever the SFT policy is); without, the SFT policy plus `OUT/adapters` (PEFT
  /// layout). Returns the fingerprint of the policy written.
  std::string export_policy(const std::string& out_dir, bool merge = true);

  /// Test hooks. The environment variable GRPO_TEST_SLOW_UPDATE_MS makes every update sleep that
  /// long; GRPO_TEST_KILL_AT=update|checkpoint-files|before-current|after-current makes the process
  /// SIGKILL itself at that point (see docs/online.md).

 private:
  friend std::vector<ManagerDecisions> decide_across(const std::vector<ManagerTurns>& managers);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Decides the pending turns of several managers (several users of grpo serve) together: the
/// managers that share one SharedBase (and adapt the same top layers) run all their turns through
/// the frozen layers in one pass, on the real tokens only (no padding), so those layers' weights
/// are streamed once for everybody; the adapted layers too run once for all of them
/// (policy::logits_across: their frozen products over every row, each manager's adapters and
/// attention over its own rows), then each manager's head, sampled with its own generator and
/// logged in its own log. Each decision equals what
/// decide_batch() of its manager's turns would give (probabilities to float32 rounding, 1e-5; the
/// candidates are drawn from the manager's generator exactly as decide_batch() draws them), and its
/// pass_turns (and its log record's "batch") counts every turn of the pass. A manager with its own
/// copy of the base makes a pass of its own. One manager's refused turn or failed log write is its
/// own ManagerDecisions::error and never stops the others. Results are in the entries' order; an
/// entry without turns gets no decisions. Each manager's thread rule holds: call it from the thread
/// that drives all of them. Throws std::invalid_argument for an entry without a manager or a
/// manager named twice (nothing decided).
std::vector<ManagerDecisions> decide_across(const std::vector<ManagerTurns>& managers);

}  // namespace grpo::online
