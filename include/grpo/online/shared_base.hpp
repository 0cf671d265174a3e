#pragma once
/// \file
/// One copy of a policy's frozen weights for many online managers (torch-free facade).
///
/// Every EmotionManager given the same SharedBase (OnlineOptions::shared_base) decides and learns
/// with its base tensors, and their packed copies, instead of loading the policy again: each
/// manager then holds only what is its own (adapters, head copy, optimizer moments, dialogue book,
/// the cached frozen outputs of its buffered turns). grpo serve gives one to every user.
///
/// Nothing ever writes a shared tensor: updates train the adapters and the head copy only, and
/// export_policy() reads the base from its directory again. So a manager's updates never change
/// another's outputs, and managers sharing a base decide exactly as managers that loaded their own
/// (tests/online/test_shared_base.cpp). The base outlives every manager that holds it.
///
/// Thread safety: the base is read-only once loaded; managers sharing it may run on different
/// threads (each manager keeps its own rules, grpo/online/emotion_manager.hpp).
///
/// Example:
///
///     grpo::online::OnlineOptions options;
///     options.policy_dir = "models/default/policy";
///     options.init_adapters = "models/default/grpo";
///     options.shared_base = grpo::online::SharedBase::load(options);
///     options.state_dir = "users/ann";
///     grpo::online::EmotionManager ann(options);
///     options.state_dir = "users/ben";
///     grpo::online::EmotionManager ben(options);   // no second copy of the base

#include "grpo/online/emotion_manager.hpp"

#include <cstddef>
#include <memory>
#include <string>

namespace grpo::online {

class SharedBase {
 public:
  /// Loads `options.policy_dir` with the settings that shape the frozen weights: device, kernels,
  /// embeddings, precision (and num_threads, which is process-wide). A manager given this base must
  /// name the same directory and settings: it throws std::invalid_argument naming the first that
  /// differs. Throws std::runtime_error naming the file when the policy cannot be loaded.
  static std::shared_ptr<const SharedBase> load(const OnlineOptions& options);
  ~SharedBase();
  SharedBase(const SharedBase&) = delete;
  SharedBase& operator=(const SharedBase&) = delete;

  const std::string& policy_dir() const;
  const std::string& fingerprint() const;
  /// Bytes of the tensors it holds (dense weights kept, packed copies, embeddings).
  std::size_t bytes() const;
  /// Of which oneDNN's packed copies of the encoder's linear weights (0 with BLAS kernels).
  std::size_t packed_bytes() const;

  struct Impl;  ///< src/online/shared_base.hpp
  const Impl& impl() const { return *impl_; }

 private:
  explicit SharedBase(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace grpo::online
