#include "grpo/train/grpo_run.hpp"

#include "grpo/policy/policy_io.hpp"
#include "grpo/train/sft_run.hpp"
#include "io/file_util.hpp"
#include "train/run_metrics.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>

namespace grpo::train {
namespace {

using nlohmann::json;

}  // namespace

GrpoRunResult run_grpo_offline(const GrpoRunOptions& run, const std::function<void(const GrpoProgress&)>& on_progress) {
  auto loaded = policy::load_policy(run.policy_dir);
  const auto train = read_splits(run.data_dir, run.train_splits, loaded.labels);
  const auto test = read_splits(run.data_dir, {"test"}, loaded.labels);
  const auto similar = run.reward_config.empty() ? rl::SimilarityRewardConfig::paper_default(loaded.labels)
                                                : rl::SimilarityRewardConfig::load(run.reward_config, loaded.labels);

  ProcessGroup* group = run.options.process_group;
  if (group != nullptr) group->require_same("the SFT policy (its fingerprint)", loaded.fingerprint);

  GrpoRunResult result;
  result.training = train_grpo_offline(*loaded.policy, loaded.tokenizer, train, test, loaded.labels, run.options,
                                       similar, on_progress);
  result.fingerprint = loaded.fingerprint;
  if (group != nullptr && !group->is_main()) return result;  // only rank 0 writes
  result.adapters_dir = run.out_dir;
  policy::save_adapters(*loaded.policy, run.options.adapters, run.out_dir, run.policy_dir, loaded.fingerprint);

  const auto& o = run.options;
  json metrics;
  metrics["policy"] = run.policy_dir;
  metrics["data_dir"] = run.data_dir;
  metrics["train_splits"] = run.train_splits;
  metrics["options"] = {
      {"steps", o.steps}, {"batch_size", o.batch_size}, {"learning_rate", o.learning_rate},
      {"group_size", o.sampler.group_size}, {"temperature", o.sampler.temperature},
      {"kl_coef", o.loss.kl_coef}, {"clip_epsilon", o.loss.clip_epsilon},
      {"kl", o.loss.kl == rl::KlMode::kExact ? "exact" : "k3"}, {"scale_rewards", rl::advantage_scaling_name(o.scaling)},
      {"objective", rl::objective_name(o.objective)},
      {"update_epochs", o.update_epochs}, {"agreement_weight", o.reward.agreement_weight},
      {"margin_weight", o.reward.margin_weight}, {"consistency_weight", o.reward.consistency_weight},
      {"entropy_weight", o.reward.entropy_weight}, {"lora_r", o.adapters.lora.r()},
      {"lora_alpha", o.adapters.lora.alpha()}, {"lora_dropout", o.adapters.lora.dropout()},
      {"use_rslora", o.adapters.lora.use_rslora()}, {"layers", o.adapters.resolved_layers(loaded.policy->config().num_hidden_layers)},
      {"targets", o.adapters.targets},
      {"head", o.adapters.head == policy::HeadMode::kFullCopy ? "copy" : o.adapters.head == policy::HeadMode::kLora ? "lora" : "frozen"},
      {"weight_decay", o.weight_decay}, {"max_grad_norm", o.max_grad_norm},
      {"with_replacement", o.sampler.with_replacement}, {"k3_clamp", o.loss.k3_clamp},
      {"cache_frozen", o.cache_frozen}, {"seed", o.seed}};
  metrics["similarity"] = json::parse(similar.to_json(loaded.labels));
  json history = json::array();
  for (const auto& s : result.training.history) {
    json row = {{"step", s.step}, {"loss", s.loss}, {"surrogate", s.surrogate}, {"kl_mean", s.kl_mean},
                {"kl_max", s.kl_max}, {"clip_fraction", s.clip_fraction}, {"entropy", s.entropy},
                {"zero_std_fraction", s.zero_std_fraction}, {"grad_norm", s.grad_norm},
                {"reward_mean", s.reward_mean}, {"seconds", s.seconds}};
    if (s.discarded) row["discarded"] = s.discard_reason;  // absent for a kept step
    history.push_back(row);
  }
  metrics["history"] = history;
  json evals = json::array();
  for (const auto& e : result.training.evals)
    evals.push_back({{"step", e.step}, {"accuracy", e.accuracy}, {"macro_f1", e.macro_f1}, {"kl_mean", e.kl_mean}});
  metrics["evals"] = evals;
  metrics["test"] = json::parse(result.training.final_report.to_json());
  metrics["seconds"] = result.training.seconds;
  detail::add_ranks(metrics, group);
  io::write_file_atomic((std::filesystem::path(run.out_dir) / "metrics.json").string(), metrics.dump(2) + "\n");
  return result;
}

}  // namespace grpo::train
