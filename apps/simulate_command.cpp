// grpo simulate: a simulated tutor (a JSON tutor model, datasets/tutors/) drives the online loop in
// process over N turns and S sessions, writing the same state directory and interaction log as
// `grpo online`; `grpo report` turns the log into the paper's Experiment 2 figures.

#include "commands.hpp"

#include <grpo/online/simulation.hpp>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>

namespace grpo::apps {
namespace {

struct SimulateArgs {
  online::SimulationOptions sim;
  bool fresh = false, async = false;
};

void run_simulate(SimulateArgs a) {
  auto& o = a.sim.online;
  if (o.no_update && o.log_path.empty())
    throw std::invalid_argument("--no-update writes no state: name the log with --log (the baseline's interactions)");
  if (a.fresh && !o.state_dir.empty() && std::filesystem::exists(o.state_dir)) {
    const std::filesystem::path st(o.state_dir);
    if (!std::filesystem::exists(st / "CURRENT") && !std::filesystem::exists(st / "log.jsonl"))
      throw std::runtime_error("--fresh: " + o.state_dir + " does not look like an online state; not removing it");
    std::filesystem::remove_all(st);
  }
  if (a.fresh && !o.log_path.empty()) std::filesystem::remove(o.log_path);
  o.sync_updates = !a.async;
  std::printf("simulate: tutor %s, %d session(s) of %d turns%s\n", a.sim.tutor_path.c_str(), a.sim.sessions,
              a.sim.turns, o.no_update ? ", no adaptation (baseline)" : "");
  const auto result = online::simulate(a.sim, [](const online::SimulatedSession& s) {
    std::printf("session %lld: %d turns, approval %.1f%% (%d/%d answered; %d silent, %d late, %d expired), "
                "true approval %.1f%%, %lld updates so far\n",
                static_cast<long long>(s.session), s.turns, 100 * s.approval(), s.approved, s.answered, s.silent,
                s.late, s.expired, 100 * s.true_approval(), static_cast<long long>(s.updates));
    std::fflush(stdout);
  });
  const auto n = result.outcomes.size();
  std::printf("approval: first 50 turns %.1f%%, last 50 turns %.1f%%, all %.1f%%\n", 100 * result.approval(0, 50),
              100 * result.approval(n > 50 ? n - 50 : 0, n), 100 * result.approval(0, n));
  if (!result.log_path.empty()) std::printf("log: %s (grpo report %s)\n", result.log_path.c_str(), result.log_path.c_str());
}

}  // namespace

void add_simulate_command(CLI::App& app) {
  auto a = std::make_shared<SimulateArgs>();
  auto& sim = a->sim;
  auto& o = sim.online;
  auto* cmd = app.add_subcommand("simulate", "A simulated tutor drives the online loop (sessions, noise, the same log)");
  cmd->add_option("--policy", o.policy_dir, "SFT policy directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--init-adapters", o.init_adapters, "Adapters to start from")->check(CLI::ExistingDirectory);
  cmd->add_option("--tutor", sim.tutor_path, "Tutor model JSON (datasets/tutors/)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--data", sim.data_path, "Dialogue records the tutor says (JSONL/CSV)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--state", o.state_dir, "State directory (required unless --no-update)");
  cmd->add_option("--log", o.log_path, "Interaction log; default STATE/log.jsonl");
  cmd->add_option("--turns", sim.turns, "Turns per session")->check(CLI::Range(1, 10000000))->capture_default_str();
  cmd->add_option("--sessions", sim.sessions, "Sessions (each reopens the state)")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--seed", sim.seed, "Order of the records and the tutor's noise")->check(non_negative_integer())->capture_default_str();
  cmd->add_flag("--no-update", o.no_update, "Baseline: the same classifier without online adaptation");
  cmd->add_flag("--fresh", a->fresh, "Start from a new state (removes STATE and the --log file first)");
  cmd->add_flag("--async", a->async, "Updates in the background (at script speed they fall behind the dialogue)");
  cmd->add_option("--pace", sim.turns_per_second, "Turns per second, a person's pace (e.g. 2 with --async); 0 = script speed")
      ->check(CLI::NonNegativeNumber)->capture_default_str();
  add_learner_options(cmd, o);
  cmd->add_option("--threads", o.num_threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer());
  cmd->callback([a] {
    if (a->sim.online.state_dir.empty() && !a->sim.online.no_update)
      throw std::invalid_argument("--state is required (only --no-update runs without one)");
    run_simulate(*a);
  });
}

}  // namespace grpo::apps
