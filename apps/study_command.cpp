// grpo study: a blind, counterbalanced within-subjects evaluation of two or more emotion managers
// (the paper's Experiment 3). `grpo study init` writes the study directory (conditions,
// questionnaire, a Williams-design order per participant); `grpo study run` runs one participant's
// sessions one after the other, evaluation only (no update, no state written), each condition
// shown as "robot A", "robot B", ..., with the questionnaire after each session; `grpo report STUDY`
// gives the tables and paired tests. See docs/study.md.

#include "commands.hpp"
#include "questionnaire_prompt.hpp"

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/protocol.hpp>
#include <grpo/study/design.hpp>
#include <grpo/study/questionnaire.hpp>
#include <grpo/study/blind_session.hpp>

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace grpo::apps {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void write_json(const fs::path& p, const json& j) {
  const auto tmp = p.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot write " + tmp);
    out << j.dump(2) << "\n";
    if (!out) throw std::runtime_error("cannot write " + tmp);
  }
  fs::rename(tmp, p);
}

std::string now_iso() {
  const auto t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

// Lines from stdin; false at end of input.
bool next_line(std::string& line) {
  if (!std::getline(std::cin, line)) return false;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return true;
}

// ------------------------------------------------------------------------------------------------
// init

struct InitArgs {
  std::string dir, name = "study", questionnaire;
  std::vector<std::string> conditions, participants;
  bool force = false;
};

// NAME=POLICY_DIR[,adapters=DIR][,state=DIR]
json parse_condition(const std::string& spec) {
  const auto eq = spec.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::invalid_argument("--condition wants NAME=POLICY_DIR[,adapters=DIR][,state=DIR], got '" + spec + "'");
  json c = {{"name", spec.substr(0, eq)}};
  std::stringstream rest(spec.substr(eq + 1));
  std::string part;
  bool first = true;
  while (std::getline(rest, part, ',')) {
    if (first) {
      c["policy"] = fs::absolute(part).lexically_normal().string();
      first = false;
      continue;
    }
    const auto e = part.find('=');
    const auto key = part.substr(0, e);
    if (e == std::string::npos || (key != "adapters" && key != "state"))
      throw std::invalid_argument("--condition " + spec + ": '" + part + "' is not adapters=DIR or state=DIR");
    c[key] = fs::absolute(part.substr(e + 1)).lexically_normal().string();
  }
  for (const char* key : {"policy", "adapters", "state"})
    if (c.contains(key) && !fs::is_directory(c.at(key).get<std::string>()))
      throw std::invalid_argument("--condition " + spec + ": " + c.at(key).get<std::string>() + " is not a directory");
  return c;
}

void run_init(const InitArgs& a) {
  const fs::path dir(a.dir);
  if (fs::exists(dir / "study.json") && !a.force)
    throw std::runtime_error(a.dir + " already holds a study (study.json); use --force to start it over");
  if (a.conditions.size() < 2) throw std::invalid_argument("a study compares at least two --condition");
  json conditions = json::array();
  for (const auto& c : a.conditions) conditions.push_back(parse_condition(c));
  for (std::size_t i = 0; i < conditions.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (conditions[i].at("name") == conditions[j].at("name"))
        throw std::invalid_argument("two conditions are named '" + conditions[i].at("name").get<std::string>() + "'");
  const auto questionnaire = a.questionnaire.empty() ? study::Questionnaire::paper_default()
                                                     : study::Questionnaire::load(a.questionnaire);
  const auto plan = study::assign_orders(a.participants, static_cast<int>(conditions.size()));
  json participants = json::array();
  for (const auto& as : plan.assignments)
    participants.push_back({{"id", as.participant}, {"order", as.order}, {"sequence", as.sequence}});
  fs::create_directories(dir);
  write_json(dir / "study.json", {{"version", 1},
                                  {"name", a.name},
                                  {"created", now_iso()},
                                  {"conditions", conditions},
                                  {"questionnaire", json::parse(questionnaire.to_json())},
                                  {"participants", participants},
                                  {"imbalance", plan.imbalance}});
  std::printf("study %s: %zu conditions, %zu participants, %zu sequences%s\n", a.dir.c_str(), conditions.size(),
              participants.size(), plan.sequences, plan.balanced ? " (balanced)" : "");
  if (!plan.balanced) std::printf("note: %s\n", plan.imbalance.c_str());
  for (const auto& p : participants) {
    std::printf("  %s:", p.at("id").get<std::string>().c_str());
    for (const auto& c : p.at("order")) std::printf(" %s", conditions[c.get<std::size_t>()].at("name").get<std::string>().c_str());
    std::printf("\n");
  }
}

// ------------------------------------------------------------------------------------------------
// run

struct RunArgs {
  std::string dir, participant;
  int turns = 0;          // 0: no limit
  double minutes = 0;     // 0: no limit
  int threads = 0;
  bool restart = false;
  std::string mode = "interactive";
};

void write_line(const json& j) {
  const auto line = j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
  std::fwrite(line.data(), 1, line.size(), stdout);
  std::fflush(stdout);
}

// One session over the JSON-lines protocol (grpo/study/blind_session.hpp): lines from stdin, replies
// to stdout. False when the input ended first (the tally holds what came before, no answers).
bool jsonl_session(study::BlindSession& session, std::int64_t& line_no) {
  write_line(session.opening());
  std::string line;
  while (!session.done() && next_line(line))
    for (const auto& reply : session.serve_line(line, ++line_no)) write_line(reply);
  return session.done();
}

// One session with a person at the terminal, up to its questionnaire: what they say and their
// y/n through the session's turn() and answer() (its limits, its counts). False when the input
// ended first.
bool prompt_session(study::BlindSession& session, const study::BlindSessionOptions& o) {
  std::fprintf(stderr, "\n=== Session %d of %zu: you are talking to %s ===\n", o.session, o.sessions, o.label.c_str());
  if (!o.first_utterances.empty()) {
    std::fprintf(stderr, "In your first session you said (you may say the same things again):\n");
    for (const auto& u : o.first_utterances) std::fprintf(stderr, "  - %s\n", u.c_str());
  }
  std::fprintf(stderr, "Type what you say; after each reply say whether the robot's emotion fit (y/n). "
                       "Type /end to finish this session.\n");
  const auto prompt = [](const char* text, std::string& line) {
    std::fprintf(stderr, "%s", text);
    std::fflush(stderr);
    return next_line(line);
  };
  for (;;) {
    if (const auto limit = session.limit_reached()) {
      if (limit->code() == "time_up") std::fprintf(stderr, "(time is up for this session)\n");
      return true;
    }
    std::string human, robot;
    if (!prompt("you> ", human)) return false;
    human = online::trim_text(human);
    if (human == "/end") return true;
    if (human.empty()) continue;
    if (!prompt("robot's reply (Enter: none)> ", robot)) return false;
    online::Decision d;
    try {
      d = session.turn(human, robot);  // a blank reply is none
    } catch (const std::exception& e) {
      if (!session.limit_reached()) std::fprintf(stderr, "error: %s\n", e.what());  // a limit: said at the loop's top
      continue;
    }
    std::printf("%s shows: %s\n", o.label.c_str(), d.emotion.c_str());
    std::fflush(stdout);
    for (;;) {
      std::string answer;
      if (!prompt("did it fit? [y/n, Enter skips] ", answer)) return false;
      try {
        if (const auto yes = online::parse_answer(answer)) session.answer(d.id, *yes);
        break;
      } catch (const std::invalid_argument&) {
        std::fprintf(stderr, "please answer y or n (or press Enter to skip)\n");
      }
    }
  }
}

void run_participant(const RunArgs& a) {
  const fs::path dir(a.dir);
  const auto study_json = json::parse(read_all(dir / "study.json"), nullptr, false);
  if (study_json.is_discarded() || !study_json.is_object())
    throw std::runtime_error((dir / "study.json").string() + ": not a valid JSON object");
  const auto questionnaire = study::Questionnaire::parse(study_json.at("questionnaire").dump(), (dir / "study.json").string());
  const auto& conditions = study_json.at("conditions");
  json me;
  for (const auto& p : study_json.at("participants"))
    if (p.at("id") == a.participant) me = p;
  if (me.is_null()) throw std::invalid_argument("participant '" + a.participant + "' is not in " + (dir / "study.json").string());
  const fs::path pdir = dir / a.participant;
  fs::create_directories(pdir);

  std::vector<std::string> first_utterances;
  std::int64_t jsonl_line = 0;  // input line numbers run on across sessions
  const auto order = me.at("order").get<std::vector<int>>();
  for (std::size_t k = 0; k < order.size(); ++k) {
    const int session = static_cast<int>(k) + 1;
    const auto session_file = pdir / ("session-" + std::to_string(session) + ".json");
    const auto log_file = pdir / ("session-" + std::to_string(session) + ".log.jsonl");
    const auto label = study::blind_label(static_cast<int>(k));
    const bool done = fs::exists(session_file) && json::parse(read_all(session_file), nullptr, false).value("complete", true);
    if (fs::exists(session_file) && !done && !a.restart) {
      std::fprintf(stderr, "session %d (%s) was interrupted; running it again\n", session, label.c_str());
      fs::remove(log_file);
    }
    if (done && !a.restart) {
      std::fprintf(stderr, "session %d (%s) is done already; skipping it (--restart runs it again)\n", session, label.c_str());
      if (k == 0) {
        for (const auto& u : json::parse(read_all(session_file)).value("utterances", std::vector<std::string>{}))
          first_utterances.push_back(u);
      }
      continue;
    }
    if (a.restart) fs::remove(log_file);
    const auto& c = conditions.at(static_cast<std::size_t>(order[k]));
    online::OnlineOptions o;
    o.policy_dir = c.at("policy").get<std::string>();
    o.init_adapters = c.value("adapters", "");
    o.state_dir = c.value("state", "");
    o.no_update = true;  // evaluation only: nothing in a condition's directories changes
    o.log_path = log_file.string();
    o.num_threads = a.threads;
    online::EmotionManager manager(o);

    const auto started = now_iso();
    study::BlindSessionOptions so;
    so.session = session;
    so.sessions = order.size();
    so.label = label;
    so.first_utterances = first_utterances;
    so.max_turns = a.turns;
    so.max_minutes = a.minutes;
    study::BlindSession blind(manager, questionnaire, so);  // both modes: its limits, its counts
    bool input_ended = false;
    if (a.mode == "jsonl") {
      input_ended = !jsonl_session(blind, jsonl_line);
      manager.finish();
    } else {
      input_ended = !prompt_session(blind, so);
      manager.finish();
      if (!input_ended) blind.finish_with(ask_questionnaire(questionnaire, next_line));
    }
    const auto& tally = blind.tally();
    write_json(session_file, {{"participant", a.participant},
                              {"session", session},
                              {"condition", order[k]},
                              {"label", label},
                              {"started", started},
                              {"finished", now_iso()},
                              {"turns", tally.turns},
                              {"answered", tally.answered},
                              {"approved", tally.approved},
                              {"answers", tally.answers},
                              {"utterances", tally.utterances},
                              {"complete", !input_ended}});
    std::fprintf(stderr, "session %d saved (%d turns).\n", session, tally.turns);
    if (k == 0) first_utterances = tally.utterances;
    if (input_ended) {
      std::fprintf(stderr, "input ended: the remaining sessions of %s can be run later with the same command\n",
                   a.participant.c_str());
      return;
    }
  }
  std::fprintf(stderr, "\nThank you! All sessions of %s are done.\n", a.participant.c_str());
  if (a.mode == "jsonl") write_line({{"type", "done"}, {"participant", a.participant}});
}

}  // namespace

void add_study_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("study", "Blind, counterbalanced evaluation of emotion managers with questionnaires");
  cmd->require_subcommand(1);

  auto init = std::make_shared<InitArgs>();
  auto* ic = cmd->add_subcommand("init", "Create a study: conditions, questionnaire, an order per participant");
  ic->add_option("--dir", init->dir, "Study directory")->required();
  ic->add_option("--name", init->name, "Study name")->capture_default_str();
  ic->add_option("--condition", init->conditions, "NAME=POLICY_DIR[,adapters=DIR][,state=DIR] (two or more)")->required();
  ic->add_option("--participants", init->participants, "Participant ids (comma-separated or repeated)")
      ->required()->delimiter(',');
  ic->add_option("--questionnaire", init->questionnaire, "Questionnaire JSON (default: the paper's items)")
      ->check(CLI::ExistingFile);
  ic->add_flag("--force", init->force, "Overwrite an existing study.json (session files are kept)");
  ic->callback([init] { run_init(*init); });

  auto run = std::make_shared<RunArgs>();
  auto* rc = cmd->add_subcommand("run", "Run one participant's sessions, then the questionnaire after each");
  rc->add_option("--dir", run->dir, "Study directory")->required()->check(CLI::ExistingDirectory);
  rc->add_option("--participant", run->participant, "Participant id")->required();
  rc->add_option("--turns", run->turns, "Turns per session (0: until /end)")->check(CLI::NonNegativeNumber);
  rc->add_option("--minutes", run->minutes, "Minutes per session (0: until /end; the paper: 20)")->check(CLI::NonNegativeNumber);
  rc->add_option("--threads", run->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer());
  rc->add_flag("--restart", run->restart, "Run sessions again that are already done");
  rc->add_option("--mode", run->mode, "interactive (a person at the terminal) or jsonl (a robot stack, docs/study.md)")
      ->check(CLI::IsMember({"interactive", "jsonl"}))->capture_default_str();
  rc->callback([run] { run_participant(*run); });
}

}  // namespace grpo::apps
