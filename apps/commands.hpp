#pragma once
// Each subcommand registers itself on the top-level app; its callback does the work.

#include <CLI/CLI.hpp>

namespace grpo::apps {

void add_encode_command(CLI::App& app);
void add_info_command(CLI::App& app);
void add_synth_command(CLI::App& app);
void add_sft_command(CLI::App& app);
void add_eval_command(CLI::App& app);
void add_train_command(CLI::App& app);
void add_default_model_command(CLI::App& app);

}  // namespace grpo::apps
