#pragma once
// What a manager takes from a SharedBase (grpo/online/shared_base.hpp), the policy loading both
// share, and a manager's policy pair (the deciding copy and the trainer on the same frozen tensors).

#include "grpo/online/shared_base.hpp"
#include "grpo/policy/adapters.hpp"
#include "grpo/policy/policy_io.hpp"

#include <map>
#include <string>
#include <vector>

namespace grpo::online {

struct SharedBase::Impl {
  /// The base policy: eval mode, every tensor frozen, no adapters ever; with oneDNN kernels each
  /// encoder layer's linear weight is packed and its dense copy released.
  policy::LoadedPolicy loaded;
  std::string device;  // what shaped it (as OnlineOptions says)
  MatmulKernels kernels = MatmulKernels::kAuto;
  EmbeddingStorage embeddings = EmbeddingStorage::kFloat16;
  Precision precision = Precision::kFloat32;
  /// Every layer's relative-position projections: a manager's frozen layers use these (about 3 MB
  /// a layer at the base shape, computed once instead of per manager).
  std::vector<model::RelativeProjections> projections;
  /// The encoder's packed layers by their lora_layers() name (none with BLAS kernels): what a
  /// manager's layers share.
  std::map<std::string, nn::LoraLinear> packed;
};

namespace detail {

/// libtorch's threads and matmul kernels as `o` asks (process-wide settings).
void configure_runtime(const OnlineOptions& o);

/// The policy an online run decides with, loaded from `o.policy_dir` (the runtime configured and
/// the device checked first).
policy::LoadedPolicy load_online_policy(const OnlineOptions& o);

/// A policy whose every base parameter and buffer is `base`'s tensor (shared storage, so it costs
/// only what is added to it later: adapters, a head copy), with base's tokenizer, labels and
/// identity. Throws std::invalid_argument when `o` names another directory or setting than the
/// one `base` was loaded with.
policy::LoadedPolicy share_base(const SharedBase& base, const OnlineOptions& o);

/// Makes every base parameter and buffer of `copy` share storage with `source`'s (same names).
void share_base_weights(policy::EmotionPolicyImpl& copy, policy::EmotionPolicyImpl& source);

/// The relative-position projections of every layer of `policy` without its adapters (computed
/// once, under policy::AdaptersOff; with a shared base, the base's): what
/// DebertaEncoderImpl::relative_projections(first, frozen) adds each update's adapters to.
std::vector<model::RelativeProjections> frozen_relative_projections(const SharedBase* base,
                                                                    policy::EmotionPolicyImpl& policy);

/// Gives `layer` (named `name` in its policy) the base's packed copy of the same weight; false
/// when the base holds none for it (BLAS kernels, a layer outside the encoder).
bool share_base_pack(const SharedBase& base, const std::string& name, nn::LoraLinearImpl& layer);

/// The trainer twin of the deciding policy `serving` (which carries its adapters, `adapters`, from
/// layer `first` up): every base tensor is serving's, the adapters its own copy of serving's, in
/// eval mode (an update's ratios are not dropout noise). With oneDNN kernels the encoder's frozen
/// weights are packed once (or taken from options.shared_base) for both copies and their dense
/// copies released: decisions and updates multiply only through the packs.
policy::EmotionPolicy make_trainer(policy::EmotionPolicyImpl& serving, const policy::AdapterOptions& adapters,
                                   std::int64_t first, const OnlineOptions& options);

}  // namespace detail
}  // namespace grpo::online
