#include "grpo/train/sft_run.hpp"

#include "grpo/io/safetensors.hpp"
#include "grpo/model/model_dir.hpp"
#include "grpo/policy/policy_io.hpp"
#include "grpo/train/presets.hpp"
#include "io/file_util.hpp"
#include "train/run_metrics.hpp"
#include "train/scratch_tokenizer.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <unistd.h>

namespace grpo::train {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json epoch_json(const EpochStats& e) {
  json j = {{"epoch", e.epoch}, {"train_loss", e.train_loss}, {"seconds", e.seconds},
            {"examples_per_second", e.examples_per_second}};
  if (e.eval) j["eval"] = json::parse(e.eval->to_json());
  return j;
}

// A rank's copy of rank 0's tokenizer, in a temporary file of its own (removed with the object):
// ranks on one host must not share a path, and only rank 0 writes the output directory.
class ReceivedTokenizer {
 public:
  ReceivedTokenizer(const std::string& bytes, int rank)
      : path_((fs::temp_directory_path() /
               ("grpo-rank" + std::to_string(rank) + "-" + std::to_string(::getpid()) + "-spm.model"))
                  .string()) {
    io::write_file_atomic(path_, bytes);
  }
  ~ReceivedTokenizer() {
    std::error_code ec;
    fs::remove(path_, ec);
  }
  ReceivedTokenizer(const ReceivedTokenizer&) = delete;
  ReceivedTokenizer& operator=(const ReceivedTokenizer&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace

data::LabelSet data_labels(const std::string& data_dir, const std::string& labels_path) {
  if (!labels_path.empty()) return data::LabelSet::load(labels_path);
  const auto p = fs::path(data_dir) / "labels.json";
  return fs::is_regular_file(p) ? data::LabelSet::load(p.string()) : data::LabelSet::paper_default();
}

std::vector<data::DialogueRecord> read_splits(const std::string& data_dir, const std::vector<std::string>& splits,
                                              const data::LabelSet& labels) {
  std::vector<data::DialogueRecord> out;
  for (const auto& split : splits) {
    if (split != "sft" && split != "grpo" && split != "test")
      throw std::invalid_argument("unknown split '" + split + "' (sft, grpo, test)");
    const auto path = (fs::path(data_dir) / (split + ".jsonl")).string();
    if (!fs::is_regular_file(path))
      throw std::runtime_error("data directory " + data_dir + " has no " + split + ".jsonl (make one with grpo synth)");
    auto records = data::read_dialogues(path, labels);
    out.insert(out.end(), std::make_move_iterator(records.begin()), std::make_move_iterator(records.end()));
  }
  return out;
}

SftRunResult run_sft(const SftRunOptions& options, const std::function<void(const SftProgress&)>& on_progress) {
  const auto start = std::chrono::steady_clock::now();
  const bool pretrained = !options.base_model.empty();
  const auto labels = data_labels(options.data_dir, options.labels_path);
  const Preset p = preset(pretrained ? "tiny" : options.preset);  // validates the name
  const auto splits = !options.train_splits.empty() ? options.train_splits
                      : pretrained                  ? std::vector<std::string>{"sft"}
                                                    : p.train_splits;
  const SftOptions sft = options.sft ? *options.sft : (pretrained ? pretrained_sft_options() : p.sft);
  const std::int64_t max_length = options.max_length ? *options.max_length : (pretrained ? 128 : p.max_length);

  for (const auto& split : splits)
    if (split != "sft" && split != "grpo")
      throw std::invalid_argument("cannot train on the '" + split + "' split (sft, grpo): the test split is held out");
  const auto train = read_splits(options.data_dir, splits, labels);
  const auto test = read_splits(options.data_dir, {"test"}, labels);
  if (train.empty()) throw std::runtime_error("data directory " + options.data_dir + ": the training splits are empty");
  if (test.empty())
    throw std::runtime_error("data directory " + options.data_dir + ": the test split is empty (generate more records)");
  ProcessGroup* group = options.process_group;
  const bool writer = group == nullptr || group->is_main();  // only rank 0 touches out_dir
  if (writer) fs::create_directories(options.out_dir);
  const fs::path out(options.out_dir);

  // Tokenizer and encoder: the base model's, or a tokenizer trained on the training texts (its
  // files are temporary: the policy directory gets spm.model).
  std::optional<detail::ScratchTokenizer> scratch;
  std::optional<ReceivedTokenizer> received;
  std::string spm_path;
  policy::EmotionPolicy policy{nullptr};
  if (pretrained) {
    const auto files = model::resolve_model_directory(options.base_model);
    if (!files.tokenizer_path) throw std::runtime_error("base model " + options.base_model + " has no spm.model");
    spm_path = *files.tokenizer_path;
    const auto config = model::load_deberta_config(files.config_path);
    policy = policy::EmotionPolicy(config, static_cast<std::int64_t>(labels.size()), options.head_dropout);
    policy::init_weights(*policy, options.seed);  // the head; the encoder is overwritten below
    model::load_encoder_weights(*policy->deberta, io::SafetensorsFile::open(files.weights_path));
  } else {
    std::vector<std::string> texts;
    texts.reserve(train.size());
    for (const auto& r : train) texts.push_back(data::format_text(r));
    if (writer) spm_path = scratch.emplace(texts, out, static_cast<int>(p.tokenizer_vocab)).model_path();
    if (group != nullptr) {
      // One tokenizer for every rank: rank 0's, its bytes broadcast.
      const auto bytes = group->broadcast_bytes(writer ? io::read_text_file(spm_path) : std::string());
      if (!writer) spm_path = received.emplace(bytes, group->rank()).path();
    }
    auto config = p.encoder;
    config.vocab_size = text::DebertaTokenizer::load(spm_path).vocab_size();
    policy = policy::EmotionPolicy(config, static_cast<std::int64_t>(labels.size()), options.head_dropout);
    policy::init_weights(*policy, options.seed);
  }
  text::DebertaTokenizerOptions topts;
  topts.max_length = max_length;
  const auto tokenizer = text::DebertaTokenizer::load(spm_path, topts);

  SftRunResult result;
  result.train_examples = train.size();
  result.test_examples = test.size();
  for (const auto& t : policy->parameters()) result.parameters += t.numel();
  auto sft_ranked = sft;
  sft_ranked.process_group = group;
  result.epochs = train_sft(*policy, tokenizer, train, &test, labels, sft_ranked, on_progress);
  result.final_report = *result.epochs.back().eval;  // the test split is never empty here
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!writer) return result;

  result.fingerprint = policy::save_policy(*policy, spm_path, labels, max_length, options.out_dir);
  result.policy_dir = options.out_dir;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  json metrics;
  metrics["source"] = pretrained ? "base_model:" + options.base_model : "preset:" + options.preset;
  metrics["data_dir"] = options.data_dir;
  metrics["train_splits"] = splits;
  metrics["train_examples"] = result.train_examples;
  metrics["test_examples"] = result.test_examples;
  metrics["parameters"] = result.parameters;
  detail::add_ranks(metrics, group);
  metrics["options"] = {{"learning_rate", sft.learning_rate}, {"epochs", sft.epochs}, {"batch_size", sft.batch_size},
                        {"weight_decay", sft.weight_decay},     {"warmup_fraction", sft.warmup_fraction},
                        {"max_grad_norm", sft.max_grad_norm},   {"seed", sft.seed},
                        {"average_weights", sft.average_weights},
                        {"max_length", max_length},             {"head_dropout", options.head_dropout}};
  metrics["epochs"] = json::array();
  for (const auto& e : result.epochs) metrics["epochs"].push_back(epoch_json(e));
  metrics["test"] = json::parse(result.final_report.to_json());
  metrics["seconds"] = result.seconds;
  metrics["fingerprint"] = result.fingerprint;
  io::write_file_atomic((out / "metrics.json").string(), metrics.dump(2) + "\n");
  return result;
}

}  // namespace grpo::train
