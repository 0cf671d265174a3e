#include "grpo/policy/policy_io.hpp"

#include "grpo/io/safetensors.hpp"
#include "grpo/io/tensor_io.hpp"
#include "grpo/model/config.hpp"
#include "grpo/runtime.hpp"
#include "io/file_util.hpp"
#include "detail/fnv1a.hpp"
#include "detail/shape_string.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <sstream>

namespace grpo::policy {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

bool is_adapter_param(const std::string& name) {
  return name.find("lora_A.") != std::string::npos || name.find("lora_B.") != std::string::npos ||
         name.compare(0, 21, "trainable_classifier.") == 0;
}

}  // namespace

namespace {
constexpr const char* kWordEmbeddings = "deberta.embeddings.word_embeddings.weight";

// `file`: where a 16-bit word-embedding table's sampled values are read at their stored precision.
std::string fingerprint_of(EmotionPolicyImpl& policy, const io::SafetensorsFile* file) {
  detail::Fnv1a f;
  f.add(policy.config().to_json());
  f.add(std::to_string(policy.num_classes()));
  for (const auto& item : policy.named_parameters()) {
    const auto& name = item.key();
    if (is_adapter_param(name)) continue;
    f.add(name);
    f.add(detail::shape_string(item.value().sizes()));
    at::Tensor flat;
    const auto* info = file != nullptr && name == kWordEmbeddings && item.value().scalar_type() != at::kFloat
                           ? file->find(name) : nullptr;
    const bool sampled = name.compare(0, 11, "classifier.") != 0 && item.value().numel() > 256;
    if (info != nullptr) {
      // The file's values, one at a time with its page let go at once: a page cache may hold a
      // freshly written file in large folios, which a read maps whole, and 256 reads spread over a
      // 393 MB table would otherwise map most of it.
      const auto type = io::to_scalar_type(info->dtype, name);
      const auto elem = static_cast<std::size_t>(c10::elementSize(type));
      const auto n = info->numel();
      const std::int64_t count = sampled ? 256 : n, stride = sampled ? n / 256 : 1;
      flat = at::empty({count}, at::kFloat);
      for (std::int64_t i = 0; i < count; ++i) {
        const auto offset = static_cast<std::size_t>(i * stride) * elem;
        flat[i] = at::from_blob(const_cast<std::uint8_t*>(file->data(*info) + offset), {1}, at::TensorOptions().dtype(type))
                      .to(at::kFloat)[0];
        constexpr std::size_t window = std::size_t{2} << 20;  // the largest folio a read maps
        const auto from = offset > window ? offset - window : 0;
        file->release(*info, from, 2 * window);
      }
    } else {
      flat = item.value().detach().to(at::kCPU).contiguous().view(-1);
      if (sampled) {
        const auto stride = flat.numel() / 256;
        flat = flat.slice(0, 0, stride * 256, stride);
      }
      flat = flat.to(at::kFloat).contiguous();
    }
    f.add(flat.data_ptr<float>(), static_cast<std::size_t>(flat.numel()) * sizeof(float));
  }
  return f.hex();
}
}  // namespace

std::string policy_fingerprint(EmotionPolicyImpl& policy) { return fingerprint_of(policy, nullptr); }

std::string save_policy(EmotionPolicyImpl& policy, const std::string& spm_model_path, const data::LabelSet& labels,
                 std::int64_t max_length, const std::string& dir) {
  if (static_cast<std::int64_t>(labels.size()) != policy.num_classes())
    throw std::invalid_argument("the label set has " + std::to_string(labels.size()) + " classes, the policy " +
                                std::to_string(policy.num_classes()));
  fs::create_directories(dir);
  const fs::path d(dir);

  io::TensorMap tensors;
  for (const auto& item : policy.named_parameters())
    if (!is_adapter_param(item.key())) tensors.emplace(item.key(), item.value());
  io::save_tensors((d / "model.safetensors").string(), tensors);

  json config = json::parse(policy.config().to_json());
  // What the checkpoint is (model/config.hpp): DebertaV2Model.from_pretrained still reads its encoder.
  config["model_type"] = model::kPolicyModelType;
  config["architectures"] = {"GrpoEmotionPolicy"};
  config["num_labels"] = policy.num_classes();
  json id2label = json::object(), label2id = json::object();
  for (std::size_t i = 0; i < labels.size(); ++i) {
    id2label[std::to_string(i)] = labels.name(i);
    label2id[labels.name(i)] = i;
  }
  config["id2label"] = id2label;
  config["label2id"] = label2id;
  config["grpo"] = {{"format_version", 1},
                    {"head", "masked mean pooling, dropout, linear"},
                    {"head_dropout", policy.head_dropout()},
                    {"max_length", max_length}};
  io::write_file_atomic((d / "config.json").string(), config.dump(2) + "\n");
  labels.save((d / "labels.json").string());
  if (fs::absolute(spm_model_path) != fs::absolute(d / "spm.model"))
    io::write_file_atomic((d / "spm.model").string(), io::read_text_file(spm_model_path));
  auto fingerprint = policy_fingerprint(policy);
  io::write_file_atomic((d / "fingerprint.json").string(), json{{"fingerprint", fingerprint}}.dump(2) + "\n");
  return fingerprint;
}

