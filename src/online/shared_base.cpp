#include "online/shared_base.hpp"

#include "grpo/policy/adapters.hpp"
#include "grpo/runtime.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <map>
#include <stdexcept>

namespace grpo::online {
namespace detail {

void configure_runtime(const OnlineOptions& o) {
  set_num_threads(o.num_threads);
  set_matmul_kernels(o.kernels);
}

policy::LoadedPolicy load_online_policy(const OnlineOptions& o) {
  configure_runtime(o);
  check_device(o.device);
  policy::LoadOptions lo;
  lo.device = o.device;
  lo.float16_word_embeddings = o.embeddings == EmbeddingStorage::kFloat16;  // read as float16: never a float32 copy in memory
  return policy::load_policy(o.policy_dir, lo);
}

void share_base_weights(policy::EmotionPolicyImpl& copy, policy::EmotionPolicyImpl& source) {
  auto src_params = source.named_parameters(/*recurse=*/true);
  auto src_buffers = source.named_buffers(/*recurse=*/true);
  at::NoGradGuard no_grad;
  for (auto& item : copy.named_parameters(true)) {
    const auto* s = src_params.find(item.key());
    if (s == nullptr) throw std::logic_error("share_base_weights: no parameter '" + item.key() + "' in the source policy");
    item.value().set_data(*s);
  }
  for (auto& item : copy.named_buffers(true)) {
    const auto* s = src_buffers.find(item.key());
    if (s != nullptr) item.value().set_data(*s);
  }
}

policy::LoadedPolicy share_base(const SharedBase& base, const OnlineOptions& o) {
  const auto& b = base.impl();
  auto differs = [&](const char* what, const std::string& mine, const std::string& its) {
    if (mine != its)
      throw std::invalid_argument(std::string("OnlineOptions::shared_base was loaded with ") + what + " " + its + ", not " +
                                  mine + " (give each setting its own SharedBase)");
  };
  differs("policy_dir", o.policy_dir, b.loaded.dir);
  differs("device", o.device, b.device);
  differs("kernels", matmul_kernels_name(o.kernels), matmul_kernels_name(b.kernels));
  differs("embeddings", embedding_storage_name(o.embeddings), embedding_storage_name(b.embeddings));
  differs("precision", precision_name(o.precision), precision_name(b.precision));
  configure_runtime(o);

  auto holder = b.loaded.policy;  // the module itself is never written through it
  auto& source = *holder;
  policy::EmotionPolicy copy{nullptr};
  {
    // Built uninitialised (its pages never written) and then pointed at the base's tensors.
    nn::SkipInitGuard shared_next;
    copy = policy::EmotionPolicy(source.config(), source.num_classes(), source.head_dropout());
  }
  share_base_weights(*copy, source);
  copy->to(source.classifier->weight.device());
  copy->eval();
  return policy::LoadedPolicy{copy, b.loaded.tokenizer, b.loaded.labels, b.loaded.dir, b.loaded.fingerprint, b.loaded.max_length};
}

std::vector<model::RelativeProjections> frozen_relative_projections(const SharedBase* base,
                                                                    policy::EmotionPolicyImpl& policy) {
  if (base != nullptr) return base->impl().projections;
  policy::AdaptersOff frozen(policy);
  return policy.deberta->encoder->relative_projections();
}

bool share_base_pack(const SharedBase& base, const std::string& name, nn::LoraLinearImpl& layer) {
  const auto& packed = base.impl().packed;
  const auto it = packed.find(name);
  if (it == packed.end()) return false;
  layer.share_pack(*it->second);
  return true;
}

policy::EmotionPolicy make_trainer(policy::EmotionPolicyImpl& serving, const policy::AdapterOptions& adapters,
                                   std::int64_t first, const OnlineOptions& options) {
  policy::EmotionPolicy trainer{nullptr};
  {
    // Built small and uninitialised: every base tensor is replaced by the serving copy's. A
    // one-row vocabulary keeps the placeholder word embeddings from costing their full size.
    nn::SkipInitGuard shared_next;
    auto skeleton = serving.config();
    skeleton.vocab_size = 1;
    skeleton.pad_token_id = 0;  // valid for the one-row table (the config is checked)
    trainer = policy::EmotionPolicy(skeleton, serving.num_classes(), serving.head_dropout());
  }
  share_base_weights(*trainer, serving);
  policy::inject_adapters(*trainer, adapters);
  {
    at::NoGradGuard no_grad;
    auto src = policy::adapter_state(serving);
    for (auto& [key, t] : policy::adapter_state(*trainer)) t.copy_(src.at(key));
  }
  trainer->to(serving.classifier->weight.device());
  trainer->eval();  // dropout off: the ratios of an update are not noise
  // oneDNN's layout for every frozen product: the deciding copy's whole encoder (decisions), the
  // trainer's adapted layers (updates run only those). No-ops with BLAS kernels or on a GPU.
  {
    std::map<std::string, nn::LoraLinear> trainer_layers;
    for (auto& [name, lin] : trainer->lora_layers()) trainer_layers.emplace(name, lin);
    for (auto& [name, lin] : serving.lora_layers()) {  // one layer at a time: memory never holds both copies
      const auto layer = policy::encoder_layer_of(name);
      if (layer < 0) continue;
      // A shared base packed its layers once for every manager; else this manager packs its own.
      if (!(options.shared_base ? share_base_pack(*options.shared_base, name, *lin) : lin->pack(options.precision))) continue;
      auto& twin = trainer_layers.at(name);
      if (layer >= first) twin->share_pack(*lin);  // the same frozen weight: one packed copy for both
      // Decisions and updates multiply only through the packs (updates run the adapted layers,
      // forward and, for the input's gradient, backward): the dense copies go, from both policies,
      // which share them. export_policy reloads the base from disk.
      lin->release_dense_weight();
      twin->release_dense_weight();
    }
  }
  return trainer;
}

}  // namespace detail

SharedBase::SharedBase(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SharedBase::~SharedBase() = default;

std::shared_ptr<const SharedBase> SharedBase::load(const OnlineOptions& options) {
  auto impl = std::make_unique<Impl>(
      Impl{detail::load_online_policy(options), options.device, options.kernels, options.embeddings, options.precision, {}, {}});
  auto& p = *impl->loaded.policy;
  p.eval();
  for (auto& t : p.parameters(/*recurse=*/true)) t.requires_grad_(false);
  // oneDNN's layout for every frozen product of the encoder (no-op with BLAS kernels or on a GPU);
  // the dense copies go: every forward runs through the packs.
  const auto precision = options.precision;
  for (auto& [name, lin] : p.lora_layers())
    if (policy::encoder_layer_of(name) >= 0 && lin->pack(precision)) {
      lin->release_dense_weight();
      impl->packed.emplace(name, lin);
    }
  impl->projections = p.deberta->encoder->relative_projections();
  return std::shared_ptr<const SharedBase>(new SharedBase(std::move(impl)));
}

const std::string& SharedBase::policy_dir() const { return impl_->loaded.dir; }
const std::string& SharedBase::fingerprint() const { return impl_->loaded.fingerprint; }

std::size_t SharedBase::bytes() const {
  std::size_t n = 0;
  const auto& p = *impl_->loaded.policy;
  for (const auto& t : p.parameters(true)) n += t.numel() * t.element_size();
  for (const auto& t : p.buffers(true)) n += t.numel() * t.element_size();
  return n + packed_bytes();
}

std::size_t SharedBase::packed_bytes() const {
  std::size_t n = 0;
  for (const auto& [name, lin] : impl_->packed) n += lin->packed_bytes();
  return n;
}

}  // namespace grpo::online
