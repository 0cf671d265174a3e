#include "grpo/train/grpo_offline.hpp"

#include "train/batching.hpp"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/optim/adamw.h>

#include <chrono>
#include <numeric>
#include <optional>
#include <sstream>

namespace grpo::train {
namespace {

using Clock = std::chrono::steady_clock;

// What never changes for an input during the run.
struct CachedInput {
  at::Tensor hidden;    // [L_i, H] output of the frozen layers (real tokens only)
  at::Tensor logp_ref;  // [K] the reference's log-probabilities (at the sampling temperature)
};

class FrozenCache {
 public:
  FrozenCache(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
              const std::vector<data::DialogueRecord>& records, std::int64_t first_trainable, double temperature,
              bool keep_hidden)
      : policy_(policy), first_(first_trainable), temperature_(temperature), keep_hidden_(keep_hidden),
        pad_id_(tokenizer.pad_id()), rows_(detail::tokenize_records(tokenizer, records)), entries_(records.size()) {}

  // Padded hidden states [B, L, H], mask [B, L] and reference log-probabilities [B, K] of `idx`.
  // The reference's log-probabilities are computed once per input and kept; the frozen layers'
  // output is kept too with keep_hidden, else recomputed for every batch.
  const std::vector<std::vector<std::int64_t>>& rows() const { return rows_; }

  void batch(const std::vector<std::size_t>& idx, at::Tensor& hidden, at::Tensor& mask, at::Tensor& logp_ref) {
    const auto device = policy_.classifier->weight.device();
    std::vector<std::size_t> missing;
    for (auto i : idx)
      if (!entries_[i].logp_ref.defined() || (keep_hidden_ && !entries_[i].hidden.defined())) missing.push_back(i);
    at::NoGradGuard no_grad;
    if (!missing.empty()) {
      auto [ids, m] = detail::pad_rows(rows_, missing.data(), missing.size(), pad_id_, device);
      auto h = policy_.hidden_below(ids, m, first_);
      at::Tensor ref;
      {
        policy::AdaptersOff reference(policy_);
        ref = at::log_softmax(policy_.logits_from(h, m, first_) / temperature_, -1);
      }
      for (std::size_t k = 0; k < missing.size(); ++k) {
        auto& e = entries_[missing[k]];
        const auto row = static_cast<std::int64_t>(k);
        e.logp_ref = ref[row].clone();
        if (keep_hidden_) e.hidden = h[row].slice(0, 0, static_cast<std::int64_t>(rows_[missing[k]].size())).clone();
      }
    }
    std::vector<at::Tensor> refs;
    for (auto i : idx) refs.push_back(entries_[i].logp_ref);
    logp_ref = at::stack(refs);
    if (!keep_hidden_) {
      auto [ids, m] = detail::pad_rows(rows_, idx.data(), idx.size(), pad_id_, device);
      hidden = policy_.hidden_below(ids, m, first_);
      mask = m;
      return;
    }
    std::int64_t L = 0;
    for (auto i : idx) L = std::max<std::int64_t>(L, static_cast<std::int64_t>(rows_[i].size()));
    const auto H = entries_[idx.front()].hidden.size(1);
    hidden = at::zeros({static_cast<std::int64_t>(idx.size()), L, H}, entries_[idx.front()].hidden.options());
    mask = at::zeros({static_cast<std::int64_t>(idx.size()), L}, at::TensorOptions().dtype(at::kLong).device(device));
    for (std::size_t k = 0; k < idx.size(); ++k) {
      const auto n = entries_[idx[k]].hidden.size(0);
      hidden[static_cast<std::int64_t>(k)].slice(0, 0, n).copy_(entries_[idx[k]].hidden);
      mask[static_cast<std::int64_t>(k)].slice(0, 0, n).fill_(1);
    }
  }

