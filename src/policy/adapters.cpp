#include "grpo/policy/adapters.hpp"

#include "grpo/io/safetensors.hpp"
#include "grpo/io/tensor_io.hpp"
#include "io/file_util.hpp"
#include "detail/shape_string.hpp"
#include "train/batching.hpp"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <optional>
#include <regex>
#include <set>
#include <sstream>

namespace grpo::policy {
namespace {

using nlohmann::json;

const std::string kPeftPrefix = "base_model.model.";
const char* const kConfigFile = "adapter_config.json";
const char* const kSidecarFile = "grpo_adapter.json";  // what PEFT has no key for
const char* const kWeightsFile = "adapter_model.safetensors";

bool ends_with_component(const std::string& path, const std::string& target) {
  if (path == target) return true;
  return path.size() > target.size() && path.compare(path.size() - target.size(), target.size(), target) == 0 &&
         path[path.size() - target.size() - 1] == '.';
}

std::string head_mode_name(HeadMode mode) {
  switch (mode) {
    case HeadMode::kFullCopy: return "copy";
    case HeadMode::kLora: return "lora";
    case HeadMode::kFrozen: return "frozen";
  }
  return "copy";
}

HeadMode parse_head_mode(const std::string& s, const std::string& source) {
  if (s == "copy") return HeadMode::kFullCopy;
  if (s == "lora") return HeadMode::kLora;
  if (s == "frozen") return HeadMode::kFrozen;
  throw std::runtime_error(source + ": unknown head mode '" + s + "' (copy, lora, frozen)");
}

// PEFT's target_modules given as a string: std::regex_match on the whole name, as re.fullmatch.
std::regex target_regex(const std::string& pattern) {
  try {
    return std::regex(pattern, std::regex::ECMAScript);
  } catch (const std::regex_error& e) {
    throw std::invalid_argument("target_modules '" + pattern + "' is not a regular expression (" + e.what() + ")");
  }
}

// A LoraLinear of the encoder that `options` puts an adapter on.
bool is_target(const AdapterOptions& options, const std::regex* pattern, const std::vector<std::int64_t>& layers,
               const std::string& name, std::string* matched_target) {
  if (name.rfind("deberta.", 0) != 0) return false;  // the head has modes of its own
  if (pattern != nullptr) return std::regex_match(name, *pattern);
  const auto layer = encoder_layer_of(name);
  if (layer < 0 || !std::binary_search(layers.begin(), layers.end(), layer)) return false;
  const std::string prefix = "deberta.encoder.layer." + std::to_string(layer) + ".";
  const std::string inside = name.substr(prefix.size());
  for (const auto& target : options.targets)
    if (ends_with_component(inside, target)) {
      *matched_target = target;
      return true;
    }
  return false;
}


}  // namespace

std::vector<std::int64_t> AdapterOptions::resolved_layers(std::int64_t num_layers) const {
  std::vector<std::int64_t> out = layers;
  if (all_layers) {
    out.clear();
    for (std::int64_t i = 0; i < num_layers; ++i) out.push_back(i);
  } else if (out.empty()) {
    if (top_layers <= 0 || top_layers > num_layers)
      throw std::invalid_argument("cannot adapt the top " + std::to_string(top_layers) + " layers of a " +
                                  std::to_string(num_layers) + "-layer encoder");
    for (auto i = num_layers - top_layers; i < num_layers; ++i) out.push_back(i);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  for (auto i : out)
    if (i < 0 || i >= num_layers)
      throw std::invalid_argument("adapter layer " + std::to_string(i) + " outside the encoder's layers 0.." +
                                  std::to_string(num_layers - 1));
  return out;
}

at::Generator adapter_init_generator(std::uint64_t seed) {
  return at::make_generator<at::CPUGeneratorImpl>(train::detail::SplitMix64{seed}.next());
}

void remove_adapters(EmotionPolicyImpl& policy) {
  for (auto& [name, lin] : policy.lora_layers()) lin->remove_adapter();
  if (policy.trainable_classifier) {
    policy.unregister_module("trainable_classifier");
    policy.trainable_classifier = nullptr;
  }
  for (auto& p : policy.parameters()) p.set_requires_grad(true);
  policy.set_adapters_enabled(true);
}

namespace {

std::vector<std::string> inject_unchecked(EmotionPolicyImpl& policy, const AdapterOptions& options,
                                          const at::Generator& generator);

}  // namespace

std::vector<std::string> inject_adapters(EmotionPolicyImpl& policy, const AdapterOptions& options,
                                         const at::Generator& generator) {
  if (policy.has_adapters()) throw std::invalid_argument("the policy already has adapters");
  try {
    return inject_unchecked(policy, options, generator);
  } catch (...) {
    remove_adapters(policy);  // leave the policy as it was
    throw;
  }
}

namespace {

std::vector<std::string> inject_unchecked(EmotionPolicyImpl& policy, const AdapterOptions& options,
                                          const at::Generator& generator) {
  const auto layers = options.resolved_layers(policy.config().num_hidden_layers);
  const bool by_pattern = !options.target_pattern.empty();
  if (!by_pattern && options.targets.empty() && options.head == HeadMode::kFrozen)
    throw std::invalid_argument("adapter options select nothing to train (no targets, frozen head)");
  std::regex pattern;
  if (by_pattern) pattern = target_regex(options.target_pattern);

  for (auto& p : policy.parameters()) p.set_requires_grad(false);

  std::vector<std::string> adapted;
  std::set<std::string> matched;
  for (auto& [name, lin] : policy.lora_layers()) {
    std::string target;
    if (!is_target(options, by_pattern ? &pattern : nullptr, layers, name, &target)) continue;
    lin->add_adapter(options.lora, generator);
    adapted.push_back(name);
    matched.insert(target);
  }
  if (by_pattern && adapted.empty())
    throw std::invalid_argument("target_modules '" + options.target_pattern + "' matches no projection of the encoder");
  for (const auto& target : by_pattern ? std::vector<std::string>{} : options.targets)
    if (!matched.count(target))
      throw std::invalid_argument("adapter target '" + target + "' matches no projection of the selected layers");

  switch (options.head) {
    case HeadMode::kFullCopy: {
      auto copy = nn::LoraLinear(policy.classifier->in_features(), policy.classifier->out_features());
      {
        torch::NoGradGuard no_grad;
        copy->weight.copy_(policy.classifier->weight);
        copy->bias.copy_(policy.classifier->bias);
      }
      copy->to(policy.classifier->weight.device());
      policy.trainable_classifier = policy.register_module("trainable_classifier", copy);
      adapted.push_back("classifier (trained copy)");
      break;
    }
    case HeadMode::kLora:
      policy.classifier->add_adapter(options.lora, generator);
      adapted.push_back("classifier");
      break;
    case HeadMode::kFrozen: break;
  }
  // add_adapter freezes base weights; the LoRA matrices and the head copy are what trains.
  for (auto& [name, lin] : policy.lora_layers())
    if (lin->has_adapter()) {
      lin->lora_A->weight.set_requires_grad(true);
      lin->lora_B->weight.set_requires_grad(true);
    }
  if (policy.trainable_classifier)
    for (auto& p : policy.trainable_classifier->parameters()) p.set_requires_grad(true);
  policy.set_adapters_enabled(true);
  return adapted;
}

}  // namespace

std::int64_t first_adapted_layer(EmotionPolicyImpl& policy) {
  std::int64_t first = policy.config().num_hidden_layers;
  const std::string prefix = "deberta.encoder.layer.";
  for (auto& [name, lin] : policy.lora_layers())
    if (lin->has_adapter() && name.compare(0, prefix.size(), prefix) == 0)
      first = std::min<std::int64_t>(first, std::stoll(name.substr(prefix.size())));
  return first;
}

std::vector<torch::Tensor> adapter_parameters(EmotionPolicyImpl& policy) {
  std::vector<torch::Tensor> out;
  for (auto& p : policy.parameters())
    if (p.requires_grad()) out.push_back(p);
  return out;
}

std::map<std::string, torch::Tensor> adapter_state(EmotionPolicyImpl& policy) {
  std::map<std::string, torch::Tensor> out;
  for (auto& [name, lin] : policy.lora_layers()) {
    if (name == "trainable_classifier" || !lin->has_adapter()) continue;
    out[kPeftPrefix + name + ".lora_A.weight"] = lin->lora_A->weight;
    out[kPeftPrefix + name + ".lora_B.weight"] = lin->lora_B->weight;
  }
  if (policy.trainable_classifier) {
    out[kPeftPrefix + "classifier.weight"] = policy.trainable_classifier->weight;
    out[kPeftPrefix + "classifier.bias"] = policy.trainable_classifier->bias;
  }
  return out;
}

void save_adapters(EmotionPolicyImpl& policy, const AdapterOptions& options, const std::string& dir,
                   const std::string& base_model, const std::string& fingerprint) {
  std::filesystem::create_directories(dir);
  const std::filesystem::path d(dir);
  // PEFT's keys only: PEFT 0.6 to 0.13 pass every key to LoraConfig(...) and fail on one they do not know.
  json config;
  config["peft_type"] = "LORA";
  config["task_type"] = "SEQ_CLS";
  config["r"] = options.lora.r();
  config["lora_alpha"] = options.lora.alpha();
  config["lora_dropout"] = options.lora.dropout();
  if (options.lora.use_rslora()) config["use_rslora"] = true;  // PEFT >= 0.8 reads it; older ones scale by alpha / r
  if (!options.target_pattern.empty()) {
    if (options.head == HeadMode::kLora && !std::regex_match(std::string("classifier"), target_regex(options.target_pattern)))
      throw std::invalid_argument("a LoRA head with target pattern '" + options.target_pattern +
                                  "': PEFT would not apply it; let the pattern match 'classifier' too (add |classifier)");
    config["target_modules"] = options.target_pattern;
    config["layers_to_transform"] = nullptr;
    config["layers_pattern"] = nullptr;
  } else {
    auto targets = options.targets;
    if (options.head == HeadMode::kLora) targets.push_back("classifier");
    config["target_modules"] = targets;
    if (options.all_layers) {
      config["layers_to_transform"] = nullptr;
      config["layers_pattern"] = nullptr;
    } else {
      config["layers_to_transform"] = options.resolved_layers(policy.config().num_hidden_layers);
      config["layers_pattern"] = "layer";
    }
  }
  config["modules_to_save"] = options.head == HeadMode::kFullCopy ? json::array({"classifier"}) : json(nullptr);
  config["bias"] = "none";
  config["fan_in_fan_out"] = false;
  config["inference_mode"] = true;
  config["base_model_name_or_path"] = base_model;
  const json sidecar = {{"format_version", 1}, {"head_mode", head_mode_name(options.head)}, {"fingerprint", fingerprint}};
  io::save_tensors((d / kWeightsFile).string(), adapter_state(policy));
  io::write_file_atomic((d / kSidecarFile).string(), sidecar.dump(2) + "\n");
  io::write_file_atomic((d / kConfigFile).string(), config.dump(2) + "\n");
}

namespace {

// Whether the directory's weights hold a head copy. PEFT's sequence classification (task_type
// SEQ_CLS) always trains and saves `classifier`; a directory whose weights lack it keeps the
// policy's head, as PEFT then does (its copy equals the original). Weights that are missing or a
// pickle count as holding it: loading them fails with its own message.
bool weights_hold_head(const std::string& dir) {
  const auto path = (std::filesystem::path(dir) / kWeightsFile).string();
  if (!std::filesystem::exists(path)) return true;
  return io::SafetensorsFile::open(path).find(kPeftPrefix + "classifier.weight") != nullptr;
}

bool json_truthy(const json& j) {
  return !(j.is_null() || (j.is_boolean() && !j.get<bool>()) || (j.is_object() && j.empty()) ||
           (j.is_array() && j.empty()) || (j.is_string() && j.get<std::string>().empty()));
}

// grpo's own fields: grpo_adapter.json, or (directories written before it) grpo_* keys of the config.
struct OwnFields {
  std::optional<HeadMode> head;
  std::string fingerprint;
};

OwnFields read_own_fields(const std::string& dir, const json& config, const std::string& config_path) {
  const auto sidecar_path = (std::filesystem::path(dir) / kSidecarFile).string();
  json own = json::object();
  std::string source = config_path;
  if (std::filesystem::exists(sidecar_path)) {
    source = sidecar_path;
    own = json::parse(io::read_text_file(sidecar_path), nullptr, false);
    if (own.is_discarded() || !own.is_object()) throw std::runtime_error(source + ": not a valid JSON object");
    if (own.value("format_version", json(0)) != json(1))
      throw std::runtime_error(source + ": unsupported format_version " + own.value("format_version", json(0)).dump());
  } else {
    if (config.contains("grpo_head_mode")) own["head_mode"] = config["grpo_head_mode"];
    if (config.contains("grpo_fingerprint")) own["fingerprint"] = config["grpo_fingerprint"];
  }
  OwnFields out;
  try {
    if (own.contains("head_mode")) out.head = parse_head_mode(own["head_mode"].get<std::string>(), source);
    out.fingerprint = own.value("fingerprint", std::string());
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(source + ": " + e.what());
  }
  return out;
}

AdapterOptions read_config(const std::string& dir) {
  const auto path = (std::filesystem::path(dir) / kConfigFile).string();
  const json j = json::parse(io::read_text_file(path), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error(path + ": not a valid JSON object");
  const auto own = read_own_fields(dir, j, path);
  auto need = [&](const char* key) -> const json& {
    if (!j.contains(key)) throw std::runtime_error("missing key '" + std::string(key) + "'");
    return j.at(key);
  };
  auto unsupported = [&](const std::string& what) {
    throw std::runtime_error(what + " is not supported (it would change the adapter's arithmetic)");
  };

  try {
    if (need("peft_type").get<std::string>() != "LORA")
      throw std::runtime_error("peft_type is " + j.at("peft_type").dump() + ", only LORA is supported");
    if (j.value("fan_in_fan_out", false)) unsupported("fan_in_fan_out: true");
    if (j.contains("bias") && j["bias"] != "none") unsupported("bias " + j["bias"].dump());
    for (const char* key : {"rank_pattern", "alpha_pattern"})
      if (j.contains(key) && json_truthy(j[key])) unsupported(std::string(key) + " " + j[key].dump());
    if (j.value("use_dora", false)) unsupported("use_dora: true");
    if (j.contains("layer_replication") && json_truthy(j["layer_replication"])) unsupported("layer_replication");

    AdapterOptions o;
    o.lora = nn::LoraOptions(need("r").get<std::int64_t>())
                 .alpha(need("lora_alpha").get<double>())
                 .dropout(j.value("lora_dropout", 0.0))
                 .use_rslora(j.value("use_rslora", false));
    o.targets.clear();
    bool head_lora = false;
    const auto& targets = need("target_modules");
    if (targets.is_string()) {  // a regular expression over whole module names; no layer filter
      o.target_pattern = targets.get<std::string>();
      o.all_layers = true;
      head_lora = std::regex_match(std::string("classifier"), target_regex(o.target_pattern));
    } else if (targets.is_array()) {
      for (const auto& t : targets) {
        const auto s = t.get<std::string>();
        if (s == "classifier") head_lora = true;
        else o.targets.push_back(s);
      }
      const json layers = j.value("layers_to_transform", json(nullptr));
      if (layers.is_null()) o.all_layers = true;  // PEFT: every layer
      else if (layers.is_number_integer()) o.layers = {layers.get<std::int64_t>()};
      else o.layers = layers.get<std::vector<std::int64_t>>();
      if (!o.all_layers && o.layers.empty()) throw std::runtime_error("layers_to_transform is an empty list");
      const json pattern = j.value("layers_pattern", json(nullptr));
      const bool pattern_ok = pattern.is_null() || pattern == "layer" || pattern == json::array({"layer"});
      if (!o.all_layers && !pattern_ok)
        throw std::runtime_error("layers_pattern " + pattern.dump() + " names no layer list of this policy (only \"layer\")");
    } else {
      throw std::runtime_error("target_modules is " + targets.dump() + ", expected a list of names or a regular expression");
    }
    const json to_save = j.value("modules_to_save", json(nullptr));
    if (!to_save.is_null() && !to_save.is_array()) throw std::runtime_error("modules_to_save is " + to_save.dump());
    for (const auto& m : to_save.is_array() ? to_save : json::array())
      if (m != "classifier" && m != "score")
        throw std::runtime_error("modules_to_save names '" + m.get<std::string>() + "'; only the head (classifier) can be saved");
    const bool copy = to_save.is_array() && std::find(to_save.begin(), to_save.end(), "classifier") != to_save.end();
    const bool seq_cls = j.value("task_type", json(nullptr)) == "SEQ_CLS";
    if (own.head) {
      o.head = *own.head;
    } else if (copy) {
      o.head = HeadMode::kFullCopy;
    } else if (head_lora) {
      o.head = HeadMode::kLora;
    } else if (seq_cls) {
      o.head = weights_hold_head(dir) ? HeadMode::kFullCopy : HeadMode::kFrozen;
    } else {
      o.head = HeadMode::kFrozen;
    }
    o.fingerprint = own.fingerprint;
    return o;
  } catch (const std::exception& e) {  // what is wrong, after the file it is in
    throw std::runtime_error(path + ": " + e.what());
  }
}

}  // namespace

AdapterOptions read_adapter_config(const std::string& dir) { return read_config(dir); }

AdapterOptions load_adapters(EmotionPolicyImpl& policy, const std::string& dir, const std::string& expected_fingerprint) {
  if (policy.has_adapters()) throw std::invalid_argument("load_adapters: the policy already has adapters");
  const auto options = read_config(dir);
  const auto config_path = (std::filesystem::path(dir) / kConfigFile).string();
  const auto& stored = options.fingerprint;
  if (!expected_fingerprint.empty() && !stored.empty() && stored != expected_fingerprint)
    throw std::runtime_error(config_path + ": these adapters were made for another policy (fingerprint " + stored +
                             ", this policy is " + expected_fingerprint + ")");

  const auto weights_path = (std::filesystem::path(dir) / kWeightsFile).string();
  const auto pickle_path = (std::filesystem::path(dir) / "adapter_model.bin").string();
  if (!std::filesystem::exists(weights_path) && std::filesystem::exists(pickle_path))
    throw std::runtime_error(pickle_path + " is a PyTorch pickle (PEFT's format before 0.7), which grpo does not read; " +
                             "convert it once with: python3 -c \"import torch, safetensors.torch as st; st.save_file({k: v.contiguous() " +
                             "for k, v in torch.load('" + pickle_path + "', map_location='cpu').items()}, '" + weights_path + "')\"");
  const auto file = io::SafetensorsFile::open(weights_path);
  try {
    inject_adapters(policy, options);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(config_path + ": " + e.what());
  }
  try {
    auto expected = adapter_state(policy);
    torch::NoGradGuard no_grad;
    for (auto& [key, param] : expected) {
      const auto* info = file.find(key);
      if (info == nullptr) throw std::runtime_error(weights_path + ": missing adapter tensor '" + key + "'");
      if (at::IntArrayRef(info->shape) != param.sizes())
        throw std::runtime_error(weights_path + ": adapter tensor '" + key + "' has shape " + detail::shape_string(info->shape) +
                                 ", the policy expects " + detail::shape_string(param.sizes()) + " (adapters made for another base?)");
      io::copy_tensor_into(file, *info, param);
      if (param.is_floating_point() && !at::isfinite(param).all().item<bool>())
        throw std::runtime_error(weights_path + ": adapter tensor '" + key + "' holds NaN or infinite values");
    }
    for (const auto& t : file.tensors())
      if (!expected.count(t.name))
        throw std::runtime_error(weights_path + ": tensor '" + t.name + "' belongs to no adapter of this policy");
  } catch (...) {
    remove_adapters(policy);  // a failed load leaves the policy as it was
    throw;
  }
  return options;
}

}  // namespace grpo::policy
