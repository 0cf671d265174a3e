// grpo online: the live learning loop over stdin (JSONL for programs, a prompt for a person) and
// grpo export: the adapted policy of an online state as a policy directory. See docs/protocol.md.

#include "commands.hpp"
#include "choice_option.hpp"
#include "durability_option.hpp"
#include "stop_signals.hpp"
#include "questionnaire_prompt.hpp"

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/protocol.hpp>
#include <grpo/online/session.hpp>

#include <nlohmann/json.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <variant>
#include <vector>
#include <unistd.h>

namespace grpo::apps {
namespace {

using nlohmann::json;

struct OnlineArgs {
  online::OnlineOptions o;
  std::string mode = "auto";
  std::string questionnaire;  // interactive: asked every `every_turns` turns and/or at the end of every `every_sessions`-th session
  int every_turns = 0, every_sessions = 0;
};

// Set by SIGINT / SIGTERM: the loop stops reading, finishes the update, saves and exits 0.
std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

// Reads one line from stdin with read(2), so that a signal interrupts it (std::getline retries).
// Returns false at end of input or on interruption. A line longer than kMaxLineBytes is not held:
// its bytes are dropped up to its end, and it comes back as "" with `too_long` set (when given).
constexpr std::size_t kMaxLineBytes = 256 * 1024;
bool g_input_eof = false;

std::string too_long_message() {
  return "line longer than " + std::to_string(kMaxLineBytes) + " bytes (the most a request may have)";
}

std::string g_pending;  // read from stdin, not yet returned as lines

// Whether a whole line is already read (read_line() returns it without waiting for input).
bool line_ready() { return g_pending.find('\n') != std::string::npos; }

bool read_line(std::string& line, bool* too_long = nullptr) {
  std::string& pending = g_pending;
  static bool dropping = false;  // inside a line that is too long
  bool& eof = g_input_eof;
  if (too_long != nullptr) *too_long = false;
  for (;;) {
    const auto nl = pending.find('\n');
    if (nl != std::string::npos) {
      if (dropping) {
        pending.erase(0, nl + 1);
        dropping = false;
        line.clear();
        if (too_long != nullptr) *too_long = true;
        return true;
      }
      line = pending.substr(0, nl);
      pending.erase(0, nl + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      return true;
    }
    if (pending.size() > kMaxLineBytes) {
      pending.clear();
      dropping = true;
    }
    if (eof || g_interrupted) {
      if (eof && (dropping || !pending.empty()) && !g_interrupted) {  // a last line without '\n'
        line.swap(pending);
        pending.clear();
        if (dropping) {
          line.clear();
          dropping = false;
          if (too_long != nullptr) *too_long = true;
        }
        return true;
      }
      return false;
    }
    char buf[65536];
    const auto n = ::read(STDIN_FILENO, buf, sizeof buf);
    if (n > 0) pending.append(buf, static_cast<std::size_t>(n));
    else if (n == 0) eof = true;
    else if (errno != EINTR) eof = true;
  }
}

// One JSON object per line on stdout, whole lines only, flushed: replies from the dialogue thread
// and update events from the update thread never interleave.
class LineWriter {
 public:
  void write(const json& j) {
    const auto line = j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
    std::lock_guard<std::mutex> lock(mutex_);
    std::fwrite(line.data(), 1, line.size(), stdout);
    std::fflush(stdout);
  }

 private:
  std::mutex mutex_;
};

void run_jsonl(online::EmotionManager& manager) {
  LineWriter out;
  manager.on_update([&out](const online::UpdateReport& r) { out.write(online::update_event(r)); });
  out.write(online::ready_event(manager));
  online::ProtocolSession session(manager);
  // Each request is answered in order. Answers that arrived together (lines already read when
  // one is taken) are given to the manager as one batch, so that one log sync makes them durable
  // (not with --sync-updates, see below).
  std::int64_t line_no = 0;
  std::optional<online::Request> carried;  // a request read while gathering answers, not an answer
  std::string line;
  bool too_long = false;
  for (;;) {
    online::Request req;
    if (carried) {
      req = std::move(*carried);
      carried.reset();
    } else {
      if (!read_line(line, &too_long)) break;
      ++line_no;
      if (too_long) {
        out.write(online::error_reply("", line_no, "bad_request", too_long_message()));
        continue;
      }
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank lines are ignored
      try {
        req = online::parse_request(line);
      } catch (const std::exception& e) {
        out.write(online::error_reply_for(e, "", line_no));
        continue;
      }
    }
    if (req.type != online::RequestType::kFeedback) {
      out.write(session.serve({req, line_no}));
      continue;
    }
    // An answer: with the answers already read behind it, one batch.
    std::vector<online::NumberedRequest> answers{{req, line_no}};
    std::vector<std::pair<std::int64_t, json>> refused;  // lines that do not parse, answered after the batch
    // Not with --sync-updates: there each answer's update runs before the next line is read,
    // so that replies and update events come in the same order however stdin was chunked.
    const bool gather = !manager.options().sync_updates;
    while (gather && !carried && line_ready() && read_line(line, &too_long)) {
      ++line_no;
      if (too_long || line.find_first_not_of(" \t\r") == std::string::npos) {
        if (too_long) refused.emplace_back(line_no, online::error_reply("", line_no, "bad_request", too_long_message()));
        continue;
      }
      try {
        auto next = online::parse_request(line);
        if (next.type != online::RequestType::kFeedback) {
          carried = std::move(next);
          break;
        }
        answers.push_back({std::move(next), line_no});
      } catch (const std::exception& e) {
        refused.emplace_back(line_no, online::error_reply_for(e, "", line_no));
      }
    }
    const auto replies = session.answer(answers);
    for (std::size_t i = 0; i < replies.size(); ++i) {
      for (auto r = refused.begin(); r != refused.end() && r->first < answers[i].line;) {  // in line order
        out.write(r->second);
        r = refused.erase(r);
      }
      out.write(replies[i]);
    }
    for (const auto& r : refused) out.write(r.second);
  }
  const auto s = manager.finish();  // also drops the callback, which captures `out`
  auto summary = online::stats_reply(s, "summary");
  summary["interrupted"] = g_interrupted.load();
  if (!s.checkpoint_error.empty()) summary["checkpoint_error"] = s.checkpoint_error;
  out.write(summary);
  if (!s.checkpoint_error.empty()) throw std::runtime_error("the final checkpoint failed: " + s.checkpoint_error);
}

std::string percent(const online::Counts& c) {
  if (c.answered == 0) return "-";
  std::ostringstream os;
  os << std::fixed << std::setprecision(0) << 100.0 * c.approval() << "% (" << c.approved << "/" << c.answered << ")";
  return os.str();
}

// Asks the questionnaire and logs the answers (a "questionnaire" record; grpo report shows them over time).
void questionnaire_round(online::EmotionManager& manager, const study::Questionnaire& q) {
  const auto answers = ask_questionnaire(q, [](std::string& l) { return read_line(l); });
  if (!answers.empty()) manager.log_extra({{"type", "questionnaire"}, {"name", q.name()}, {"answers", answers}});
}

void run_interactive(online::EmotionManager& manager, const OnlineArgs& args) {
  std::optional<study::Questionnaire> questionnaire;
  if (!args.questionnaire.empty()) questionnaire = study::Questionnaire::load(args.questionnaire);
  std::mutex io;
  manager.on_update([&io](const online::UpdateReport& r) {
    std::lock_guard<std::mutex> lock(io);
    if (r.discarded)
      std::fprintf(stderr, "\n[update discarded: %s]\n", r.error.c_str());
    else
      std::fprintf(stderr, "\n[update %lld learned from %lld turns: KL %.3f, loss %.3f, %.0f ms]\n",
                   static_cast<long long>(r.step), static_cast<long long>(r.batch), r.kl, r.loss, r.ms);
  });
  const auto& report = manager.open_report();
  std::fprintf(stderr, "grpo online: session %lld, %lld updates so far. Type what the human says; "
                       "/end, Ctrl-D or Ctrl-C saves and exits.\n",
               static_cast<long long>(report.session), static_cast<long long>(manager.stats().updates));
  for (const auto& n : report.notes) std::fprintf(stderr, "note: %s\n", n.c_str());
  auto prompt = [&](const char* p) {
    std::lock_guard<std::mutex> lock(io);
    std::fputs(p, stderr);
    std::fflush(stderr);
  };
  std::string human, robot, answer;
  for (;;) {
    prompt("human> ");
    if (!read_line(human)) break;
    if (human.find_first_not_of(" \t") == std::string::npos) continue;
    if (human == "/end") break;  // ends the session with the input still open (for the questionnaire)
    prompt("robot (Enter: none)> ");
    if (!read_line(robot)) break;
    online::Decision d;
    try {
      d = manager.decide(human, robot.find_first_not_of(" \t") == std::string::npos ? std::nullopt
                                                                                     : std::optional<std::string>(robot));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s\n", e.what());
      continue;
    }
    {
      std::lock_guard<std::mutex> lock(io);
      std::printf("emotion: %s (p %.2f)   candidates:", d.emotion.c_str(), d.probs[static_cast<std::size_t>(d.emotion_index)]);
      for (std::size_t g = 0; g < d.candidates.size(); ++g)
        std::printf(" %s%s", d.candidates[g].c_str(), static_cast<int>(g) == d.shown ? "*" : "");
      std::printf("\n");
      std::fflush(stdout);
    }
    for (;;) {
      prompt("did it fit? [y/n, Enter skips] ");
      if (!read_line(answer)) break;
      std::optional<bool> a;
      try {
        a = online::parse_answer(answer);
      } catch (const std::invalid_argument&) {
        prompt("please answer y or n (or press Enter to skip)\n");
        continue;
      }
      try {
        if (a) manager.feedback(d.id, *a);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(io);
        std::fprintf(stderr, "error: %s\n", e.what());
      }
      break;
    }
    const auto s = manager.stats();
    {
      std::lock_guard<std::mutex> lock(io);
      std::fprintf(stderr, "[turns %lld · approval %s · updates %lld%s]\n", static_cast<long long>(s.this_session.turns),
                   percent(s.this_session).c_str(), static_cast<long long>(s.updates),
                   s.update_running ? " · learning..." : "");
    }
    if (questionnaire && args.every_turns > 0 && s.this_session.turns % args.every_turns == 0)
      questionnaire_round(manager, *questionnaire);
    if (g_interrupted) break;
  }
  // A terminal can still be read after Ctrl-D; a pipe cannot.
  if (g_input_eof && ::isatty(STDIN_FILENO) != 0) g_input_eof = false;
  if (questionnaire && args.every_sessions > 0 && manager.open_report().session % args.every_sessions == 0 &&
      !g_interrupted && !g_input_eof) {
    std::fprintf(stderr, "\nEnd of session %lld: the questionnaire.\n", static_cast<long long>(manager.open_report().session));
    questionnaire_round(manager, *questionnaire);
  }
  std::fprintf(stderr, "\nsaving...\n");
  const auto s = manager.finish();  // also drops the callback, which captures `io`
  if (!s.checkpoint_error.empty()) throw std::runtime_error("the final checkpoint failed: " + s.checkpoint_error);
  std::fprintf(stderr, "session %lld: %lld turns, approval %s; all sessions: approval %s; %lld updates\n",
               static_cast<long long>(s.session), static_cast<long long>(s.this_session.turns),
               percent(s.this_session).c_str(), percent(s.all_sessions).c_str(), static_cast<long long>(s.updates));
}

void run_online(const OnlineArgs& a) {
  on_stop_signals(on_interrupt);
  const bool interactive = a.mode == "interactive" || (a.mode == "auto" && ::isatty(STDIN_FILENO) != 0);
  online::EmotionManager manager(a.o);
  if (!interactive && !a.questionnaire.empty())
    throw std::invalid_argument("--questionnaire is asked on the terminal: it needs --mode interactive");
  if (interactive)
    run_interactive(manager, a);
  else
    run_jsonl(manager);
}

}  // namespace

void add_learner_options(CLI::App* cmd, online::OnlineOptions& o) {
  // First, so that the flags below, given with it, override it (CLI11 runs callbacks in this order).
  cmd->add_flag_callback("--paper-learner", [&o] { online::use_paper_learner(o); },
      "The paper's Experiment 2 learner: 4 sampled candidates, one shown uniformly, the sampled objective with "
      "group-scaled advantages, no replay, KL 0.04 (and lr 5e-3: the paper gives none online)");
  cmd->add_option("--group-size", o.group_size, "Candidates per turn (G)")->check(CLI::Range(2, 1000))->capture_default_str();
  add_choice_option(cmd, "--display", o.display, rl::display_rule_names(), rl::parse_display_rule, rl::display_rule_name,
                    "Which candidate is shown");
  cmd->add_option("--temperature", o.temperature, "Sampling temperature")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--batch", o.batch_turns, "Answered turns per update")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--max-update-batch", o.max_batch_turns, "Most answered turns in one update when the learner fell behind (0 = 4 x --batch)")
      ->check(CLI::Range(0, 1000000))->capture_default_str();
  cmd->add_option("--update-epochs", o.update_epochs, "Optimizer passes over each batch")->check(CLI::Range(1, 1000))->capture_default_str();
  cmd->add_option("--lr", o.learning_rate, "AdamW learning rate of online updates")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--max-grad-norm", o.max_grad_norm, "Gradient clipping (0: none)")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--kl-coef", o.kl_coef, "KL penalty to the reference (beta)")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--clip-eps", o.clip_epsilon, "Clipping range of the surrogate")->check(CLI::Range(1e-6, 0.999999))->capture_default_str();
  add_choice_option(cmd, "--scale-rewards", o.scale_rewards, rl::advantage_scaling_names(), rl::parse_advantage_scaling,
                    rl::advantage_scaling_name, "Advantage normalisation");
  cmd->add_option("--reward-config", o.reward_config, "Similarity-aware reward JSON")->check(CLI::ExistingFile);
  cmd->add_option("--feedback-window", o.feedback_window, "Turns a decision waits for its answer")
      ->check(CLI::Range(1, 1000000))->capture_default_str();
  add_choice_option(cmd, "--objective", o.objective, rl::objective_names(), rl::parse_objective, rl::objective_name,
                    "sampled (the paper: the G sampled candidates) or all-classes (one answer scores every class)");
  add_choice_option(cmd, "--candidates", o.candidates, rl::candidate_draw_names(), rl::parse_candidate_draw,
                    rl::candidate_draw_name, "sampled (independently, the paper) or distinct (G different classes)");
  cmd->add_option("--replay", o.replay_turns, "Earlier answered turns replayed in each update (0: none, the paper)")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  cmd->add_option("--replay-memory", o.replay_memory, "Applied turns kept for replay (the newest)")
      ->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--lora-r", o.lora_rank, "Rank of fresh adapters")->check(CLI::Range(1, 4096))->capture_default_str();
  cmd->add_option("--lora-alpha", o.lora_alpha, "Alpha of fresh adapters")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--top-layers", o.top_layers, "Encoder layers (from the top) of fresh adapters")
      ->check(CLI::Range(1, 1000))->capture_default_str();
}