LoadedPolicy load_policy(const std::string& dir, const std::string& device) {
  LoadOptions options;
  options.device = device;
  return load_policy(dir, options);
}

LoadedPolicy load_policy(const std::string& dir, const LoadOptions& options) {
  const auto& device = options.device;
  check_device(device);
  const fs::path d(dir);
  for (const char* f : {"config.json", "model.safetensors", "spm.model", "labels.json"})
    if (!fs::is_regular_file(d / f)) throw std::runtime_error("policy directory " + dir + " has no " + f);

  const auto config_path = (d / "config.json").string();
  const auto config_text = io::read_text_file(config_path);
  const auto encoder_config = model::parse_deberta_config(config_text, config_path);
  const json j = json::parse(config_text);
  if (!j.contains("grpo") || !j["grpo"].is_object())
    throw std::runtime_error(config_path + ": not a grpo policy (no \"grpo\" object); for a bare encoder use grpo::Encoder");
  const auto& g = j["grpo"];
  auto labels = data::LabelSet::load((d / "labels.json").string());
  std::int64_t max_length = 128, num_labels = 0;
  double head_dropout = 0.3;
  try {  // a wrongly typed key is an error that names the file
    if (g.value("format_version", 0) != 1)
      throw std::runtime_error("unsupported grpo format_version " + g.value("format_version", json(0)).dump());
    max_length = g.value("max_length", max_length);
    head_dropout = g.value("head_dropout", head_dropout);
    num_labels = j.value("num_labels", static_cast<std::int64_t>(labels.size()));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(config_path + ": " + e.what());
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(config_path + ": " + e.what());
  }
  if (num_labels != static_cast<std::int64_t>(labels.size()))
    throw std::runtime_error(config_path + ": num_labels " + std::to_string(num_labels) + " but labels.json has " +
                             std::to_string(labels.size()) + " classes");
  EmotionPolicy policy{nullptr};
  {
    nn::SkipInitGuard loaded_next;  // every parameter is read from the file below, strictly
    policy = EmotionPolicy(encoder_config, num_labels, head_dropout);
  }
  if (options.float16_word_embeddings) {
    torch::NoGradGuard no_grad;
    auto& words = policy->deberta->embeddings->word_embeddings->weight;
    words.set_data(at::empty(words.sizes(), words.options().dtype(at::kHalf)));
  }

  const auto weights_path = (d / "model.safetensors").string();
  const auto file = io::SafetensorsFile::open(weights_path);
  {
    torch::NoGradGuard no_grad;
    std::vector<std::string> missing;
    std::size_t used = 0;
    for (auto& item : policy->named_parameters()) {
      const auto* info = file.find(item.key());
      if (info == nullptr) {
        missing.push_back(item.key());
        continue;
      }
      if (at::IntArrayRef(info->shape) != item.value().sizes())
        throw std::runtime_error(weights_path + ": tensor '" + item.key() + "' has shape " + detail::shape_string(info->shape) +
                                 ", the policy expects " + detail::shape_string(item.value().sizes()));
      io::copy_tensor_into(file, *info, item.value());
      ++used;
    }
    if (!missing.empty())
      throw std::runtime_error(weights_path + ": missing " + std::to_string(missing.size()) + " tensor(s), first '" +
                               missing.front() + "'");
    if (used != file.tensors().size()) {
      const auto names = policy->named_parameters();
      std::string first;
      for (const auto& t : file.tensors())
        if (!names.contains(t.name)) {
          first = t.name;
          break;
        }
      throw std::runtime_error(weights_path + ": holds " + std::to_string(file.tensors().size() - used) +
                               " tensor(s) that belong to no policy parameter, first '" + first + "'");
    }
  }
  text::DebertaTokenizerOptions topts;
  topts.max_length = max_length;
  auto tokenizer = text::DebertaTokenizer::load((d / "spm.model").string(), topts);
  if (tokenizer.vocab_size() > encoder_config.vocab_size)
    throw std::runtime_error("policy directory " + dir + ": spm.model has " + std::to_string(tokenizer.vocab_size()) +
                             " tokens but the encoder's vocabulary is " + std::to_string(encoder_config.vocab_size));
  policy->eval();
  policy->to(c10::Device(device));
  auto fingerprint = fingerprint_of(*policy, &file);
  if (fs::is_regular_file(d / "fingerprint.json")) {
    const auto fp_path = (d / "fingerprint.json").string();
    const auto fp = json::parse(io::read_text_file(fp_path), nullptr, false);
    if (!fp.is_object() || !fp.contains("fingerprint") || !fp["fingerprint"].is_string())
      throw std::runtime_error(fp_path + ": not a fingerprint file ({\"fingerprint\": \"...\"})");
    if (fp.value("fingerprint", std::string()) != fingerprint)
      throw std::runtime_error("policy directory " + dir + ": fingerprint.json does not match the weights (" +
                               fp.value("fingerprint", std::string()) + " vs " + fingerprint + ")");
  }
  return LoadedPolicy{policy, std::move(tokenizer), std::move(labels), dir, std::move(fingerprint), max_length};
}

}  // namespace grpo::policy
