// grpo-robot: the paper's robot pipeline as an example app (docs/robot.md).
//
//   words (stdin, or Retico ASR over ZeroMQ) -> reply (toddler / command / ZeroMQ peer)
//     -> emotion (the online emotion manager, learning from the answers)
//     -> behaviour (synthesized from datasets/behaviors, or a GRED model's text through the strict parser)
//     -> robot (a dry-run timeline, or pycozmo commands over ZeroMQ)
//     -> one log record per turn; answers ("y", "that was right", a ZeroMQ feedback message) back to the manager.

#include "stages.hpp"
#include "zmq_links.hpp"
#include "../choice_option.hpp"
#include "../durability_option.hpp"
#include "../process_memory.hpp"
#include "../stop_signals.hpp"
#include "../tree_paths.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/online/emotion_manager.hpp>

#include <CLI/CLI.hpp>

#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace grpo::robot_app {
namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

struct Args {
  online::OnlineOptions online;
  std::string input = "stdin", retico_connect = "tcp://127.0.0.1:5555", asr_topic = "asr", feedback_topic = "feedback";
  int asr_silence_ms = 1500;  // an utterance without COMMITs ends after this long without a frame
  std::string responder = "toddler", reply_command, reply_connect;
  int reply_timeout_ms = 10000;
  std::string behaviors = apps::default_behaviors_file();
  std::string gred_command, gred_request_bind, gred_connect, gred_topic = "gred";
  int gred_timeout_ms = 2000;
  std::string executor = "dry-run", robot_bind = "tcp://*:5557", robot_topic = "cozmo", speech = "espeak", voice = "en-us";
  int robot_wait_ms = 1000;
  LinkSecurityOptions curve;
  double track_width_mm = 45;
  std::string log;
  std::uint64_t seed = 1;
  bool quiet = false;
};

std::vector<std::string> split_words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

// The dry run: the behaviour's timeline (printed with the turn).
class DryRun : public robot::Executor {
 public:
  std::vector<robot::TimedAction> execute(const robot::Behavior& b) override { return robot::timeline(b); }
};

// One block per turn, printed when the turn has been through every stage (so that the stages'
// threads never interleave their lines), and a line per answer.
std::string turn_block(const TurnEvent& ev) {
  std::ostringstream os;
  if (ev.kind == TurnEvent::Kind::kFeedback) {
    os << "[" << ev.id << "] answer: " << (ev.approved ? "yes" : "no") << " (" << ev.feedback_via << ")";
    if (ev.feedback && ev.feedback->update_started) os << ", learning from the last turns";
    return os.str();
  }
  os << "human: " << ev.utterance << "\n";
  if (!ev.reply.empty()) os << "robot says: " << ev.reply << "\n";
  if (!ev.decision) return os.str() + "no decision: " + ev.decision_error;
  const auto& d = *ev.decision;
  char buf[200];
  std::snprintf(buf, sizeof buf, "[%s] emotion: %s (p %.2f, policy step %lld, decided in %.1f ms)", d.id.c_str(), d.emotion.c_str(),
                d.probs[static_cast<std::size_t>(d.emotion_index)], static_cast<long long>(d.policy_step), d.latency_ms);
  os << buf << "\n[" << ev.id << "] behaviour (" << ev.behavior_source << "): " << robot::to_string(ev.behavior) << "\n";
  for (const auto& n : ev.behavior_notes) os << "  note: " << n << "\n";
  os << robot::format_timeline(ev.executed);
  std::snprintf(buf, sizeof buf, "[%s] did it fit? (y/n)  %.0f ms from the utterance to the robot", ev.id.c_str(), ev.total_ms);
  os << buf;
  return os.str();
}