 private:
  policy::EmotionPolicyImpl& policy_;
  std::int64_t first_;
  double temperature_;
  bool keep_hidden_;
  std::int64_t pad_id_;
  std::vector<std::vector<std::int64_t>> rows_;
  std::vector<CachedInput> entries_;
};

// What every rank of a data-parallel run must share (they would draw or step differently otherwise).
std::string describe(const GrpoOfflineOptions& o, const rl::SimilarityRewardConfig& similar, const data::LabelSet& labels) {
  std::ostringstream s;
  s.precision(17);
  s << "steps " << o.steps << ", batch " << o.batch_size << ", lr " << o.learning_rate << ", weight decay "
    << o.weight_decay << ", clipping " << o.max_grad_norm << ", passes " << o.update_epochs << ", G "
    << o.sampler.group_size << ", T " << o.sampler.temperature << (o.sampler.with_replacement ? " with" : " without")
    << " replacement, beta " << o.loss.kl_coef << ", eps " << o.loss.clip_epsilon << ", kl "
    << static_cast<int>(o.loss.kl) << "/" << o.loss.k3_clamp << ", scaling " << static_cast<int>(o.scaling)
    << ", objective " << static_cast<int>(o.objective) << ", reward " << o.reward.agreement_weight << "/"
    << o.reward.margin_weight << "/" << o.reward.consistency_weight << "/" << o.reward.entropy_weight << ", LoRA r "
    << o.adapters.lora.r() << " alpha " << o.adapters.lora.alpha() << " dropout " << o.adapters.lora.dropout()
    << (o.adapters.lora.use_rslora() ? " rs" : "") << ", top " << o.adapters.top_layers << ", head "
    << static_cast<int>(o.adapters.head) << (o.adapters.all_layers ? ", all layers" : "") << ", layers";
  for (auto l : o.adapters.layers) s << " " << l;
  s << ", targets";
  for (const auto& t : o.adapters.targets) s << " " << t;
  s << ", eval every " << o.eval_every << ", cache " << o.cache_frozen << ", seed " << o.seed << ", similarity "
    << similar.to_json(labels);
  return s.str();
}

// Accuracy, macro-F1 and mean exact KL to the reference on the test records. On ranks, each rank
// takes its shard of them (its cache holds only those) and the predictions and KL sums are
// gathered: every rank gets the report of the whole set.
GrpoEvalStats evaluate_step(policy::EmotionPolicyImpl& policy, FrozenCache& cache, std::int64_t first,
                            double temperature, const std::vector<data::DialogueRecord>& records,
                            const data::LabelSet& labels, std::int64_t step, ProcessGroup* group,
                            data::ClassificationReport* report) {
  torch::NoGradGuard no_grad;
  const auto mine = group != nullptr ? shard_of(records.size(), group->rank(), group->world_size())
                                     : Shard{0, records.size()};
  std::vector<std::int64_t> pairs;  // (truth, prediction) of this rank's records, in order
  double kl_sum = 0;
  for (std::size_t start = mine.begin; start < mine.end; start += 128) {
    std::vector<std::size_t> idx(std::min<std::size_t>(128, mine.end - start));
    std::iota(idx.begin(), idx.end(), start);
    at::Tensor hidden, mask, logp_ref;
    cache.batch(idx, hidden, mask, logp_ref);
    auto logits = policy.logits_from(hidden, mask, first);
    auto logp = at::log_softmax(logits / temperature, -1);
    kl_sum += rl::categorical_kl(logp, logp_ref).sum().item<double>();
    auto am = logits.argmax(-1).to(at::kCPU);
    for (std::size_t k = 0; k < idx.size(); ++k) {
      pairs.push_back(records[idx[k]].emotion);
      pairs.push_back(am[static_cast<std::int64_t>(k)].item<std::int64_t>());
    }
  }
  auto rows = at::tensor(pairs, at::kLong).view({-1, 2});
  if (group != nullptr) {
    rows = group->all_gather_rows(rows);
    auto kl = at::full({1}, kl_sum, at::kDouble);
    group->allreduce_sum({kl});
    kl_sum = kl.item<double>();
  }
  std::vector<int> truth, pred;
  const auto* p = rows.data_ptr<std::int64_t>();
  for (std::int64_t k = 0; k < rows.size(0); ++k) {
    truth.push_back(static_cast<int>(p[2 * k]));
    pred.push_back(static_cast<int>(p[2 * k + 1]));
  }
  auto r = data::compute_report(truth, pred, labels);
  if (report != nullptr) *report = r;
  return {step, r.accuracy, r.macro_f1, kl_sum / static_cast<double>(records.size())};
}

}  // namespace

GrpoOfflineResult train_grpo_offline(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                     const std::vector<data::DialogueRecord>& train,
                                     const std::vector<data::DialogueRecord>& test, const data::LabelSet& labels,
                                     const GrpoOfflineOptions& o, const rl::SimilarityRewardConfig& similar,
                                     const std::function<void(const GrpoProgress&)>& on_progress) {
  const auto start = Clock::now();
  if (train.empty() || test.empty()) throw std::invalid_argument("GRPO: training and test records are both needed");
  if (o.steps <= 0 || o.batch_size <= 0 || o.update_epochs <= 0 || !(o.learning_rate > 0))
    throw std::invalid_argument("GRPO: steps, batch size, update epochs and learning rate must be positive");
  if (static_cast<std::int64_t>(similar.num_classes()) != policy.num_classes())
    throw std::invalid_argument("GRPO: the similarity relation has " + std::to_string(similar.num_classes()) +
                                " classes, the policy " + std::to_string(policy.num_classes()));
  for (std::size_t i = 0; i < train.size(); ++i)
    if (train[i].emotion < 0 || train[i].emotion >= policy.num_classes())
      throw std::invalid_argument("GRPO: record " + std::to_string(i) + " has a label outside the policy's classes");

  // The reference is this policy with adapters off: that is the starting policy only when it starts
  // without trained adapters or head copy (a policy that has them would need its own frozen copy).
  if (policy.has_adapters())
    throw std::invalid_argument("GRPO: the policy already carries adapters; offline GRPO starts from a base policy "
                                "(its reference is the same policy with adapters off)");
  // The adapters' initial draw comes from the seed too, on a stream of its own (not the sampling one).
  policy::inject_adapters(policy, o.adapters, policy::adapter_init_generator(o.seed));
  // The lowest layer that trains: everything below it is frozen and shared with the reference.
  const std::int64_t first = policy::first_adapted_layer(policy);
  policy.eval();  // dropout off: cached values are exact, ratios are not noise
  policy.set_adapters_enabled(true);
  const auto params = policy::adapter_parameters(policy);
  const auto adapters = policy::adapter_state(policy);  // the same tensors by name (a discarded step restores them)
  ProcessGroup* group = o.process_group;
  const int rank = group != nullptr ? group->rank() : 0;
  const int world = group != nullptr ? group->world_size() : 1;
  if (world > 1 && o.objective == rl::GrpoObjective::kAllClasses && o.scaling == rl::AdvantageScaling::kBatch)
    throw std::invalid_argument("GRPO: the all-classes objective's batch scaling pools the batch inside each rank's loss: "
                                "across " + std::to_string(world) + " ranks use scaling group or none");
  const auto device = policy.classifier->weight.device();
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(o.learning_rate).weight_decay(o.weight_decay));

