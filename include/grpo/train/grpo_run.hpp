#pragma once
/// \file
/// The offline GRPO job behind `grpo train` (torch-level).
///
/// Loads an SFT policy directory, trains adapters on the data directory's grpo split with the proxy
/// reward, evaluates on its test split, and writes the adapters in PEFT's layout plus
/// `metrics.json` (options, per-step history, evaluations, final report) into `out_dir`.
///
/// Example:
///
///     grpo::train::GrpoRunOptions run;
///     run.policy_dir = "models/default/policy";
///     run.data_dir = "models/default/data";
///     run.out_dir = "models/default/grpo";
///     run.options.steps = 500;
///     auto result = grpo::train::run_grpo_offline(run);

#include "grpo/train/grpo_offline.hpp"

#include <string>
#include <vector>

namespace grpo::train {

struct GrpoRunOptions {
  std::string policy_dir;                           ///< the SFT policy (also the reference)
  std::string data_dir;                             ///< sft.jsonl, grpo.jsonl, test.jsonl
  std::string out_dir;                              ///< adapters + metrics.json
  std::vector<std::string> train_splits = {"grpo"}; ///< the paper trains GRPO on the 90% GRPO part
  std::string reward_config;                        ///< similarity relation JSON; default: the paper's six clusters
  GrpoOfflineOptions options;
};

struct GrpoRunResult {
  GrpoOfflineResult training;
  std::string adapters_dir;
  std::string fingerprint;  ///< of the base policy, recorded in adapter_config.json
};

/// With `options.process_group`, every rank loads the same policy and data (checked: an error on
/// every rank names what differs) and only rank 0 writes `out_dir`; the other ranks' results have
/// no adapters directory.
GrpoRunResult run_grpo_offline(const GrpoRunOptions& run, const std::function<void(const GrpoProgress&)>& on_progress = {});

}  // namespace grpo::train
