#include "grpo/train/sft.hpp"

#include "train/batching.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adamw.h>

#include <chrono>
#include <cmath>
#include <numeric>
#include <optional>
#include <sstream>

namespace grpo::train {
namespace {

using Clock = std::chrono::steady_clock;

c10::Device device_of(policy::EmotionPolicyImpl& policy) { return policy.classifier->weight.device(); }

// What every rank of a data-parallel run must share (they would make different steps otherwise).
std::string describe(const SftOptions& o) {
  std::ostringstream s;
  s.precision(17);
  s << "lr " << o.learning_rate << ", epochs " << o.epochs << ", batch " << o.batch_size << ", weight decay "
    << o.weight_decay << ", warm-up " << o.warmup_fraction << ", clipping " << o.max_grad_norm << ", averaged "
    << std::boolalpha << o.average_weights << ", seed " << o.seed;
  return s.str();
}

}  // namespace

std::vector<int> predict(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                         const std::vector<data::DialogueRecord>& records, int batch_size) {
  const auto rows = detail::tokenize_records(tokenizer, records);
  std::vector<std::size_t> order(rows.size());
  std::iota(order.begin(), order.end(), 0);
  const bool was_training = policy.is_training();
  policy.eval();
  torch::NoGradGuard no_grad;
  std::vector<int> out;
  out.reserve(rows.size());
  for (std::size_t start = 0; start < rows.size(); start += static_cast<std::size_t>(batch_size)) {
    const auto n = std::min<std::size_t>(static_cast<std::size_t>(batch_size), rows.size() - start);
    auto [ids, mask] = detail::pad_rows(rows, order.data() + start, n, tokenizer.pad_id(), device_of(policy));
    auto pred = policy.forward(ids, mask).argmax(-1).to(at::kCPU);
    for (std::size_t i = 0; i < n; ++i) out.push_back(static_cast<int>(pred[static_cast<std::int64_t>(i)].item<std::int64_t>()));
  }
  if (was_training) policy.train();
  return out;
}

data::ClassificationReport evaluate(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                    const std::vector<data::DialogueRecord>& records, const data::LabelSet& labels,
                                    int batch_size) {
  std::vector<int> truth;
  truth.reserve(records.size());
  for (const auto& r : records) truth.push_back(r.emotion);
  return data::compute_report(truth, predict(policy, tokenizer, records, batch_size), labels);
}

namespace {

// evaluate(), each rank predicting its shard of the records and every rank getting the report.
data::ClassificationReport evaluate_on_ranks(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                             const std::vector<data::DialogueRecord>& records,
                                             const data::LabelSet& labels, ProcessGroup* group) {
  if (group == nullptr) return evaluate(policy, tokenizer, records, labels);
  const auto mine = shard_of(records.size(), group->rank(), group->world_size());
  const std::vector<data::DialogueRecord> local(records.begin() + static_cast<std::ptrdiff_t>(mine.begin),
                                                records.begin() + static_cast<std::ptrdiff_t>(mine.end));
  const auto predicted = local.empty() ? std::vector<int>{} : predict(policy, tokenizer, local);
  const auto all = group->all_gather_rows(at::tensor(std::vector<std::int64_t>(predicted.begin(), predicted.end()), at::kLong));
  const auto* p = all.data_ptr<std::int64_t>();
  std::vector<int> truth, pred(p, p + records.size());
  for (const auto& r : records) truth.push_back(r.emotion);
  return data::compute_report(truth, pred, labels);
}

// The polynomial-decay average of the trainable weights (SftOptions::average_weights); off, every
// call does nothing.
class WeightAverage {
 public:
  WeightAverage(const std::vector<at::Tensor>& params, bool on) : params_(params) {
    if (!on) return;
    at::NoGradGuard no_grad;
    for (const auto& p : params_) average_.push_back(p.detach().clone());
  }
  void update(std::int64_t step) {
    if (average_.empty()) return;
    const double t = static_cast<double>(step);
    const double r = (1 + t) / (10 + t);
    at::NoGradGuard no_grad;
    for (std::size_t i = 0; i < params_.size(); ++i) average_[i].mul_(r).add_(params_[i].detach(), 1 - r);
  }
  // Exchanges the live weights and the average (twice: back as they were).
  void swap() {
    at::NoGradGuard no_grad;
    for (std::size_t i = 0; i < average_.size(); ++i) {
      auto live = params_[i].detach().clone();
      params_[i].detach().copy_(average_[i]);
      average_[i] = std::move(live);
    }
  }

 private:
  std::vector<at::Tensor> params_;
  std::vector<at::Tensor> average_;
};

}  // namespace

std::vector<EpochStats> train_sft(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                  const std::vector<data::DialogueRecord>& train,
                                  const std::vector<data::DialogueRecord>* eval, const data::LabelSet& labels,
                                  const SftOptions& options, const std::function<void(const SftProgress&)>& on_progress) {
  if (train.empty()) throw std::invalid_argument("SFT: no training records");
  if (options.epochs <= 0 || options.batch_size <= 0 || !(options.learning_rate > 0))
    throw std::invalid_argument("SFT: epochs, batch size and learning rate must be positive");
  for (std::size_t i = 0; i < train.size(); ++i)
    if (train[i].emotion < 0 || train[i].emotion >= policy.num_classes())
      throw std::invalid_argument("SFT: record " + std::to_string(i) + " has label " + std::to_string(train[i].emotion) +
                                  " outside the policy's " + std::to_string(policy.num_classes()) + " classes");

  const auto rows = detail::tokenize_records(tokenizer, train);
  std::vector<std::int64_t> targets;
  for (const auto& r : train) targets.push_back(r.emotion);

  std::vector<at::Tensor> params;
  for (auto& p : policy.parameters())
    if (p.requires_grad()) params.push_back(p);
  if (params.empty()) throw std::invalid_argument("SFT: the policy has no trainable parameters");
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(options.learning_rate)
                                            .weight_decay(options.weight_decay));