  FrozenCache train_cache(policy, tokenizer, train, first, o.sampler.temperature, o.cache_frozen);
  FrozenCache test_cache(policy, tokenizer, test, first, o.sampler.temperature, o.cache_frozen);
  if (group != nullptr) {
    // Every rank must train the same records from the same policy and adapters.
    std::vector<std::int64_t> all_labels;
    for (const auto& r : train) all_labels.push_back(r.emotion);
    group->require_same("the training records (token ids and labels)", detail::rows_fingerprint(train_cache.rows(), all_labels));
    group->require_same("the GRPO options and the similarity relation", describe(o, similar, labels));
    detail::broadcast_module(*group, policy);
  }
  std::optional<GradientSum> gradient_sum;
  if (group != nullptr) gradient_sum.emplace(*group, params);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(o.seed);
  detail::SplitMix64 order_rng{o.seed};
  std::vector<std::size_t> order(train.size());
  std::iota(order.begin(), order.end(), 0);
  std::size_t cursor = order.size();

  GrpoOfflineResult result;
  result.evals.push_back(evaluate_step(policy, test_cache, first, o.sampler.temperature, test, labels, 0, group, nullptr));
  const auto B = static_cast<std::size_t>(o.batch_size);
  for (std::int64_t step = 1; step <= o.steps; ++step) {
    const auto step_start = Clock::now();
    std::vector<std::size_t> idx;
    while (idx.size() < std::min(B, train.size())) {
      if (cursor == order.size()) {
        order_rng.shuffle(order);
        cursor = 0;
      }
      idx.push_back(order[cursor++]);
    }
    // This rank's rows of the global batch; alone, all of them.
    const auto mine = shard_of(idx.size(), rank, world);
    const std::vector<std::size_t> local(idx.begin() + static_cast<std::ptrdiff_t>(mine.begin),
                                         idx.begin() + static_cast<std::ptrdiff_t>(mine.end));
    const double weight = static_cast<double>(mine.size()) / static_cast<double>(idx.size());
    const auto rows_of = [&mine](const at::Tensor& global) {
      return global.narrow(0, static_cast<std::int64_t>(mine.begin), static_cast<std::int64_t>(mine.size()));
    };
    at::Tensor hidden, mask, logp_ref;
    if (!local.empty()) train_cache.batch(local, hidden, mask, logp_ref);
    std::vector<std::int64_t> y;
    for (auto i : idx) y.push_back(train[i].emotion);
    const auto label = at::tensor(y, at::kLong);

    GrpoStepStats stats;
    stats.step = step;
    GrpoTargets targets;  // this rank's rows
    targets.logp_ref = logp_ref;
    GrpoStepOptions step_options;
    step_options.passes = o.update_epochs;
    step_options.max_grad_norm = o.max_grad_norm;
    // Every term is a mean over inputs: a rank's share of the global mean is its mean times its
    // share of the rows, and the gradients add up (alone, weight 1).
    step_options.loss_weight = weight;
    GrpoStepHooks hooks;
    if (group != nullptr) {
      hooks.sum_gradients = [&] { gradient_sum->finish(); };
      hooks.agree = [group](bool fine_here) { return group->allreduce_max(fine_here ? 0.0 : 1.0) == 0.0; };
    }
    hooks.after_pass = [&](int pass, const std::optional<rl::LossTerms>& terms, double norm) {
      stats.grad_norm = norm;
      // Every figure of the report comes from the same (last) pass; with several passes the later
      // ones see ratios away from 1, which is where clipping shows.
      if (pass + 1 < o.update_epochs) return;
      // The report's figures: this rank's share of the global means (alone, all of it), summed.
      auto figures = at::zeros({5}, at::kDouble);
      if (terms)
        figures = at::tensor(std::vector<double>{terms->loss.item<double>(), terms->surrogate.item<double>(),
                                                 terms->kl.item<double>(), terms->clip_fraction, terms->entropy},
                             at::kDouble) * weight;
      if (group != nullptr) group->allreduce_sum({figures});
      stats.loss = figures[0].item<double>();
      stats.surrogate = figures[1].item<double>();
      stats.kl_mean = figures[2].item<double>();
      stats.clip_fraction = figures[3].item<double>();
      stats.entropy = figures[4].item<double>();
      stats.kl_max = group != nullptr ? group->allreduce_max(terms ? terms->kl_max : 0.0) : terms->kl_max;
    };
    const auto outcome = grpo_step(optimizer, params, adapters, step_options, [&](int pass) -> std::optional<rl::LossTerms> {
      const auto logits = local.empty() ? at::Tensor() : policy.logits_from(hidden, mask, first);
      if (pass == 0) {
        // The sampling policy is the policy before this update. The groups are drawn over the
        // whole global batch on every rank (its logits gathered: B x K numbers), so the draws,
        // the rewards and batch-scaled advantages are those of one process, whatever the ranks.
        auto batch_logits = local.empty() ? at::zeros({0, policy.num_classes()}, policy.classifier->weight.options())
                                          : logits.detach();
        if (group != nullptr) batch_logits = group->all_gather_rows(batch_logits.to(at::kCPU)).to(device);
        const auto sample = rl::sample_groups(batch_logits, o.sampler, gen);
        const auto probs = sample.log_probs.exp();
        if (o.objective == rl::GrpoObjective::kAllClasses) {
          const auto rewards = rl::proxy_rewards_all(label, probs, similar, o.reward);
          stats.reward_mean = (probs * rewards).sum(1).mean().item<double>();
          targets.rewards_all = rows_of(rewards);
          targets.logp_old_all = rows_of(sample.log_probs);
        } else {
          auto rewards = rl::proxy_rewards(sample.candidates, label, probs, similar, o.reward);
          auto adv = rl::group_advantages(rewards, o.scaling);
          stats.zero_std_fraction = static_cast<double>(adv.zero_std_groups) / static_cast<double>(idx.size());
          stats.reward_mean = rewards.mean().item<double>();
          targets.advantages = rows_of(adv.values);
          targets.candidates = rows_of(sample.candidates);
          targets.logp_old = rows_of(sample.logp);
        }
      }
      if (local.empty()) return std::nullopt;
      const auto logp = at::log_softmax(logits / o.sampler.temperature, -1);  // [B_local, K]
      return grpo_objective_loss(o.objective, logp, targets, o.loss, o.scaling);
    }, hooks);
    stats.discarded = outcome.discarded;
    stats.discard_reason = outcome.reason;
    stats.seconds = std::chrono::duration<double>(Clock::now() - step_start).count();
    result.history.push_back(stats);
    const bool last = step == o.steps;
    if (last || (o.eval_every > 0 && step % o.eval_every == 0))
      result.evals.push_back(evaluate_step(policy, test_cache, first, o.sampler.temperature, test, labels, step, group,
                                           last ? &result.final_report : nullptr));
    if (on_progress) {
      GrpoProgress p;
      p.step = step;
      p.steps = o.steps;
      p.last = stats;
      p.eval = &result.evals.back();
      const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
      p.eta_seconds = elapsed / static_cast<double>(step) * static_cast<double>(o.steps - step);
      on_progress(p);
    }
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return result;
}

}  // namespace grpo::train