// The per-turn log: a turn's record is written when its answer comes, when the next turn comes, or
// at the end; an answer for an older turn (a ZeroMQ message naming it) gets a record of its own.
class TurnLog {
 public:
  explicit TurnLog(const std::string& path) {
    if (path.empty()) return;
    if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path());
    out_.open(path, std::ios::app);
    if (!out_) throw std::runtime_error(path + ": cannot open the robot log for appending");
    path_ = path;
  }
  void write(const json& j) {
    if (!out_.is_open()) return;
    out_ << j.dump(-1, ' ', false, json::error_handler_t::replace) << "\n" << std::flush;
    if (!out_) throw std::runtime_error(path_ + ": cannot write the robot log");
  }
  void on_event(const TurnEvent& ev) {
    if (ev.kind == TurnEvent::Kind::kTurn) {
      flush_open();
      open_ = ev;
      return;
    }
    if (open_ && (ev.id == open_->id) && !open_answered_) {
      write(turn_record(*open_, &ev));
      open_answered_ = true;
      return;
    }
    json f = {{"type", "robot_feedback"}, {"id", ev.id}, {"approved", ev.approved}, {"via", ev.feedback_via}, {"text", ev.feedback_text}};
    if (ev.feedback) f["rewards"] = ev.feedback->rewards;
    if (!ev.feedback_error.empty()) f["error"] = ev.feedback_error;
    write(f);
  }
  void flush_open() {
    if (open_ && !open_answered_) write(turn_record(*open_, nullptr));
    open_.reset();
    open_answered_ = false;
  }

 private:
  std::ofstream out_;
  std::string path_;
  std::optional<TurnEvent> open_;
  bool open_answered_ = false;
};

// Typed lines: one unit per word, all committed at the end of the line (as ASR commits an utterance).
// poll() with a short timeout so that SIGINT / SIGTERM end the loop. Returns at end of input.
void read_stdin(robot::Source<std::string>& words) {
  std::string pending;
  bool eof = false;
  auto emit_line = [&](std::string line) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<robot::IncrementalUnit<std::string>> units;
    for (const auto& w : split_words(line)) units.push_back(words.add(w));
    for (const auto& u : units) words.emit(robot::UpdateType::kCommit, u);
  };
  while (!g_interrupted) {
    const auto nl = pending.find('\n');
    if (nl != std::string::npos) {
      emit_line(pending.substr(0, nl));
      pending.erase(0, nl + 1);
      continue;
    }
    if (eof) {
      if (!pending.empty()) emit_line(pending);
      return;
    }
    pollfd p{STDIN_FILENO, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char buf[4096];
    const auto n = ::read(STDIN_FILENO, buf, sizeof buf);
    if (n > 0) pending.append(buf, static_cast<std::size_t>(n));
    else if (n == 0 || errno != EINTR) eof = true;
  }
}

std::unique_ptr<robot::Responder> make_responder(const Args& a, zmq::context_t& ctx, LinkSecurity& security) {
  if (a.responder == "none") return nullptr;
  if (a.responder == "toddler") return std::make_unique<robot::ToddlerResponder>(a.seed);
  if (a.responder == "command") {
    if (a.reply_command.empty()) throw std::invalid_argument("--responder command needs --reply-command");
    return std::make_unique<robot::CommandResponder>(split_words(a.reply_command), a.reply_timeout_ms);
  }
  if (a.reply_connect.empty()) throw std::invalid_argument("--responder zmq needs --reply-connect");
  return std::make_unique<ZmqResponder>(ctx, a.reply_connect, a.reply_timeout_ms, security);
}

std::unique_ptr<BehaviorMaker> make_behaviors(const Args& a, zmq::context_t& ctx, LinkSecurity& security) {
  data::LabelSet labels = data::LabelSet::paper_default();
  const auto labels_path = fs::path(a.online.policy_dir) / "labels.json";
  if (fs::exists(labels_path)) labels = data::LabelSet::load(labels_path.string());
  auto synth = [&] {
    return std::make_unique<SynthesizedBehaviors>(robot::BehaviorLibrary::load(a.behaviors, labels),
                                                  robot::SynthesisOptions().seed(a.seed));
  };
  if (!a.gred_command.empty())
    return std::make_unique<GredCommandBehaviors>(split_words(a.gred_command), a.gred_timeout_ms, robot::CozmoLimits(), synth());
  if (!a.gred_connect.empty()) {
    if (a.gred_request_bind.empty()) throw std::invalid_argument("--gred-connect needs --gred-request-bind (where the emotions go)");
    return std::make_unique<GredTopicBehaviors>(ctx, a.gred_request_bind, a.gred_connect, a.gred_topic, a.gred_timeout_ms,
                                                robot::CozmoLimits(), synth(), security);
  }
  return synth();
}

