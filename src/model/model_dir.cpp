#include "grpo/model/model_dir.hpp"

#include <filesystem>
#include <stdexcept>

namespace grpo::model {

ModelDirectory resolve_model_directory(const std::string& dir) {
  namespace fs = std::filesystem;
  const fs::path root(dir);
  if (fs::exists(root) && !fs::is_directory(root))
    throw std::runtime_error(dir + " is a file, not a model directory (config.json, model.safetensors)");
  if (!fs::is_directory(root)) throw std::runtime_error("model directory " + dir + " does not exist");
  ModelDirectory m;
  m.root = dir;
  m.config_path = (root / "config.json").string();
  if (!fs::is_regular_file(m.config_path)) throw std::runtime_error("model directory " + dir + " has no config.json");
  m.weights_path = (root / "model.safetensors").string();
  if (!fs::is_regular_file(m.weights_path)) {
    if (fs::is_regular_file(root / "pytorch_model.bin"))
      throw std::runtime_error(
          "model directory " + dir +
          " has pytorch_model.bin but no model.safetensors; libtorch cannot read state_dict pickles. Convert it once "
          "with Python: python3 -c \"import torch; from safetensors.torch import save_file; "
          "sd = torch.load('pytorch_model.bin', map_location='cpu'); "
          "save_file({k: v.contiguous() for k, v in sd.items()}, 'model.safetensors', metadata={'format': 'pt'})\"");
    throw std::runtime_error("model directory " + dir + " has no model.safetensors");
  }
  if (fs::is_regular_file(root / "spm.model")) m.tokenizer_path = (root / "spm.model").string();
  return m;
}

}  // namespace grpo::model
