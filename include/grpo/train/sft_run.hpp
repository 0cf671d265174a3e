#pragma once
/// \file
/// The whole SFT job behind `grpo sft` and the built-in default model.
///
/// From a data directory (sft.jsonl, grpo.jsonl, test.jsonl as `grpo synth` writes them), either
/// fine-tunes a Hugging Face DeBERTa-v3 snapshot (`base_model`) or builds a from-scratch encoder
/// of a preset with a SentencePiece tokenizer trained on the training texts, trains it, evaluates
/// on the test split after each epoch, and writes a policy directory plus `metrics.json`.
///
/// Example:
///
///     grpo::train::SftRunOptions run;
///     run.data_dir = "models/default/data";
///     run.out_dir = "models/default/policy";
///     run.preset = "tiny";
///     auto result = grpo::train::run_sft(run);   // result.final_report.accuracy

#include "grpo/data/metrics.hpp"
#include "grpo/train/sft.hpp"

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace grpo::train {

struct SftRunOptions {
  std::string data_dir;                    ///< holds sft.jsonl, grpo.jsonl, test.jsonl (and labels.json, optional)
  std::string out_dir;                     ///< the policy directory to write
  std::string preset = "tiny";             ///< from-scratch encoder (ignored with base_model)
  std::string base_model;                  ///< Hugging Face snapshot directory (config.json, model.safetensors, spm.model)
  std::optional<SftOptions> sft;           ///< training options; default: the preset's, or the paper's with base_model
  std::vector<std::string> train_splits;   ///< default: the preset's, or {"sft"} with base_model
  std::optional<std::int64_t> max_length;  ///< tokenizer truncation; default: the preset's
  double head_dropout = 0.3;               ///< the paper's classification-head dropout
  std::uint64_t seed = 1;                  ///< weights initialisation (from scratch) and the head
  std::string labels_path;                 ///< labels.json; default: DATA/labels.json if present, else the paper's six
  /// Data-parallel ranks (not owned; null: this process alone): every rank reads the same data
  /// directory, rank 0 trains the tokenizer (the others get its bytes) and alone writes `out_dir`.
  ProcessGroup* process_group = nullptr;
};

struct SftRunResult {
  std::vector<EpochStats> epochs;
  data::ClassificationReport final_report;  ///< on the test split, after the last epoch
  std::string policy_dir;
  std::string fingerprint;
  std::size_t train_examples = 0, test_examples = 0;
  std::int64_t parameters = 0;
  double seconds = 0;
};

/// Runs the job; writes OUT/{config.json, spm.model, model.safetensors, labels.json, fingerprint.json,
/// metrics.json} (on rank 0 only: the other ranks' results have no directory or fingerprint).
/// Throws std::runtime_error naming the file for bad data.
SftRunResult run_sft(const SftRunOptions& options, const std::function<void(const SftProgress&)>& on_progress = {});

/// Records of the named splits of a data directory ("sft", "grpo", "test"), concatenated.
std::vector<data::DialogueRecord> read_splits(const std::string& data_dir, const std::vector<std::string>& splits,
                                              const data::LabelSet& labels);

/// The label set of a data directory: DATA/labels.json when present, else the paper's six.
data::LabelSet data_labels(const std::string& data_dir, const std::string& labels_path = "");

}  // namespace grpo::train