int run(Args& a) {
  apps::on_stop_signals(on_interrupt);

  if (a.online.state_dir.empty() && !a.online.no_update) throw std::invalid_argument("--state is required (only --no-update runs without one)");
  if (a.log.empty() && !a.online.state_dir.empty()) a.log = (fs::path(a.online.state_dir) / "robot.jsonl").string();

  Console console(std::cout, a.quiet);
  zmq::context_t ctx;
  LinkSecurity security(ctx, a.curve, console);  // its ZAP handler before any link binds
  auto behaviors = make_behaviors(a, ctx, security);  // the library is checked before the model loads
  auto responder = make_responder(a, ctx, security);
  std::unique_ptr<robot::Executor> executor;
  if (a.executor == "zmq") {
    robot::PycozmoOptions po;
    po.track_width_mm = a.track_width_mm;
    executor = std::make_unique<ZmqExecutor>(ctx, a.robot_bind, a.robot_topic, po,
                                             a.speech == "espeak" ? robot::espeak_speech(a.voice) : robot::SpeechFunction(),
                                             a.robot_wait_ms, security);
  } else {
    executor = std::make_unique<DryRun>();
  }

  // Retico first: its words are queued by ZeroMQ from here on, while the model loads.
  robot::Source<std::string> words("stdin"), asr_words("retico");
  robot::Source<TurnEvent> feedback_source("zmq-feedback");
  ReplyStage reply(std::move(responder));
  std::unique_ptr<ReticoInput> retico;
  if (a.input == "retico") {
    // Feedback messages join the reply stage's queue, in order with the turns.
    retico = std::make_unique<ReticoInput>(
        ctx, a.retico_connect, a.asr_topic, a.feedback_topic, asr_words,
        [&](TurnEvent ev) { reply.receive({robot::UpdateType::kCommit, feedback_source.create(std::move(ev))}); }, console,
        a.asr_silence_ms, security);
    console.error("grpo-robot: subscribed to Retico words on " + a.retico_connect + " (topic " + a.asr_topic +
                  "); what is said from now on is kept while the model loads");
  }

  online::EmotionManager manager(a.online);
  for (const auto& n : manager.open_report().notes) console.error("note: " + n);
  manager.on_update([&console](const online::UpdateReport& r) {
    char buf[200];
    if (r.discarded)
      std::snprintf(buf, sizeof buf, "[update discarded: %s]", r.error.c_str());
    else
      std::snprintf(buf, sizeof buf, "[update %lld learned from %lld turns: KL %.3f, %.0f ms]", static_cast<long long>(r.step),
                    static_cast<long long>(r.batch), r.kl, r.ms);
    console.line(buf);
  });
  TurnLog log(a.log);
  log.write({{"type", "robot_session"}, {"session", manager.open_report().session}, {"policy", a.online.policy_dir},
             {"input", a.input}, {"responder", a.responder}, {"executor", a.executor},
             {"behaviors", a.gred_command.empty() && a.gred_connect.empty() ? "synthesized" : "gred"},
             {"no_update", a.online.no_update}});

  // The last stage's sink first, so that it outlives the stages that call it (also on an exception).
  std::mutex log_mutex;
  std::string log_error;
  robot::CallbackSink<TurnEvent> sink([&](const robot::Update<TurnEvent>& u) {
    if (u.type != robot::UpdateType::kCommit) return;
    std::lock_guard<std::mutex> lock(log_mutex);
    console.line(turn_block(u.unit.payload));
    try {
      log.on_event(u.unit.payload);
    } catch (const std::exception& e) {
      if (log_error.empty()) console.error(e.what());
      log_error = e.what();
    }
  });

  // Typed lines and recognised speech are separate utterances: a "y" typed while the person is
  // still talking is an answer, not a word of their utterance.
  UtteranceStage utterance("stdin", /*typed=*/true), spoken("retico", /*typed=*/false);
  EmotionStage emotion(manager, console);
  BehaviorStage behavior(std::move(behaviors));
  RobotStage robot_stage(*executor, console);
  words.subscribe(utterance);
  asr_words.subscribe(spoken);
  utterance.subscribe(reply);
  spoken.subscribe(reply);
  reply.subscribe(emotion);
  emotion.subscribe(behavior);
  behavior.subscribe(robot_stage);
  robot_stage.subscribe(sink);
  utterance.start();
  spoken.start();
  reply.start();
  emotion.start();
  behavior.start();
  robot_stage.start();

  // Retico's reader emits into the stages above: it stops before they go, also on an exception.
  struct StopReticoFirst {
    ReticoInput* input;
    ~StopReticoFirst() {
      if (input != nullptr) input->stop();
    }
  } stop_retico_first{retico.get()};
  if (retico) {
    retico->start();
    console.error("grpo-robot: listening for Retico words on " + a.retico_connect + " (topic " + a.asr_topic +
                  "); typed lines and y/n answers work too; Ctrl-C ends");
  } else {
    console.error("grpo-robot: type what the person says; answer y/n (or \"that was right\", \"wrong\"); Ctrl-D ends");
  }
  read_stdin(words);
  if (retico) {
    while (!g_interrupted) ::usleep(50 * 1000);  // stdin closed: Retico input goes on until a signal
    retico->stop();
  }
  utterance.drain();
  spoken.drain();
  reply.drain();
  emotion.drain();
  behavior.drain();
  robot_stage.drain();
  utterance.stop();
  spoken.stop();
  reply.stop();
  emotion.stop();
  behavior.stop();
  robot_stage.stop();

  const auto s = manager.finish();
  {
    std::lock_guard<std::mutex> lock(log_mutex);
    log.flush_open();
  }
  for (const auto& e : utterance.errors()) console.error(e);
  for (const auto& e : spoken.errors()) console.error(e);
  for (const auto& e : reply.errors()) console.error(e);
  for (const auto& e : emotion.errors()) console.error(e);
  for (const auto& e : behavior.errors()) console.error(e);
  for (const auto& e : robot_stage.errors()) console.error(e);
  char buf[240];
  std::snprintf(buf, sizeof buf, "grpo-robot: %lld turns, %lld answered, approval %.0f%%, %lld updates%s%s",
                static_cast<long long>(s.this_session.turns), static_cast<long long>(s.this_session.answered),
                100.0 * s.this_session.approval(), static_cast<long long>(s.updates), a.log.empty() ? "" : "; log ",
                a.log.c_str());
  console.error(buf);
  if (retico) console.error("grpo-robot: " + std::to_string(retico->frames()) + " Retico frame(s) received");
  if (!s.checkpoint_error.empty()) {
    console.error("the final checkpoint failed: " + s.checkpoint_error);
    return 1;
  }
  return log_error.empty() ? 0 : 1;
}

}  // namespace
}  // namespace grpo::robot_app

