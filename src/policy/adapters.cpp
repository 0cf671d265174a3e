#include "grpo/policy/adapters.hpp"

#include "grpo/io/safetensors.hpp"
#include "grpo/io/tensor_io.hpp"
#include "io/file_util.hpp"
#include "detail/shape_string.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <set>
#include <sstream>

namespace grpo::policy {
namespace {

using nlohmann::json;

const std::string kPeftPrefix = "base_model.model.";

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
  throw std::runtime_error(source + ": unknown grpo_head_mode '" + s + "' (copy, lora, frozen)");
}


}  // namespace

std::vector<std::int64_t> AdapterOptions::resolved_layers(std::int64_t num_layers) const {
  std::vector<std::int64_t> out = layers;
  if (out.empty()) {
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

std::vector<std::string> inject_unchecked(EmotionPolicyImpl& policy, const AdapterOptions& options);

}  // namespace

std::vector<std::string> inject_adapters(EmotionPolicyImpl& policy, const AdapterOptions& options) {
  if (policy.has_adapters()) throw std::invalid_argument("the policy already has adapters");
  try {
    return inject_unchecked(policy, options);
  } catch (...) {
    remove_adapters(policy);  // leave the policy as it was
    throw;
  }
}

namespace {

std::vector<std::string> inject_unchecked(EmotionPolicyImpl& policy, const AdapterOptions& options) {
  const auto layers = options.resolved_layers(policy.config().num_hidden_layers);
  if (options.targets.empty() && options.head == HeadMode::kFrozen)
    throw std::invalid_argument("adapter options select nothing to train (no targets, frozen head)");

  for (auto& p : policy.parameters()) p.set_requires_grad(false);

  std::vector<std::string> adapted;
  std::set<std::string> matched;
  auto all = policy.lora_layers();
  for (auto i : layers) {
    const std::string prefix = "deberta.encoder.layer." + std::to_string(i) + ".";
    for (auto& [name, lin] : all) {
      if (name.compare(0, prefix.size(), prefix) != 0) continue;
      const std::string inside = name.substr(prefix.size());
      for (const auto& target : options.targets) {
        if (!ends_with_component(inside, target)) continue;
        lin->add_adapter(options.lora);
        adapted.push_back(name);
        matched.insert(target);
        break;
      }
    }
  }
  for (const auto& target : options.targets)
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
      policy.classifier->add_adapter(options.lora);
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
  json config;
  config["peft_type"] = "LORA";
  config["task_type"] = "SEQ_CLS";
  config["r"] = options.lora.r();
  config["lora_alpha"] = options.lora.alpha();
  config["lora_dropout"] = options.lora.dropout();
  config["use_rslora"] = options.lora.use_rslora();
  auto targets = options.targets;
  if (options.head == HeadMode::kLora) targets.push_back("classifier");
  config["target_modules"] = targets;
  config["layers_to_transform"] = options.resolved_layers(policy.config().num_hidden_layers);
  config["layers_pattern"] = "layer";
  config["modules_to_save"] = options.head == HeadMode::kFullCopy ? json::array({"classifier"}) : json(nullptr);
  config["bias"] = "none";
  config["fan_in_fan_out"] = false;
  config["inference_mode"] = true;
  config["base_model_name_or_path"] = base_model;
  config["grpo_head_mode"] = head_mode_name(options.head);
  config["grpo_fingerprint"] = fingerprint;
  config["grpo_format_version"] = 1;
  io::save_tensors((std::filesystem::path(dir) / "adapter_model.safetensors").string(), adapter_state(policy));
  io::write_file_atomic((std::filesystem::path(dir) / "adapter_config.json").string(), config.dump(2) + "\n");
}

AdapterOptions read_adapter_config(const std::string& dir) {
  const auto path = (std::filesystem::path(dir) / "adapter_config.json").string();
  const json j = json::parse(io::read_text_file(path), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error(path + ": not a valid JSON object");
  auto need = [&](const char* key) -> const json& {
    if (!j.contains(key)) throw std::runtime_error(path + ": missing key '" + std::string(key) + "'");
    return j.at(key);
  };
  try {
    if (need("peft_type").get<std::string>() != "LORA")
      throw std::runtime_error("peft_type is " + j.at("peft_type").dump() + ", only LORA is supported");
    AdapterOptions o;
    o.lora = nn::LoraOptions(need("r").get<std::int64_t>())
                 .alpha(need("lora_alpha").get<double>())
                 .dropout(j.value("lora_dropout", 0.0))
                 .use_rslora(j.value("use_rslora", false));
    o.targets.clear();
    bool head_lora = false;
    for (const auto& t : need("target_modules")) {
      const auto s = t.get<std::string>();
      if (s == "classifier") head_lora = true;
      else o.targets.push_back(s);
    }
    if (j.contains("layers_to_transform") && !j["layers_to_transform"].is_null())
      o.layers = j["layers_to_transform"].get<std::vector<std::int64_t>>();
    const bool copy = j.contains("modules_to_save") && j["modules_to_save"].is_array() &&
                      std::find(j["modules_to_save"].begin(), j["modules_to_save"].end(), "classifier") !=
                          j["modules_to_save"].end();
    o.head = j.contains("grpo_head_mode") ? parse_head_mode(j["grpo_head_mode"].get<std::string>(), path)
             : copy                       ? HeadMode::kFullCopy
             : head_lora                  ? HeadMode::kLora
                                          : HeadMode::kFrozen;
    o.fingerprint = j.value("grpo_fingerprint", std::string());
    return o;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

AdapterOptions load_adapters(EmotionPolicyImpl& policy, const std::string& dir, const std::string& expected_fingerprint) {
  if (policy.has_adapters()) throw std::invalid_argument("load_adapters: the policy already has adapters");
  const auto options = read_adapter_config(dir);
  const auto config_path = (std::filesystem::path(dir) / "adapter_config.json").string();
  const auto& stored = options.fingerprint;
  if (!expected_fingerprint.empty() && !stored.empty() && stored != expected_fingerprint)
    throw std::runtime_error(config_path + ": these adapters were made for another policy (fingerprint " + stored +
                             ", this policy is " + expected_fingerprint + ")");

  const auto weights_path = (std::filesystem::path(dir) / "adapter_model.safetensors").string();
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
