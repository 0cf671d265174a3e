// grpo tutor: a scripted person for `grpo online`. It starts `grpo online --mode jsonl` as a child
// process, talks to it over a pipe exactly as a robot stack would (docs/protocol.md), says the
// dialogue turns of a data file, and answers yes when the shown emotion is the one it accepts: the
// record's label, or the label its --prefer rules put in its place. It prints the approval per
// block of turns, so a short run shows the policy adapting to a taste unlike the synthetic labels.

#include "commands.hpp"

#include <grpo/io/child_process.hpp>
#include <grpo/data/labels.hpp>
#include <grpo/online/protocol_child.hpp>

#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace grpo::apps {
namespace {

using nlohmann::json;

struct TutorArgs {
  std::string policy, init_adapters, state, data;
  std::vector<std::string> prefer = {"joy_hope=interest_desire", "anger_frustration=disgust_surprise_alarm_fear"};
  int turns = 160, block = 40;
  std::uint64_t seed = 1;
  std::vector<std::string> online_flags;  // passed through to grpo online
  bool async = false, fresh = false;
};

void run_tutor(const TutorArgs& a) {
  std::signal(SIGPIPE, SIG_IGN);  // a child that died is reported by the failed write, not by a signal
  const auto labels = data::LabelSet::load(a.policy + "/labels.json");
  std::map<int, int> prefer;
  for (const auto& rule : a.prefer) {
    const auto eq = rule.find('=');
    if (eq == std::string::npos) throw std::invalid_argument("--prefer wants FROM=TO, got '" + rule + "'");
    prefer[labels.index_of(rule.substr(0, eq))] = labels.index_of(rule.substr(eq + 1));
  }
  std::vector<json> records;
  {
    std::ifstream in(a.data);
    if (!in) throw std::runtime_error("cannot read " + a.data);
    std::size_t line_no = 0;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      auto j = json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("human") || !j.contains("emotion"))
        throw std::runtime_error(a.data + ":" + std::to_string(line_no) + ": not a dialogue record (human, robot, emotion)");
      records.push_back(std::move(j));
    }
  }
  if (records.empty()) throw std::runtime_error(a.data + ": no dialogue records");
  // A seeded shuffle (splitmix64), the same on every platform.
  std::uint64_t state = a.seed;
  auto next = [&] {
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  for (std::size_t i = records.size(); i > 1; --i) std::swap(records[i - 1], records[next() % i]);

  if (a.fresh && std::filesystem::exists(a.state)) {
    if (!std::filesystem::exists(std::filesystem::path(a.state) / "CURRENT") &&
        !std::filesystem::exists(std::filesystem::path(a.state) / "log.jsonl"))
      throw std::runtime_error("--fresh: " + a.state + " does not look like an online state; not removing it");
    std::filesystem::remove_all(a.state);
  }
  std::vector<std::string> argv = {io::current_executable_path(), "online", "--mode", "jsonl", "--policy", a.policy, "--state", a.state};
  if (!a.init_adapters.empty()) argv.insert(argv.end(), {"--init-adapters", a.init_adapters});
  // A script answers in microseconds; a person takes seconds, long enough for each update to finish
  // before the next turn. --sync-updates gives that timing, reproducibly.
  if (!a.async) argv.push_back("--sync-updates");
  argv.insert(argv.end(), a.online_flags.begin(), a.online_flags.end());
  online::ProtocolChild child(argv);
  int updates = 0;
  double kl = 0;
  auto reply = [&](const char* type) {
    for (;;) {
      auto j = child.receive();
      const auto t = j.value("type", "");
      if (t == "update") {
        if (!j.value("discarded", false)) ++updates;
        kl = j.value("kl", 0.0);
        continue;
      }
      if (t == "error") throw std::runtime_error("grpo online: " + j.value("message", ""));
      if (t == type) return j;
    }
  };
  const auto ready = reply("ready");
  std::printf("tutor: %d turns from %s; accepts the label, except", a.turns, a.data.c_str());
  for (const auto& [from, to] : prefer) std::printf(" %s -> %s;", labels.display(static_cast<std::size_t>(from)).c_str(),
                                                    labels.display(static_cast<std::size_t>(to)).c_str());
  std::printf(" session %d\n", ready.value("session", 0));
  int block_yes = 0, block_n = 0, total_yes = 0;
  for (int t = 0; t < a.turns; ++t) {
    const auto& r = records[static_cast<std::size_t>(t) % records.size()];
    json turn = {{"type", "turn"}, {"human", r.at("human")}};
    if (r.contains("robot")) turn["robot"] = r.at("robot");
    child.send(turn);
    const auto d = reply("decision");
    const int label = labels.index_of(r.at("emotion").get<std::string>());
    const auto it = prefer.find(label);
    const int accepted = it == prefer.end() ? label : it->second;
    const bool yes = labels.index_of(d.at("emotion").get<std::string>()) == accepted;
    child.send({{"type", "feedback"}, {"id", d.at("id")}, {"approved", yes}});
    reply("ack");
    block_yes += yes;
    total_yes += yes;
    ++block_n;
    if (block_n == a.block || t + 1 == a.turns) {
      std::printf("turns %4d-%-4d approval %3.0f%%  (updates so far %d, KL %.3f)\n", t + 2 - block_n, t + 1,
                  100.0 * block_yes / block_n, updates, kl);
      std::fflush(stdout);
      block_yes = block_n = 0;
    }
  }
  child.close_input();
  const auto summary = reply("summary");
  const int rc = child.wait();
  std::printf("tutor: approval %.0f%% over %d turns; %lld updates in all sessions; state in %s\n",
              100.0 * total_yes / a.turns, a.turns, static_cast<long long>(summary.value("updates", 0)), a.state.c_str());
  if (rc != 0) throw std::runtime_error("grpo online exited with status " + std::to_string(rc));
}

}  // namespace

void add_tutor_command(CLI::App& app) {
  auto a = std::make_shared<TutorArgs>();
  auto* cmd = app.add_subcommand("tutor", "A scripted person: drive grpo online over its JSONL protocol and report approval");
  cmd->add_option("--policy", a->policy, "SFT policy directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--init-adapters", a->init_adapters, "Adapters to start from")->check(CLI::ExistingDirectory);
  cmd->add_option("--state", a->state, "State directory of the online run")->required();
  cmd->add_option("--data", a->data, "Dialogue records (JSONL: human, robot, emotion)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--prefer", a->prefer, "FROM=TO: the tutor calls FROM-labelled turns TO (repeatable)")->capture_default_str();
  cmd->add_option("--turns", a->turns, "Turns to say")->check(CLI::Range(1, 10000000))->capture_default_str();
  cmd->add_option("--block", a->block, "Turns per approval line")->check(CLI::Range(1, 10000000))->capture_default_str();
  cmd->add_option("--seed", a->seed, "Order of the records")->check(non_negative_integer())->capture_default_str();
  cmd->add_flag("--fresh", a->fresh, "Start from a new state: remove STATE first (only if it is an online state)");
  cmd->add_flag("--async", a->async, "Leave updates in the background (at script speed they fall behind the dialogue)");
  cmd->add_option("--online-flag", a->online_flags, "Extra flag for grpo online (repeatable, e.g. --online-flag=--sync-updates)");
  cmd->callback([a] { run_tutor(*a); });
}

}  // namespace grpo::apps
