#pragma once
/// \file
/// A whole policy as a directory (torch-level).
///
///     DIR/config.json        the encoder's Hugging Face config plus num_labels, id2label, label2id and a
///                            "grpo" object {"format_version": 1, "head_dropout": 0.3, "max_length": 128}
///     DIR/spm.model          the SentencePiece tokenizer
///     DIR/model.safetensors  encoder + head with Hugging Face key names (deberta.*, classifier.weight/bias)
///     DIR/labels.json        the emotion label set (grpo/data/labels.hpp)
///     DIR/fingerprint.json   {"fingerprint": "..."}: a cheap identity of the weights (see policy_fingerprint)
///
/// Only the base policy is saved (adapters live in their own directory, grpo/policy/adapters.hpp).
/// Every file is written atomically.
///
/// Example:
///
///     auto loaded = grpo::policy::load_policy("models/default/policy");
///     auto batch = loaded.tokenizer.batch({grpo::text::format_turn("Hi!", "Hi hi!")});

#include "grpo/data/labels.hpp"
#include "grpo/policy/emotion_policy.hpp"
#include "grpo/text/tokenizer.hpp"

#include <string>

namespace grpo::policy {

/// A policy with what it needs to read text.
struct LoadedPolicy {
  EmotionPolicy policy{nullptr};
  text::DebertaTokenizer tokenizer;
  data::LabelSet labels;
  std::string dir;
  std::string fingerprint;
  std::int64_t max_length = 128;
};

/// Writes the base policy (no adapters) to `dir`, copying `spm_model_path` as spm.model; returns
/// the fingerprint it recorded.
std::string save_policy(EmotionPolicyImpl& policy, const std::string& spm_model_path, const data::LabelSet& labels,
                 std::int64_t max_length, const std::string& dir);

/// Loads a policy directory strictly (missing files, keys or shapes are errors naming them). The
/// policy is in eval mode on `device`.
LoadedPolicy load_policy(const std::string& dir, const std::string& device = "cpu");

struct LoadOptions {
  std::string device = "cpu";
  /// Keep the word-embedding table in float16 (converted from the file as it is read, never held in
  /// float32): half its memory; DebertaEmbeddings converts the rows it looks up to float32. The
  /// fingerprint is that of the file's values, as with float32.
  bool float16_word_embeddings = false;
};
LoadedPolicy load_policy(const std::string& dir, const LoadOptions& options);

/// A cheap identity of a base policy: a 64-bit FNV-1a hash of the config, every parameter's name
/// and shape, the whole head, and a strided sample of at most 256 values of every other tensor,
/// as 16 hex digits. Adapters and online states record it so that they are refused by another
/// policy, without hashing hundreds of megabytes. Adapter and head-copy parameters are excluded.
std::string policy_fingerprint(EmotionPolicyImpl& policy);

}  // namespace grpo::policy
