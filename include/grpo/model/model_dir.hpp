#pragma once
/// \file
/// A model directory: a Hugging Face snapshot of a DeBERTa-v3 encoder (torch-free).
///
///     DIR/config.json          the encoder configuration (required)
///     DIR/model.safetensors    the weights (required; F32, F16 or BF16)
///     DIR/spm.model            the SentencePiece tokenizer (needed only to tokenize text)
///
/// A directory that has only `pytorch_model.bin` is refused with the command that converts it:
/// libtorch cannot read the `OrderedDict` pickles that `model.state_dict()` produces.

#include <optional>
#include <string>

namespace grpo::model {

struct ModelDirectory {
  std::string root;
  std::string config_path;
  std::string weights_path;
  std::optional<std::string> tokenizer_path;  ///< spm.model, when present.
};

/// Finds the files of a model directory; throws std::runtime_error naming the directory and
/// the missing file.
ModelDirectory resolve_model_directory(const std::string& dir);

}  // namespace grpo::model