int main(int argc, char** argv) {
  grpo::apps::set_up_process_memory();
  using grpo::robot_app::Args;
  Args a;
  auto& o = a.online;
  CLI::App app{"grpo-robot: speech in, emotion out, a behaviour on a Cozmo, the person's answers back (docs/robot.md)"};
  app.add_option("--policy", o.policy_dir, "SFT policy directory")->required()->check(CLI::ExistingDirectory);
  app.add_option("--init-adapters", o.init_adapters, "Adapters to start from (e.g. models/default/grpo)")->check(CLI::ExistingDirectory);
  app.add_option("--state", o.state_dir, "State directory (checkpoints, log.jsonl, robot.jsonl)");
  app.add_flag("--no-update", o.no_update, "Decide only: never learn, never write the state");
  app.add_option("--batch", o.batch_turns, "Answered turns per update")->check(CLI::Range(1, 100000))->capture_default_str();
  app.add_flag("--sync-updates", o.sync_updates, "Run each update before the next turn (reproducible runs, tests)");
  grpo::add_answer_durability_option(&app, o);
  grpo::add_choice_option(&app, "--precision", o.precision, grpo::precision_names(), grpo::parse_precision,
                          grpo::precision_name, "float32 or bfloat16");
  app.add_option("--seed", a.seed, "Seed of the responder and the behaviour synthesis")->capture_default_str();
  app.add_option("--threads", o.num_threads, "libtorch threads (0 = one per core)")->check(CLI::NonNegativeNumber);
  app.add_option("--input", a.input, "stdin, or retico (Retico ASR words over ZeroMQ; stdin still takes answers)")
      ->check(CLI::IsMember({"stdin", "retico"}))->capture_default_str();
  app.add_option("--retico-connect", a.retico_connect, "Retico's PUB endpoint (its writer binds)")->capture_default_str();
  app.add_option("--curve-key", a.curve.key, "grpo-robot's CURVE secret certificate (grpo keygen): every ZeroMQ link encrypted")
      ->check(CLI::ExistingFile);
  app.add_option("--curve-server-key", a.curve.server_key, "The public certificate of the peers grpo-robot connects to")
      ->check(CLI::ExistingFile);
  app.add_option("--curve-clients", a.curve.clients, "NAME.key of each peer allowed on the links grpo-robot binds")
      ->check(CLI::ExistingDirectory);
  app.add_option("--asr-topic", a.asr_topic, "Topic of the ASR words")->capture_default_str();
  app.add_option("--feedback-topic", a.feedback_topic, "Topic of feedback messages on the same endpoint")->capture_default_str();
  app.add_option("--asr-silence-ms", a.asr_silence_ms,
                 "End an utterance whose words were never committed after this long without a word frame (0: never; "
                 "Retico's IncrementalizeASRModule sends no COMMIT)")
      ->check(CLI::Range(0, 600000))->capture_default_str();
  app.add_option("--responder", a.responder, "toddler, command, zmq or none")
      ->check(CLI::IsMember({"toddler", "command", "zmq", "none"}))->capture_default_str();
  app.add_option("--reply-command", a.reply_command, "Reply command (words split on spaces): utterance on stdin, reply as its first line");
  app.add_option("--reply-connect", a.reply_connect, "Reply peer's REP endpoint (utterance out, reply back)");
  app.add_option("--reply-timeout-ms", a.reply_timeout_ms, "Reply deadline")->check(CLI::Range(1, 600000))->capture_default_str();
  app.add_option("--behaviors", a.behaviors, "Behaviour library (JSONL)")->capture_default_str();
  app.add_option("--gred-command", a.gred_command, "GRED command: its prompt on stdin, a behaviour as its first line");
  app.add_option("--gred-request-bind", a.gred_request_bind, "PUB endpoint for `emotion` frames to a GRED peer (Retico format)");
  app.add_option("--gred-connect", a.gred_connect, "The GRED peer's PUB endpoint (`gred` frames)");
  app.add_option("--gred-topic", a.gred_topic, "Topic of the GRED peer's behaviours")->capture_default_str();
  app.add_option("--gred-timeout-ms", a.gred_timeout_ms, "GRED deadline (then a synthesized behaviour)")->check(CLI::Range(1, 600000))->capture_default_str();
  app.add_option("--executor", a.executor, "dry-run (print the timeline) or zmq (pycozmo commands to a bridge)")
      ->check(CLI::IsMember({"dry-run", "zmq"}))->capture_default_str();
  app.add_option("--robot-bind", a.robot_bind, "PUB endpoint the pycozmo bridge connects to")->capture_default_str();
  app.add_option("--robot-topic", a.robot_topic, "Topic of the commands")->capture_default_str();
  app.add_option("--robot-wait-ms", a.robot_wait_ms, "Wait after binding, for the bridge to subscribe")->check(CLI::Range(0, 60000))->capture_default_str();
  app.add_option("--speech", a.speech, "espeak (a WAV per utterance) or text (say_text commands)")
      ->check(CLI::IsMember({"espeak", "text"}))->capture_default_str();
  app.add_option("--voice", a.voice, "espeak-ng voice")->capture_default_str();
  app.add_option("--track-width", a.track_width_mm, "Distance between the wheels, mm (turns)")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--log", a.log, "Per-turn log (JSONL); default STATE/robot.jsonl");
  app.add_flag("--quiet", a.quiet, "Print only errors and the summary");
  CLI11_PARSE(app, argc, argv);
  try {
    return grpo::robot_app::run(a);
  } catch (const std::exception& e) {
    std::string what = e.what();
    std::cerr << "grpo-robot: error: " << what.substr(0, what.find('\n')) << "\n";
    return 1;
  }
}