void add_learning_options(CLI::App* cmd, online::OnlineOptions& o) {
  add_learner_options(cmd, o);
  cmd->add_flag("--sync-updates", o.sync_updates, "Run each update before the next decision (reproducible runs)");
  cmd->add_flag("!--no-yield", o.yield_to_decisions,
                "Let a running update share the cores with decisions (default: it pauses while one computes)");
  cmd->add_option("--update-share", o.update_min_share,
                  "Share of the wall time an update keeps while decisions never stop (after a 1 s allowance)")
      ->check(CLI::Range(0.01, 0.99))->capture_default_str();
  cmd->add_flag("--no-update", o.no_update, "Evaluate only: never learn, never write the state");
  add_answer_durability_option(cmd, o);
  cmd->add_option("--seed", o.seed, "Sampling seed of a new state")->check(non_negative_integer())->capture_default_str();
  cmd->add_option("--threads", o.num_threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer());
  add_choice_option(cmd, "--kernels", o.kernels, matmul_kernels_names(), parse_matmul_kernels, matmul_kernels_name,
                    "matmul kernels: auto (oneDNN when available), onednn or blas");
  add_choice_option(cmd, "--embeddings", o.embeddings, embedding_storage_names(), parse_embedding_storage,
                    embedding_storage_name, "Word-embedding storage: float16 (half the memory) or float32 (exact)");
  add_choice_option(cmd, "--precision", o.precision, precision_names(), parse_precision, precision_name,
                    "Frozen layers' weights: float32 (exact) or bfloat16 (faster, probabilities move by ~1e-2)");
}

