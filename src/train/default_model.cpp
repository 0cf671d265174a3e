#include "grpo/train/default_model.hpp"

#include "grpo/data/naive_bayes.hpp"
#include "grpo/data/synth.hpp"
#include "grpo/train/grpo_run.hpp"
#include "grpo/model/config.hpp"
#include "grpo/model/model_dir.hpp"
#include "grpo/train/presets.hpp"
#include "data/synth_options_json.hpp"
#include "detail/fnv1a.hpp"
#include "io/file_util.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>

namespace grpo::train {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// What the base model is, by content (its path differs between clones): FNV-1a of its files.
std::string base_model_hash(const std::string& dir) {
  if (dir.empty()) return "";
  const auto files = model::resolve_model_directory(dir);
  if (!files.tokenizer_path) throw std::runtime_error("base model " + dir + " has no spm.model");
  grpo::detail::Fnv1a hash;
  for (const auto& f : {files.config_path, files.weights_path, *files.tokenizer_path}) hash.add(io::read_text_file(f));
  return hash.hex();
}

// What the synthetic set is, by content: the same options give another set when the grammar
// changes, and a model built from the old one must not be taken for the new one's.
std::string synthetic_set_hash(const data::SynthOptions& options) {
  grpo::detail::Fnv1a hash;
  for (const auto& r : data::generate_synthetic(options).records)
    hash.add(r.id + '\n' + r.human + '\n' + r.robot + '\n' + std::to_string(r.emotion) + '\n' + r.topic + '\n' + r.style +
             '\n');
  return hash.hex();
}

json build_key(const DefaultModelOptions& o, const SftOptions& sft) {
  json key = {{"version", 2},
          {"base_model", base_model_hash(o.base_model)},
          {"synth", data::detail::synth_options_json(o.synth)},
          {"synthetic_set", synthetic_set_hash(o.synth)},
          {"preset", o.preset},
          {"grpo_steps", o.grpo_steps},
          {"sft", {{"learning_rate", sft.learning_rate}, {"epochs", sft.epochs}, {"batch_size", sft.batch_size},
                   {"weight_decay", sft.weight_decay}, {"warmup_fraction", sft.warmup_fraction},
                   {"max_grad_norm", sft.max_grad_norm}, {"seed", sft.seed}}}};
  if (sft.average_weights) key["sft"]["average_weights"] = true;  // absent when off: older builds keep their key
  return key;
}

}  // namespace

SftOptions default_model_sft_options(const DefaultModelOptions& options) {
  if (options.sft) return *options.sft;
  const Preset shape = preset(options.preset);
  return options.base_model.empty() ? shape.sft : shape.finetune;
}