  ProcessGroup* group = options.process_group;
  const int rank = group != nullptr ? group->rank() : 0;
  const int world = group != nullptr ? group->world_size() : 1;
  if (group != nullptr) {
    // Every rank must train the same records in the same order from the same weights.
    group->require_same("the training records (token ids and labels)", detail::rows_fingerprint(rows, targets));
    group->require_same("the SFT options", describe(options));
    detail::broadcast_module(*group, policy);
  }
  std::optional<GradientSum> gradient_sum;
  if (group != nullptr) gradient_sum.emplace(*group, params);
  detail::SplitMix64 rng{options.seed};  // the batch order: the same on every rank
  torch::manual_seed(detail::rank_seed(options.seed, rank));  // dropout: masks of its own per rank
  const auto device = device_of(policy);
  const auto B = static_cast<std::size_t>(options.batch_size);
  const std::int64_t steps_per_epoch = static_cast<std::int64_t>((rows.size() + B - 1) / B);
  const std::int64_t total_steps = steps_per_epoch * options.epochs;
  const auto warmup = static_cast<std::int64_t>(options.warmup_fraction * static_cast<double>(total_steps));
  std::vector<std::size_t> order(rows.size());
  std::iota(order.begin(), order.end(), 0);

  WeightAverage average(params, options.average_weights);

  std::vector<EpochStats> history;
  const auto run_start = Clock::now();
  std::int64_t global_step = 0;
  for (int epoch = 1; epoch <= options.epochs; ++epoch) {
    policy.train();
    rng.shuffle(order);
    const auto epoch_start = Clock::now();
    double loss_sum = 0;
    std::size_t seen = 0;
    for (std::int64_t step = 0; step < steps_per_epoch; ++step) {
      const auto start = static_cast<std::size_t>(step) * B;
      const auto n = std::min(B, rows.size() - start);  // the global batch
      const auto mine = shard_of(n, rank, world);       // this rank's rows of it

      if (warmup > 0) {
        const double scale = std::min(1.0, static_cast<double>(global_step + 1) / static_cast<double>(warmup));
        for (auto& param_group : optimizer.param_groups())
          static_cast<torch::optim::AdamWOptions&>(param_group.options()).lr(options.learning_rate * scale);
      }
      optimizer.zero_grad();
      // The mean loss of the global batch: alone, the mean of its rows; on ranks, each rank's sum
      // over its rows divided by the global count, gradients summed.
      auto loss = at::zeros({1});
      if (mine.size() > 0) {
        const auto* idx = order.data() + start + mine.begin;
        auto [ids, mask] = detail::pad_rows(rows, idx, mine.size(), tokenizer.pad_id(), device);
        std::vector<std::int64_t> y(mine.size());
        for (std::size_t i = 0; i < mine.size(); ++i) y[i] = targets[idx[i]];
        auto target = at::tensor(y, at::kLong).to(device);
        auto logits = policy.forward(ids, mask);
        auto local = group == nullptr ? at::cross_entropy_loss(logits, target)
                                      : at::cross_entropy_loss(logits, target, {}, at::Reduction::Sum) /
                                            static_cast<double>(n);
        local.backward();
        loss = local.detach().reshape({1}).to(at::kCPU);
      }
      if (group != nullptr) {
        gradient_sum->finish();
        group->allreduce_sum({loss});
      }
      if (options.max_grad_norm > 0) torch::nn::utils::clip_grad_norm_(params, options.max_grad_norm);
      optimizer.step();
      average.update(global_step);
      ++global_step;

      loss_sum += loss.item<double>() * static_cast<double>(n);
      seen += n;
      if (on_progress) {
        SftProgress p;
        p.epoch = epoch;
        p.epochs = options.epochs;
        p.step = step + 1;
        p.steps_per_epoch = steps_per_epoch;
        p.loss = loss_sum / static_cast<double>(seen);
        const double elapsed = std::chrono::duration<double>(Clock::now() - run_start).count();
        const double done = static_cast<double>(global_step) / static_cast<double>(total_steps);
        p.examples_per_second = static_cast<double>(seen) /
                                std::max(1e-9, std::chrono::duration<double>(Clock::now() - epoch_start).count());
        p.eta_seconds = done > 0 ? elapsed * (1 - done) / done : 0;
        on_progress(p);
      }
    }
    EpochStats stats;
    stats.epoch = epoch;
    stats.train_loss = loss_sum / static_cast<double>(seen);
    stats.seconds = std::chrono::duration<double>(Clock::now() - epoch_start).count();
    stats.examples_per_second = static_cast<double>(seen) / std::max(1e-9, stats.seconds);
    // The averaged weights are the ones scored, and kept after the last epoch.
    const bool scored = eval != nullptr && !eval->empty();
    if (scored || epoch == options.epochs) average.swap();
    if (scored) stats.eval = evaluate_on_ranks(policy, tokenizer, *eval, labels, group);
    if (scored && epoch < options.epochs) average.swap();
    history.push_back(std::move(stats));
  }
  policy.eval();
  return history;
}

}  // namespace grpo::train
