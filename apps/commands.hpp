#pragma once
// Each subcommand registers itself on the top-level app; its callback does the work.

#include <CLI/CLI.hpp>

namespace grpo::online {
struct OnlineOptions;
}

namespace grpo::apps {

/// Accepts 0, 1, 2, ... (seeds, thread counts); a clear message otherwise.
inline CLI::Validator non_negative_integer() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        if (value.empty() || value.find_first_not_of("0123456789") != std::string::npos)
          return "must be a non-negative integer, got '" + value + "'";
        return {};
      },
      "UINT");
}

void add_encode_command(CLI::App& app);
void add_info_command(CLI::App& app);
void add_synth_command(CLI::App& app);
void add_pretrain_command(CLI::App& app);
void add_sft_command(CLI::App& app);
void add_eval_command(CLI::App& app);
void add_train_command(CLI::App& app);
void add_default_model_command(CLI::App& app);
void add_online_command(CLI::App& app);
void add_export_command(CLI::App& app);
void add_tutor_command(CLI::App& app);
void add_simulate_command(CLI::App& app);
void add_report_command(CLI::App& app);
void add_study_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_serve_command(CLI::App& app);
void add_route_command(CLI::App& app);
void add_load_command(CLI::App& app);
void add_keygen_command(CLI::App& app);
void add_launch_command(CLI::App& app);

/// How the online loop learns (group, candidates, objective, replay, batch, learning rate, KL,
/// fresh adapters): shared by grpo online, grpo serve and grpo simulate.
void add_learner_options(CLI::App* cmd, online::OnlineOptions& o);

/// The options of the online loop shared by grpo online and grpo serve: the learner's, and sync
/// updates, no-update, answer durability, seed, threads, kernels, embeddings, precision.
void add_learning_options(CLI::App* cmd, online::OnlineOptions& o);

}  // namespace grpo::apps