DefaultModel build_default_model(const DefaultModelOptions& options,
                                 const std::function<void(const SftProgress&)>& on_progress) {
  const auto start = std::chrono::steady_clock::now();
  const fs::path out(options.out_dir);
  DefaultModel result;
  result.data_dir = (out / "data").string();
  result.policy_dir = (out / "policy").string();
  const Preset shape = preset(options.preset);
  const bool pretrained = !options.base_model.empty();
  if (pretrained) {  // the preset's options are for its shape: a base model of another is refused
    const auto base = model::load_deberta_config(model::resolve_model_directory(options.base_model).config_path);
    if (base.num_hidden_layers != shape.encoder.num_hidden_layers || base.hidden_size != shape.encoder.hidden_size)
      throw std::invalid_argument("base model " + options.base_model + " has " + std::to_string(base.num_hidden_layers) +
                                  " layers of width " + std::to_string(base.hidden_size) + ", the preset '" +
                                  options.preset + "' " + std::to_string(shape.encoder.num_hidden_layers) + " of " +
                                  std::to_string(shape.encoder.hidden_size) +
                                  ": pass a base model of that shape, or --from-scratch");
  }
  const SftOptions sft = default_model_sft_options(options);
  const json key = build_key(options, sft);
  const auto build_path = (out / "build.json").string();

  if (!options.force && fs::is_regular_file(build_path) && fs::is_regular_file(out / "policy" / "fingerprint.json")) {
    const json done = json::parse(io::read_text_file(build_path), nullptr, false);
    const json fp = json::parse(io::read_text_file((out / "policy" / "fingerprint.json").string()), nullptr, false);
    bool complete = done.is_object() && done.value("key", json()) == key && fp.is_object() &&
                    fp.value("fingerprint", std::string()) == done.value("fingerprint", std::string("?"));
    for (const char* f : {"data/sft.jsonl", "data/grpo.jsonl", "data/test.jsonl", "policy/model.safetensors"})
      complete = complete && fs::is_regular_file(out / f);
    if (options.grpo_steps > 0)
      complete = complete && fs::is_regular_file(out / "grpo" / "adapter_model.safetensors") &&
                 fs::is_regular_file(out / "grpo" / "adapter_config.json");
    if (complete) {
      result.cached = true;
      result.test_accuracy = done.value("test_accuracy", 0.0);
      result.test_macro_f1 = done.value("test_macro_f1", 0.0);
      result.naive_bayes_accuracy = done.value("naive_bayes_accuracy", 0.0);
      result.naive_bayes_macro_f1 = done.value("naive_bayes_macro_f1", 0.0);
      result.grpo_accuracy = done.value("grpo_accuracy", 0.0);
      result.grpo_macro_f1 = done.value("grpo_macro_f1", 0.0);
      result.grpo_kl = done.value("grpo_kl", 0.0);
      if (options.grpo_steps > 0) result.adapters_dir = (out / "grpo").string();
      result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      return result;
    }
  }
  if (options.synth.count < 200)
    throw std::invalid_argument("the default model needs at least 200 synthetic interactions (got " +
                                std::to_string(options.synth.count) + "): smaller sets leave the test split nearly empty");
  fs::remove(build_path);  // an interrupted rebuild is never taken for a finished one

  data::write_synthetic_dataset(result.data_dir, options.synth);
  SftRunOptions run;
  run.data_dir = result.data_dir;
  run.out_dir = result.policy_dir;
  run.preset = options.preset;
  run.base_model = options.base_model;
  run.sft = sft;
  run.train_splits = shape.train_splits;  // for a pretrained encoder too: not the paper's sft-only protocol
  run.max_length = shape.max_length;
  const auto trained = run_sft(run, on_progress);
  result.test_accuracy = trained.final_report.accuracy;
  result.test_macro_f1 = trained.final_report.macro_f1;

  if (options.grpo_steps > 0) {
    GrpoRunOptions grpo;
    grpo.policy_dir = result.policy_dir;
    grpo.data_dir = result.data_dir;
    grpo.out_dir = (out / "grpo").string();
    grpo.options.steps = options.grpo_steps;
    grpo.options.eval_every = 0;
    const auto g = run_grpo_offline(grpo);
    result.adapters_dir = grpo.out_dir;
    result.grpo_accuracy = g.training.evals.back().accuracy;
    result.grpo_macro_f1 = g.training.evals.back().macro_f1;
    result.grpo_kl = g.training.evals.back().kl_mean;
  }

  const auto labels = data_labels(result.data_dir);
  data::NaiveBayes nb;
  nb.fit(read_splits(result.data_dir, {"sft", "grpo"}, labels), labels.size());
  const auto test = read_splits(result.data_dir, {"test"}, labels);
  std::vector<int> truth;
  for (const auto& r : test) truth.push_back(r.emotion);
  const auto nb_report = data::compute_report(truth, nb.predict(test), labels);
  result.naive_bayes_accuracy = nb_report.accuracy;
  result.naive_bayes_macro_f1 = nb_report.macro_f1;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  json done = {{"key", key},
               {"test_accuracy", result.test_accuracy},
               {"test_macro_f1", result.test_macro_f1},
               {"naive_bayes_accuracy", result.naive_bayes_accuracy},
               {"naive_bayes_macro_f1", result.naive_bayes_macro_f1},
               {"grpo_accuracy", result.grpo_accuracy},
               {"grpo_macro_f1", result.grpo_macro_f1},
               {"grpo_kl", result.grpo_kl},
               {"seconds", result.seconds},
               {"fingerprint", trained.fingerprint}};
  io::write_file_atomic(build_path, done.dump(2) + "\n");
  return result;
}

}  // namespace grpo::train
