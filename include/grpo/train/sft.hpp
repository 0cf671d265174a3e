#pragma once
/// \file
/// Supervised fine-tuning of an EmotionPolicy with cross-entropy (torch-level).
///
/// The paper's recipe: AdamW (lr 2e-5), batch 16, 5 epochs on the SFT split, the turn formatted as
/// `HUMAN: {utterance} ROBOT: {response}`. Texts are tokenized once; batches are drawn in a
/// seeded order that is the same on every platform.
///
/// Example:
///
///     grpo::train::SftOptions options;            // the paper's defaults
///     auto history = grpo::train::train_sft(*policy, tokenizer, train, &test, labels, options);
///     // history.back().eval->accuracy

#include "grpo/data/dialogue.hpp"
#include "grpo/data/metrics.hpp"
#include "grpo/policy/emotion_policy.hpp"
#include "grpo/text/tokenizer.hpp"
#include "grpo/train/distributed.hpp"

#include <functional>
#include <optional>
#include <vector>

namespace grpo::train {

struct SftOptions {
  double learning_rate = 2e-5;   ///< AdamW learning rate
  int epochs = 5;
  int batch_size = 16;
  double weight_decay = 0.01;    ///< AdamW decoupled weight decay (transformers' default is 0; the paper does not say)
  double warmup_fraction = 0.0;  ///< linear warm-up over this fraction of the steps, then constant
  double max_grad_norm = 1.0;    ///< gradient clipping (<= 0: none)
  /// Weight averaging (polynomial-decay averaging, Shamir and Zhang 2013, eta = 8): after step t
  /// (from 0) avg = r avg + (1 - r) w with r = (1 + t) / (10 + t), the starting weights counting as
  /// the first iterate: a mean of the weights that leans on the last part of the run; it is what
  /// each epoch's evaluation scores and what the policy holds at the end. Off: the last step's weights.
  bool average_weights = false;
  std::uint64_t seed = 1;        ///< batch order and dropout
  /// Data-parallel ranks (not owned; null: this process alone). Every rank takes its shard of each
  /// global batch of `batch_size`, the gradients are summed, rank 0's weights are everyone's at the
  /// start, and the evaluations are split over the ranks (every rank gets the whole report). Every
  /// rank must pass the same options and records (checked). Dropout draws its own masks per rank.
  ProcessGroup* process_group = nullptr;
};

/// Where training stands, for progress displays.
struct SftProgress {
  int epoch = 0, epochs = 0;
  std::int64_t step = 0, steps_per_epoch = 0;
  double loss = 0;                ///< running mean loss of this epoch
  double examples_per_second = 0;
  double eta_seconds = 0;         ///< for the whole run
};

/// One epoch's result.
struct EpochStats {
  int epoch = 0;
  double train_loss = 0;
  double seconds = 0;
  double examples_per_second = 0;
  std::optional<data::ClassificationReport> eval;  ///< on the evaluation records, when given
};

/// Trains all parameters that require gradients. Throws std::invalid_argument for empty data, a
/// label outside the policy's classes or bad options.
std::vector<EpochStats> train_sft(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                  const std::vector<data::DialogueRecord>& train,
                                  const std::vector<data::DialogueRecord>* eval, const data::LabelSet& labels,
                                  const SftOptions& options,
                                  const std::function<void(const SftProgress&)>& on_progress = {});

/// Most probable class of each record (eval mode, no gradients), in batches.
std::vector<int> predict(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                         const std::vector<data::DialogueRecord>& records, int batch_size = 64);

/// predict() then compute_report() against the records' labels.
data::ClassificationReport evaluate(policy::EmotionPolicyImpl& policy, const text::DebertaTokenizer& tokenizer,
                                    const std::vector<data::DialogueRecord>& records, const data::LabelSet& labels,
                                    int batch_size = 64);

}  // namespace grpo::train
