// grpo sft: supervised fine-tuning of the emotion policy.

#include "commands.hpp"
#include "distributed_options.hpp"
#include "progress.hpp"
#include "switch_flags.hpp"

#include <grpo/runtime.hpp>
#include <grpo/train/presets.hpp>
#include <grpo/train/sft_run.hpp>

#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

namespace grpo::apps {
namespace {

struct SftArgs {
  train::SftRunOptions run;
  std::optional<double> lr;
  std::optional<int> epochs, batch_size;
  std::optional<double> weight_decay, warmup;
  std::optional<bool> average_weights;
  std::optional<std::uint64_t> seed;
  std::string train_splits;
  int threads = 0;
  DistributedArgs dist;
};

void run_sft_command(SftArgs& a) {
  set_num_threads(a.threads);
  auto sft = a.run.base_model.empty() ? train::preset(a.run.preset).sft : train::pretrained_sft_options();
  if (a.lr) sft.learning_rate = *a.lr;
  if (a.epochs) sft.epochs = *a.epochs;
  if (a.batch_size) sft.batch_size = *a.batch_size;
  if (a.weight_decay) sft.weight_decay = *a.weight_decay;
  if (a.warmup) sft.warmup_fraction = *a.warmup;
  if (a.average_weights) sft.average_weights = *a.average_weights;
  if (a.seed) {
    sft.seed = *a.seed;
    a.run.seed = *a.seed;
  }
  a.run.sft = sft;
  if (!a.train_splits.empty()) {
    std::stringstream ss(a.train_splits);
    for (std::string s; std::getline(ss, s, ',');) a.run.train_splits.push_back(s);
  }
  const auto group = join_process_group(a.dist);
  a.run.process_group = group.get();
  if (group != nullptr && !group->is_main()) {  // rank 0 speaks for the run
    const auto result = train::run_sft(a.run);
    say_ranks(*group, result.epochs.size(), "epochs", result.seconds, "policy");
    return;
  }
  SftProgressPrinter progress;
  const auto result = train::run_sft(a.run, std::ref(progress));
  for (const auto& e : result.epochs)
    std::cout << "epoch " << e.epoch << ": train loss " << e.train_loss << ", test accuracy "
              << (e.eval ? e.eval->accuracy : 0.0) << ", macro-F1 " << (e.eval ? e.eval->macro_f1 : 0.0) << " ("
              << e.seconds << " s)\n";
  std::cout << result.final_report.to_table() << "\n"
            << "trained on " << result.train_examples << " examples, tested on " << result.test_examples << " ("
            << result.parameters << " parameters, " << result.seconds << " s)\n"
            << "wrote " << result.policy_dir << " (fingerprint " << result.fingerprint << ")\n";
  if (group != nullptr) {
    std::cout.flush();
    say_ranks(*group, result.epochs.size(), "epochs", result.seconds, "policy");
  }
}

}  // namespace

void add_sft_command(CLI::App& app) {
  auto a = std::make_shared<SftArgs>();
  auto* cmd = app.add_subcommand("sft", "Supervised fine-tuning of the emotion policy on a data directory");
  cmd->add_option("--data", a->run.data_dir, "Data directory with sft.jsonl, grpo.jsonl, test.jsonl (grpo synth)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->run.out_dir, "Policy directory to write")->required();
  auto* model = cmd->add_option_group("model", "Where the encoder comes from");
  auto* preset = model->add_option("--preset", a->run.preset, "From-scratch encoder: tiny, small, base")
                     ->check(CLI::IsMember(train::preset_names()))
                     ->capture_default_str();
  model->add_option("--base-model", a->run.base_model, "Hugging Face DeBERTa-v3 snapshot (config.json, model.safetensors, spm.model)")
      ->check(CLI::ExistingDirectory)
      ->excludes(preset);
  auto* t = cmd->add_option_group("training", "Training options (defaults: the preset's, or the paper's with --base-model)");
  t->add_option("--lr", a->lr, "AdamW learning rate")->check(CLI::PositiveNumber);
  t->add_option("--epochs", a->epochs, "Epochs")->check(CLI::PositiveNumber);
  t->add_option("--batch-size", a->batch_size, "Batch size")->check(CLI::PositiveNumber);
  t->add_option("--weight-decay", a->weight_decay, "AdamW weight decay");
  t->add_option("--warmup", a->warmup, "Linear warm-up fraction of the steps, in [0, 1]")->check(CLI::Range(0.0, 1.0));
  add_switch_flags(t, "--average-weights", "--no-average-weights", a->average_weights,
                   "End on the average of the weights over the run (polynomial-decay averaging)",
                   "End on the last step's weights");
  t->add_option("--seed", a->seed, "Seed of the batch order, dropout and initialisation");
  t->add_option("--train-splits", a->train_splits, "Comma-separated splits to train on (sft, grpo)");
  t->add_option("--max-length", a->run.max_length, "Tokenizer truncation length");
  t->add_option("--head-dropout", a->run.head_dropout, "Dropout before the linear head")->capture_default_str();
  cmd->add_option("--labels", a->run.labels_path, "labels.json (default: DATA/labels.json or the paper's six)");
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  add_distributed_options(cmd, a->dist);
  cmd->callback([a] { run_sft_command(*a); });
}

}  // namespace grpo::apps
