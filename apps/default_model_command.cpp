// grpo default-model: build (or find) the built-in default model: synthetic data, SFT of the
// committed pretrained tiny encoder (or of one from scratch), offline GRPO.

#include "commands.hpp"
#include "progress.hpp"
#include "switch_flags.hpp"
#include "tree_paths.hpp"

#include <grpo/runtime.hpp>
#include <grpo/train/default_model.hpp>
#include <grpo/train/presets.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <stdexcept>

namespace grpo::apps {
namespace {

struct DefaultArgs {
  train::DefaultModelOptions options;
  std::optional<int> epochs;
  std::optional<bool> average_weights;
  bool from_scratch = false;
  int threads = 0;
};

void run_default(DefaultArgs& a, bool base_given) {
  set_num_threads(a.threads);
  // The committed encoder is of the tiny preset: another preset starts from scratch unless a base
  // model of its shape is given.
  if (a.from_scratch || (!base_given && a.options.preset != "tiny")) a.options.base_model.clear();
  if (!base_given && !a.options.base_model.empty() && !std::filesystem::is_directory(a.options.base_model))
    throw std::runtime_error("the committed pretrained encoder is not at " + a.options.base_model +
                             " (a grpo installed without its source tree?): pass --base-model DIR or --from-scratch");
  if (a.epochs || a.average_weights) {
    auto sft = train::default_model_sft_options(a.options);
    if (a.epochs) sft.epochs = *a.epochs;
    if (a.average_weights) sft.average_weights = *a.average_weights;
    a.options.sft = sft;
  }
  SftProgressPrinter progress;
  const auto m = train::build_default_model(a.options, std::ref(progress));
  std::cout << (m.cached ? "found" : "built") << " the default model in " << m.seconds << " s\n"
            << "  policy  " << m.policy_dir << "\n"
            << "  data    " << m.data_dir << "\n"
            << "  sft     test accuracy " << m.test_accuracy << ", macro-F1 " << m.test_macro_f1 << "\n"
            << (m.adapters_dir.empty() ? std::string()
                                       : "  grpo    " + m.adapters_dir + ": test accuracy " + std::to_string(m.grpo_accuracy) +
                                             ", macro-F1 " + std::to_string(m.grpo_macro_f1) + ", mean KL to SFT " +
                                             std::to_string(m.grpo_kl) + "\n")
            << "  naive Bayes on the same split: accuracy " << m.naive_bayes_accuracy << ", macro-F1 "
            << m.naive_bayes_macro_f1 << "\n";
}

}  // namespace

void add_default_model_command(CLI::App& app) {
  auto a = std::make_shared<DefaultArgs>();
  auto* cmd = app.add_subcommand("default-model", "Build the built-in default model (cached: a second run is instant)");
  cmd->add_option("--out", a->options.out_dir, "Output directory")->capture_default_str();
  cmd->add_option("--count", a->options.synth.count, "Synthetic interactions")->capture_default_str();
  cmd->add_option("--seed", a->options.synth.seed, "Synthetic data seed")->check(non_negative_integer())->capture_default_str();
  cmd->add_option("--label-noise", a->options.synth.label_noise, "Fraction of relabelled records")->capture_default_str();
  cmd->add_option("--situation-rate", a->options.synth.situation_rate,
                  "Share of synthetic interactions from the situation grammar (grpo synth --situation-rate)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--paraphrase-rate", a->options.synth.paraphrase_rate,
                  "Share of human utterances given surface paraphrases (grpo synth --paraphrase-rate)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--preset", a->options.preset, "Encoder preset")->capture_default_str();
  a->options.base_model = default_encoder_dir();
  auto* base = cmd->add_option("--base-model", a->options.base_model,
                               "Pretrained encoder to fine-tune (grpo pretrain's snapshot, or a Hugging Face DeBERTa-v3 one); the default is of the tiny preset, other presets start from scratch without this")
                   ->check(CLI::ExistingDirectory)
                   ->capture_default_str();
  cmd->add_flag("--from-scratch", a->from_scratch, "Train the preset's encoder from random weights instead")->excludes(base);
  cmd->add_option("--epochs", a->epochs, "SFT epochs (default: the preset's)");
  add_switch_flags(cmd, "--sft-average", "--no-sft-average", a->average_weights,
                   "SFT ends on the average of its weights (polynomial-decay averaging; the tiny preset's default)",
                   "SFT ends on its last step's weights");
  cmd->add_option("--grpo-steps", a->options.grpo_steps, "Offline GRPO updates after SFT (0 skips)")->capture_default_str();
  cmd->add_flag("--force", a->options.force, "Rebuild even if a matching build exists");
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  cmd->callback([a, base] { run_default(*a, base->count() > 0); });
}

}  // namespace grpo::apps
