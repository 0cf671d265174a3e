#pragma once
// Helpers for the torch-level tests: fixture tensors and differences.

#include "test_util.hpp"

#include <grpo/io/tensor_io.hpp>
#include <grpo/text/trainer.hpp>

#include <ATen/ATen.h>
#include <doctest/doctest.h>

#include <cstdlib>
#include <string>

namespace grpo::test {

/// max |a - b| over all elements (a and b of the same shape).
inline double max_abs_diff(const at::Tensor& a, const at::Tensor& b) {
  REQUIRE_MESSAGE((a.sizes() == b.sizes()), "shapes differ");
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

/// A SentencePiece model trained on `corpus` (one text per line) as `prefix`.model. The grpo_spm
/// module cannot be loaded under a sanitizer (it needs dlopen(RTLD_DEEPBIND)): there the same flags
/// go to Debian's spm_train, the same libsentencepiece in a process of its own.
inline std::string train_test_tokenizer(const std::string& corpus, const std::string& prefix, int vocab_size) {
  text::SentencePieceTrainerOptions t;
  t.inputs = {corpus};
  t.model_prefix = prefix;
  t.vocab_size = vocab_size;
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  std::string command = "spm_train";
  for (const auto& [k, v] : text::sentencepiece_trainer_flags(t)) command += " '--" + k + "=" + v + "'";
  command += " --random_seed=" + std::to_string(t.random_seed);  // train_sentencepiece passes it beside the flags
  const int rc = std::system((command + " > '" + prefix + ".log' 2>&1").c_str());
  REQUIRE_MESSAGE(rc == 0, "spm_train failed (the sentencepiece package; see " << prefix << ".log)");
  return t.model_prefix + ".model";
#else
  return text::train_sentencepiece(t);
#endif
}

/// Whether this build runs under a sanitizer (where tokenizers are trained in a process of their own).
constexpr bool sanitizer_build() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return true;
#else
  return false;
#endif
}

/// The parity fixture's files.
inline std::string deberta_fixture(const std::string& name) { return fixture("deberta/" + name).string(); }

}  // namespace grpo::test
