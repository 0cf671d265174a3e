// grpo pretrain: DeBERTa-v3 pretraining (replaced-token detection, or masked LM) on plain text.

#include "commands.hpp"

#include <grpo/runtime.hpp>
#include <grpo/train/presets.hpp>
#include <grpo/train/pretrain.hpp>

#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

namespace grpo::apps {
namespace {

struct PretrainArgs {
  train::PretrainOptions options;
  std::optional<double> max_minutes;
  int threads = 0;
};

void print_point(const train::PretrainPoint& p) {
  std::printf("step %6lld  %7.1f s  train mlm %.4f", static_cast<long long>(p.step), p.seconds, p.train_mlm_loss);
  if (p.train_rtd_loss > 0) std::printf("  rtd %.4f", p.train_rtd_loss);
  if (p.held_out_mlm_loss)
    std::printf("  | held-out mlm %.4f (accuracy %.3f)", *p.held_out_mlm_loss, p.held_out_mlm_accuracy.value_or(0));
  if (p.held_out_rtd_loss)
    std::printf("  rtd %.4f (accuracy %.3f, replaced %.3f)", *p.held_out_rtd_loss, p.held_out_rtd_accuracy.value_or(0),
                p.held_out_replaced.value_or(0));
  std::printf("\n");
}

void run_pretrain_command(PretrainArgs& a) {
  set_num_threads(a.threads);
  if (a.max_minutes) a.options.max_seconds = *a.max_minutes * 60.0;
  const auto result = train::run_pretrain(a.options, [&](const train::PretrainProgress& p) {
    std::fprintf(stderr, "step %lld/%lld  mlm %.4f  rtd %.4f  ETA %.0f s\n", static_cast<long long>(p.step),
                 static_cast<long long>(p.steps), p.mlm_loss, p.rtd_loss, p.eta_seconds);
  });
  for (const auto& point : result.curve)
    if (point.held_out_mlm_loss) print_point(point);
  std::cout << a.options.objective << " pretraining: " << result.steps_done << " steps on " << result.train_texts
            << " texts (" << result.synthetic_texts << " synthetic turns), " << result.held_out_texts
            << " held out; vocabulary " << result.vocab_size << ", " << result.parameters << " encoder parameters, "
            << result.seconds << " s\nwrote " << result.out_dir << " (use it as grpo sft --base-model "
            << result.out_dir << ")\n";
}

}  // namespace

void add_pretrain_command(CLI::App& app) {
  auto a = std::make_shared<PretrainArgs>();
  auto& o = a->options;
  auto* cmd = app.add_subcommand("pretrain", "Pretrain the encoder on plain text (DeBERTa-v3 replaced-token detection)");
  cmd->add_option("--corpus", o.corpus, "Text files, one text per line (scripts/pretrain-corpus writes WordNet's)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--synthetic", o.synthetic_dir, "Data directory whose sft and grpo turns join the corpus")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", o.out_dir, "Snapshot directory to write (config.json, model.safetensors, spm.model)")->required();
  cmd->add_option("--preset", o.preset, "Encoder shape")->check(CLI::IsMember(train::preset_names()))->capture_default_str();
  cmd->add_option("--objective", o.objective, "rtd (replaced-token detection with shared embeddings) or mlm")
      ->check(CLI::IsMember({"rtd", "mlm"}))
      ->capture_default_str();
  cmd->add_option("--vocab", o.tokenizer_vocab, "SentencePiece vocabulary (soft target)")->check(CLI::Range(16, 1000000))->capture_default_str();
  cmd->add_option("--tokenizer", o.tokenizer, "Use this spm.model instead of training a tokenizer")->check(CLI::ExistingFile);
  cmd->add_option("--steps", o.steps, "Optimizer steps")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--max-minutes", a->max_minutes, "Stop after this many minutes (the steps done are recorded)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--stop-after", o.stop_after, "Stop after this many steps of the --steps schedule (a prefix of the run)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--float16", o.float16, "Save the encoder in float16 (half the file)");
  cmd->add_option("--batch-size", o.batch_size, "Texts per step")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--max-length", o.max_length, "Tokens per text")->check(CLI::Range(3, 512))->capture_default_str();
  cmd->add_option("--lr", o.learning_rate, "AdamW peak learning rate")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--warmup", o.warmup_fraction, "Linear warm-up fraction")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  cmd->add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--max-grad-norm", o.max_grad_norm, "Gradient clipping norm (0: none)")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--held-out-every", o.held_out_every, "Every N-th corpus line is held out")->check(CLI::Range(2, 1000000))->capture_default_str();
  cmd->add_option("--mask-probability", o.mask_probability, "Share of tokens masked")->check(CLI::Range(0.01, 0.9))->capture_default_str();
  cmd->add_option("--generator-layers", o.generator_layers, "Generator depth (0: half the encoder's)")
      ->check(non_negative_integer())->capture_default_str();
  cmd->add_option("--rtd-weight", o.rtd_weight, "Weight of the replaced-token loss")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--eval-every", o.eval_every, "Held-out evaluation every N steps (0: at the end)")
      ->check(non_negative_integer())->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed of everything random")->check(non_negative_integer())->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")
      ->check(non_negative_integer())->capture_default_str();
  cmd->callback([a] { run_pretrain_command(*a); });
}

}  // namespace grpo::apps