void add_online_command(CLI::App& app) {
  auto a = std::make_shared<OnlineArgs>();
  auto& o = a->o;
  auto* cmd = app.add_subcommand("online", "Live online GRPO: decide an emotion per turn, learn from yes/no answers");
  cmd->add_option("--policy", o.policy_dir, "SFT policy directory (also the frozen reference)")
      ->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--init-adapters", o.init_adapters, "Adapters to start from (e.g. grpo train's output)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--state", o.state_dir, "State directory: checkpoints and log.jsonl (resumed when it exists)");
  cmd->add_option("--log", o.log_path, "Interaction log (JSONL); default STATE/log.jsonl (none with --no-update unless given)");
  cmd->add_option("--mode", a->mode, "jsonl, interactive, or auto (interactive on a terminal)")
      ->check(CLI::IsMember({"auto", "jsonl", "interactive"}))->capture_default_str();
  add_learning_options(cmd, o);
  cmd->add_option("--questionnaire", a->questionnaire, "Questionnaire JSON to ask during the run (interactive mode)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--every-turns", a->every_turns, "Ask the questionnaire after every N turns")->check(CLI::NonNegativeNumber);
  cmd->add_option("--every-sessions", a->every_sessions, "Ask it at the end of every N-th session (default 1 with --questionnaire)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([a] {
    if (a->o.state_dir.empty() && !a->o.no_update)
      throw std::invalid_argument("--state is required (only --no-update runs without one)");
    if (!a->questionnaire.empty() && a->every_turns == 0 && a->every_sessions == 0) a->every_sessions = 1;
    run_online(*a);
  });
}

