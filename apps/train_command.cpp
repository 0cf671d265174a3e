// grpo train: offline GRPO on the synthetic data set with the proxy reward.

#include "commands.hpp"
#include "choice_option.hpp"
#include "distributed_options.hpp"

#include <grpo/runtime.hpp>
#include <grpo/train/grpo_run.hpp>

#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <unistd.h>

namespace grpo::apps {
namespace {

struct TrainArgs {
  train::GrpoRunOptions run;
  std::string kl = "exact", head = "copy", targets;
  double lora_alpha = 8, lora_dropout = 0;
  bool rslora = false;
  int threads = 0;
  bool no_cache = false;
  DistributedArgs dist;
};

void run_train(TrainArgs& a) {
  set_num_threads(a.threads);
  auto& o = a.run.options;
  o.loss.kl = a.kl == "k3" ? rl::KlMode::kK3 : rl::KlMode::kExact;
  o.adapters.head = a.head == "lora" ? policy::HeadMode::kLora
                    : a.head == "frozen" ? policy::HeadMode::kFrozen
                                         : policy::HeadMode::kFullCopy;
  o.adapters.lora.alpha(a.lora_alpha).dropout(a.lora_dropout).use_rslora(a.rslora);
  if (a.rslora)
    std::cerr << "warning: rsLoRA adapters (scaling alpha / sqrt(r)) are applied correctly by PEFT 0.8 and later only: "
                 "older PEFT ignores use_rslora and scales by alpha / r (docs/python.md)\n";
  o.cache_frozen = !a.no_cache;
  if (!a.targets.empty()) {
    o.adapters.targets.clear();
    std::stringstream ss(a.targets);
    for (std::string t; std::getline(ss, t, ',');) o.adapters.targets.push_back(t);
  }
  const auto group = join_process_group(a.dist);
  o.process_group = group.get();
  const bool main_rank = group == nullptr || group->is_main();
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  std::int64_t last_printed = 0;
  auto progress = [&](const train::GrpoProgress& p) {
    if (!main_rank) return;  // rank 0 speaks for the run
    const bool report = tty || p.step == p.steps || p.step - last_printed >= std::max<std::int64_t>(1, p.steps / 10);
    if (!report) return;
    last_printed = p.step;
    const int eta = static_cast<int>(p.eta_seconds + 0.5);
    std::fprintf(stderr, "%sstep %lld/%lld loss %.4f kl %.4f reward %.3f clip %.2f | test acc %.3f kl %.4f | ETA %d:%02d%s",
                 tty ? "\r" : "", static_cast<long long>(p.step), static_cast<long long>(p.steps), p.last.loss,
                 p.last.kl_mean, p.last.reward_mean, p.last.clip_fraction, p.eval ? p.eval->accuracy : 0.0,
                 p.eval ? p.eval->kl_mean : 0.0, eta / 60, eta % 60, tty && p.step != p.steps ? "   " : "\n");
    std::fflush(stderr);
  };
  const auto r = train::run_grpo_offline(a.run, progress);
  if (!main_rank) {
    say_ranks(*group, r.training.history.size(), "steps", r.training.seconds, "adapters");
    return;
  }
  const auto& first = r.training.evals.front();
  const auto& last = r.training.evals.back();
  std::cout << r.training.final_report.to_table() << "\n"
            << "test accuracy " << first.accuracy << " -> " << last.accuracy << ", macro-F1 " << first.macro_f1
            << " -> " << last.macro_f1 << ", mean KL to the reference " << last.kl_mean << " ("
            << r.training.history.size() << " steps, " << r.training.seconds << " s)\n"
            << "wrote " << r.adapters_dir << "\n";
  if (group != nullptr) {
    std::cout.flush();
    say_ranks(*group, r.training.history.size(), "steps", r.training.seconds, "adapters");
  }
}

}  // namespace

void add_train_command(CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  auto& o = a->run.options;
  auto* cmd = app.add_subcommand("train", "Offline GRPO with the proxy reward (LoRA on the top layers, head copy)");
  cmd->add_option("--policy", a->run.policy_dir, "SFT policy directory (trainable policy and frozen reference)")
      ->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--data", a->run.data_dir, "Data directory (grpo.jsonl, test.jsonl)")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->run.out_dir, "Adapter directory to write (PEFT layout) with metrics.json")->required();
  auto* g = cmd->add_option_group("grpo", "GRPO");
  g->add_option("--steps", o.steps, "Updates")->check(CLI::PositiveNumber)->capture_default_str();
  g->add_option("--batch-size", o.batch_size, "Inputs per update")->check(CLI::PositiveNumber)->capture_default_str();
  g->add_option("--group-size", o.sampler.group_size, "Candidates per input (G >= 2: a group of one has no advantage)")
      ->check(CLI::Range(std::int64_t{2}, std::int64_t{4096}))
      ->capture_default_str();
  g->add_option("--lr", o.learning_rate, "AdamW learning rate")->check(CLI::PositiveNumber)->capture_default_str();
  g->add_option("--kl-coef", o.loss.kl_coef, "KL coefficient (beta)")->check(CLI::NonNegativeNumber)->capture_default_str();
  g->add_option("--clip-eps", o.loss.clip_epsilon, "Clipping range epsilon (0, 1)")
      ->check(CLI::Range(1e-6, 0.999999))
      ->capture_default_str();
  g->add_option("--kl", a->kl, "KL: exact or k3")->check(CLI::IsMember({"exact", "k3"}))->capture_default_str();
  add_choice_option(g, "--scale-rewards", o.scaling, rl::advantage_scaling_names(), rl::parse_advantage_scaling,
                    rl::advantage_scaling_name, "group, batch or none");
  add_choice_option(g, "--objective", o.objective, rl::objective_names(), rl::parse_objective, rl::objective_name,
                    "sampled or all-classes");
  g->add_option("--update-epochs", o.update_epochs, "Optimizer passes over each batch")->check(CLI::PositiveNumber)->capture_default_str();
  g->add_option("--temperature", o.sampler.temperature, "Sampling temperature")->check(CLI::PositiveNumber)->capture_default_str();
  g->add_flag("--with-replacement,!--without-replacement", o.sampler.with_replacement,
              "Sample candidates with replacement (the default) or without");
  g->add_option("--max-grad-norm", o.max_grad_norm, "Gradient clipping (<= 0: none)")->capture_default_str();
  g->add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->capture_default_str();
  auto* rw = cmd->add_option_group("reward", "Proxy reward weights");
  rw->add_option("--agreement-weight", o.reward.agreement_weight, "Label agreement (alpha)")->capture_default_str();
  rw->add_option("--margin-weight", o.reward.margin_weight, "Confidence margin (beta of the reward)")->capture_default_str();
  rw->add_option("--consistency-weight", o.reward.consistency_weight, "Dialogue consistency (gamma)")->capture_default_str();
  rw->add_option("--entropy-weight", o.reward.entropy_weight, "Entropy regularisation (delta)")->capture_default_str();
  rw->add_option("--reward-config", a->run.reward_config, "Similarity relation JSON (see docs/grpo.md)")->check(CLI::ExistingFile);
  auto* ad = cmd->add_option_group("adapters", "LoRA");
  ad->add_option("--lora-r", o.adapters.lora.r(), "Rank")->capture_default_str();
  ad->add_option("--lora-alpha", a->lora_alpha, "Alpha")->capture_default_str();
  ad->add_option("--lora-dropout", a->lora_dropout, "Dropout on the LoRA branch (off during updates)")->capture_default_str();
  ad->add_flag("--rslora", a->rslora, "rsLoRA scaling alpha / sqrt(r)");
  ad->add_option("--top-layers", o.adapters.top_layers, "Adapt the top N encoder layers")->capture_default_str();
  ad->add_option("--targets", a->targets, "Comma-separated projections (default query_proj,key_proj,value_proj,attention.output.dense)");
  ad->add_option("--head", a->head, "copy, lora or frozen")->check(CLI::IsMember({"copy", "lora", "frozen"}))->capture_default_str();
  cmd->add_option("--eval-every", o.eval_every, "Steps between test evaluations")->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed of sampling and batch order")->capture_default_str();
  cmd->add_flag("--no-cache", a->no_cache, "Recompute the frozen layers every step instead of caching them");
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  add_distributed_options(cmd, a->dist);
  cmd->callback([a] { run_train(*a); });
}

}  // namespace grpo::apps
