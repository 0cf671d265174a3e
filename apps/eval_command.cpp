// grpo eval: accuracy, macro-F1, per-class scores and the confusion matrix of a policy on a split,
// beside a bag-of-words naive Bayes baseline trained on the same data directory.

#include "choice_option.hpp"
#include "commands.hpp"

#include <grpo/data/naive_bayes.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/policy_io.hpp>
#include <grpo/runtime.hpp>
#include <grpo/train/sft.hpp>
#include <grpo/train/sft_run.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

namespace grpo::apps {
namespace {

struct EvalArgs {
  std::string policy_dir, adapters, data, split = "test";
  Precision precision = Precision::kFloat32;
  bool json = false, baseline = true;
  int threads = 0;
};

void run_eval(const EvalArgs& a) {
  set_num_threads(a.threads);
  auto loaded = policy::load_policy(a.policy_dir);
  if (!a.adapters.empty()) {
    policy::load_adapters(*loaded.policy, a.adapters, loaded.fingerprint);
    loaded.policy->eval();
  }
  if (a.precision == Precision::kBFloat16) {
    // The online loop's opt-in reduced precision: every frozen linear layer packed in bfloat16.
    set_matmul_kernels(MatmulKernels::kOneDnn);
    for (auto& p : loaded.policy->parameters()) p.set_requires_grad(false);  // evaluation never trains
    if (policy::pack_frozen_weights(*loaded.policy, 0, Precision::kBFloat16) == 0)
      throw std::runtime_error("--precision bfloat16: this libtorch has no oneDNN kernels to run it");
  }
  if (!std::filesystem::is_directory(a.data) && a.split != "test")
    throw std::runtime_error("--split applies to a data directory; " + a.data + " is a file");
  const bool is_dir = std::filesystem::is_directory(a.data);
  const auto records = is_dir ? train::read_splits(a.data, {a.split}, loaded.labels)
                              : data::read_dialogues(a.data, loaded.labels);
  if (records.empty()) throw std::runtime_error(a.data + ": no records to evaluate");
  const auto report = train::evaluate(*loaded.policy, loaded.tokenizer, records, loaded.labels);

  std::optional<data::ClassificationReport> nb_report;
  if (a.baseline && is_dir && a.split != "test")
    std::cerr << "note: the " << a.split << " split is training data for both the policy and the baseline\n";
  if (a.baseline && is_dir) {
    data::NaiveBayes nb;
    nb.fit(train::read_splits(a.data, {"sft", "grpo"}, loaded.labels), loaded.labels.size());
    std::vector<int> truth;
    for (const auto& r : records) truth.push_back(r.emotion);
    nb_report = data::compute_report(truth, nb.predict(records), loaded.labels);
  }
  if (a.json) {
    nlohmann::json j;
    j["policy"] = a.policy_dir;
    j["adapters"] = a.adapters;
    j["data"] = a.data;
    j["split"] = is_dir ? a.split : "file";
    j["precision"] = precision_name(a.precision);
    j["policy_report"] = nlohmann::json::parse(report.to_json());
    if (nb_report) j["naive_bayes_report"] = nlohmann::json::parse(nb_report->to_json());
    std::cout << j.dump(2) << "\n";
    return;
  }
 std::cout << "policy " << a.policy_dir << (a.adapters.empty() ? "" : " + adapters " + a.adapters) << " on " << records.size() << " records of " << a.data
            << (is_dir ? " (" + a.split + " split)" : "") << (a.precision == Precision::kFloat32 ? "" : ", " + precision_name(a.precision) + " frozen weights")
            << "\n"
            << report.to_table() << "\n";
  if (nb_report)
    std::cout << "naive Bayes baseline (bag of words, trained on sft+grpo): accuracy " << nb_report->accuracy
              << ", macro-F1 " << nb_report->macro_f1 << "\n";
}

}  // namespace

void add_eval_command(CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand("eval", "Evaluate a policy on a split (accuracy, macro-F1, per class, confusion)");
  cmd->add_option("--policy", a->policy_dir, "Policy directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--adapters", a->adapters, "Adapter directory (grpo train) to evaluate on top of the policy")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--data", a->data, "Data directory (with --split) or a JSONL/CSV file")->required()->check(CLI::ExistingPath);
  cmd->add_option("--split", a->split, "sft, grpo or test")->check(CLI::IsMember({"sft", "grpo", "test"}))->capture_default_str();
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->add_flag("!--no-baseline", a->baseline, "Skip the naive Bayes baseline");
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  add_choice_option(cmd, "--precision", a->precision, precision_names(), parse_precision, precision_name,
                    "Frozen linear layers: float32 (exact) or bfloat16 (the online loop's opt-in mode)");
  cmd->callback([a] { run_eval(*a); });
}

}  // namespace grpo::apps