void add_export_command(CLI::App& app) {
  struct Args {
    std::string state, output, policy;
    bool unmerged = false;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand("export", "Write the adapted policy of an online state as a policy directory");
  cmd->add_option("--state", a->state, "Online state directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--output", a->output, "Policy directory to write")->required();
  cmd->add_option("--policy", a->policy, "SFT policy the state was trained on (default: the one it records)")
      ->check(CLI::ExistingDirectory);
  cmd->add_flag("--unmerged", a->unmerged, "Write the SFT policy plus OUTPUT/adapters instead of merged weights");
  cmd->callback([a] {
    online::OnlineOptions o;
    o.policy_dir = a->policy.empty() ? online::state_policy_dir(a->state) : a->policy;
    o.state_dir = a->state;
    o.no_update = true;  // read the state, change nothing
    online::EmotionManager manager(o);
    for (const auto& n : manager.open_report().notes) std::cerr << "note: " << n << "\n";
    const auto fp = manager.export_policy(a->output, !a->unmerged);
    std::cout << "exported " << a->state << " (" << manager.stats().updates << " updates) to " << a->output
              << (a->unmerged ? " (SFT policy + adapters/)" : " (adapters merged)") << ", fingerprint " << fp << "\n";
  });
}

}  // namespace grpo::apps
