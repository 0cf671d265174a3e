#pragma once
/// \file
/// LoRA adapters on an EmotionPolicy, and their files in PEFT's layout (torch-level).
///
/// On disk (a directory), as PEFT writes it so that Python users can load our adapters:
///
///     adapter_config.json        {"peft_type": "LORA", "task_type": "SEQ_CLS", "r": 8, "lora_alpha": 8,
///                                 "lora_dropout": 0.0, "target_modules": [...], "layers_to_transform": [10, 11],
///                                 "layers_pattern": "layer", "modules_to_save": ["classifier"],
///                                 "bias": "none", "base_model_name_or_path": "..."}   (PEFT's keys only:
///                                 PEFT 0.6-0.13 refuse a key they do not know; "use_rslora" only when true)
///     adapter_model.safetensors  base_model.model.deberta.encoder.layer.11.attention.self.query_proj.lora_A.weight
///                                base_model.model.deberta.encoder.layer.11.attention.self.query_proj.lora_B.weight
///                                base_model.model.classifier.weight / .bias         (the head copy)
///     grpo_adapter.json          {"format_version": 1, "head_mode": "copy", "fingerprint": "..."}: what PEFT has
///                                no key for (older directories kept these as grpo_* keys of adapter_config.json,
///                                and are still read)
///
/// Reading follows PEFT's own rules, so that directories PEFT wrote load as PEFT applies them:
/// target_modules as a list matches module-name suffixes, as a string is a regular expression matched
/// against the whole module name (layers_to_transform then not consulted); layers_to_transform null
/// means every layer; task_type SEQ_CLS carries a trained copy of `classifier` even when
/// modules_to_save is null. adapter_model.bin (a PyTorch pickle, PEFT's default before 0.7) is refused
/// with the command that converts it. Settings that would change the arithmetic and are not implemented
/// (fan_in_fan_out, bias other than "none", rank_pattern/alpha_pattern, DoRA) are refused.
///
/// Example:
///
///     grpo::policy::AdapterOptions options;                 // top 2 layers, q/k/v/attention.output.dense, r = 8
///     grpo::policy::inject_adapters(*policy, options);      // only adapter and head-copy parameters train
///     grpo::policy::save_adapters(*policy, options, "run/adapters", "policies/sft");
///     grpo::policy::load_adapters(*other_policy, "run/adapters");   // same base required

#include "grpo/nn/lora.hpp"
#include "grpo/policy/emotion_policy.hpp"

#include <map>
#include <string>
#include <vector>

namespace grpo::policy {

/// How the head is trained alongside the LoRA adapters.
enum class HeadMode {
  kFullCopy,  ///< a trained copy of the head, the original kept frozen (PEFT modules_to_save; the default)
  kLora,      ///< a LoRA branch on the head
  kFrozen,    ///< the head stays as it is
};

/// Where adapters go.
struct AdapterOptions {
  nn::LoraOptions lora{8};          ///< rank, alpha, dropout, rsLoRA
  std::vector<std::int64_t> layers; ///< encoder layer indices; empty = the top `top_layers`
  std::int64_t top_layers = 2;      ///< the paper: the top two encoder layers
  bool all_layers = false;          ///< every encoder layer (PEFT's layers_to_transform: null); overrides both above
  /// Projections, matched as suffixes of the module path inside a layer (PEFT's rule).
  std::vector<std::string> targets = {"query_proj", "key_proj", "value_proj", "attention.output.dense"};
  /// When set, replaces `targets` and the layer choice: an ECMAScript regular expression that must
  /// match a module's whole dotted name ("deberta.encoder.layer.2.attention.self.query_proj"), as PEFT
  /// reads target_modules given as a string.
  std::string target_pattern;
  HeadMode head = HeadMode::kFullCopy;
  std::string fingerprint;          ///< read_adapter_config: the base policy's fingerprint recorded with the adapters

  /// The layer indices this selects for an encoder of `num_layers` layers (checked, sorted; every
  /// layer with all_layers, of which target_pattern may then use only some).
  std::vector<std::int64_t> resolved_layers(std::int64_t num_layers) const;
};

/// Installs adapters and freezes everything else: afterwards exactly the LoRA matrices and the
/// head copy (or head LoRA) require gradients. Returns the dotted names of the adapted modules.
/// Every `lora_A` is drawn from `generator` (a command's --seed; libtorch's global generator when
/// undefined). Throws std::invalid_argument when a target matches nothing or the policy already has adapters.
std::vector<std::string> inject_adapters(EmotionPolicyImpl& policy, const AdapterOptions& options,
                                         const at::Generator& generator = {});

/// The generator of the adapters' first draw for a run seeded with `seed`: a stream of its own
/// (SplitMix64 of the seed), apart from the run's sampling stream seeded with `seed` itself.
at::Generator adapter_init_generator(std::uint64_t seed);

/// Removes every adapter and the head copy and makes all parameters trainable again (the state of
/// a freshly built policy). inject_adapters and load_adapters call it to roll back on failure.
void remove_adapters(EmotionPolicyImpl& policy);

/// The lowest encoder layer that carries an adapter (num_hidden_layers when none does): the layers
/// below it are frozen and give the same output for the policy and its reference.
std::int64_t first_adapted_layer(EmotionPolicyImpl& policy);

/// The parameters that require gradients (after inject_adapters: the adapters and the head copy).
std::vector<torch::Tensor> adapter_parameters(EmotionPolicyImpl& policy);

/// The adapter tensors under PEFT's key names (see the file comment).
std::map<std::string, torch::Tensor> adapter_state(EmotionPolicyImpl& policy);

/// Writes adapter_model.safetensors, grpo_adapter.json and adapter_config.json into `dir` (created),
/// each atomically. `base_model` is recorded as base_model_name_or_path; `fingerprint` (of the base
/// policy) lets a loader refuse adapters made for another base. Throws std::invalid_argument, writing
/// nothing, for a LoRA head with a target_pattern that does not match "classifier" (PEFT would not
/// apply the head's adapter).
void save_adapters(EmotionPolicyImpl& policy, const AdapterOptions& options, const std::string& dir,
                   const std::string& base_model, const std::string& fingerprint = "");

/// Reads the options of an adapter directory (adapter_config.json and grpo_adapter.json when there is
/// one). For a SEQ_CLS directory without grpo_adapter.json the head is a copy when the weights hold
/// one (PEFT's rule), else frozen.
AdapterOptions read_adapter_config(const std::string& dir);

/// Injects the adapters described in `dir` into a policy without adapters and loads their weights.
/// Strict: a missing or extra key, a wrong shape, or a recorded fingerprint that differs from
/// `expected_fingerprint` (when both are set) is a std::runtime_error naming the file and the key.
AdapterOptions load_adapters(EmotionPolicyImpl& policy, const std::string& dir,
                             const std::string& expected_fingerprint = "");

}  // namespace grpo::policy
