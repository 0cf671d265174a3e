// Loading DebertaModel parameters from a Hugging Face checkpoint.

#include "grpo/io/safetensors.hpp"
#include "grpo/io/tensor_io.hpp"
#include "grpo/model/deberta.hpp"
#include "detail/shape_string.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <set>
#include <sstream>
#include <stdexcept>

namespace grpo::model {
namespace {

bool starts_with(const std::string& s, const std::string& prefix) { return s.compare(0, prefix.size(), prefix) == 0; }
bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Keys of the real microsoft/deberta-v3-base checkpoint that the encoder does not use.
bool known_unused(const std::string& key, const DebertaConfig& config) {
  if (starts_with(key, "lm_predictions.") || starts_with(key, "mask_predictions.")) return true;
  if (ends_with(key, "position_ids")) return true;
  if (!config.position_biased_input && ends_with(key, "embeddings.position_embeddings.weight")) return true;
  return false;
}


std::string join(const std::vector<std::string>& names, std::size_t limit = 8) {
  std::string out;
  for (std::size_t i = 0; i < names.size() && i < limit; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > limit) out += ", ... (" + std::to_string(names.size()) + " in all)";
  return out;
}

}  // namespace

LoadReport load_encoder_weights(DebertaModelImpl& model, const io::SafetensorsFile& file) {
  LoadReport report;
  for (const auto& t : file.tensors())
    if (starts_with(t.name, "deberta.")) {
      report.prefix = "deberta.";
      break;
    }

  std::set<std::string> dtypes;
  std::set<std::string> used;
  std::vector<std::string> missing, mismatched;
  torch::NoGradGuard no_grad;
  for (auto& item : model.named_parameters(/*recurse=*/true)) {
    const std::string key = report.prefix + item.key();
    const auto* info = file.find(key);
    if (info == nullptr) {
      missing.push_back(key);
      continue;
    }
    auto& param = item.value();
    if (at::IntArrayRef(info->shape) != param.sizes()) {
      mismatched.push_back(key + " has shape " + detail::shape_string(info->shape) + ", the model expects " +
                           detail::shape_string(param.sizes()));
      continue;
    }
    if (!at::isFloatingType(io::to_scalar_type(info->dtype, key)))
      throw std::runtime_error(file.path() + ": tensor '" + key + "' has dtype " + std::string(io::dtype_name(info->dtype)) +
                               ", expected a floating-point dtype");
    io::copy_tensor_into(file, *info, param);
    used.insert(key);
    dtypes.insert(std::string(io::dtype_name(info->dtype)));
    ++report.loaded;
  }
  if (!mismatched.empty())
    throw std::runtime_error(file.path() + ": " + join(mismatched, 4) + " (does config.json match the weights?)");
  if (!missing.empty())
    throw std::runtime_error(file.path() + ": missing " + std::to_string(missing.size()) +
                             " encoder tensor(s): " + join(missing));

  const auto& config = model.config();
  for (const auto& t : file.tensors()) {
    if (used.count(t.name)) continue;
    (known_unused(t.name, config) ? report.ignored : report.unexpected).push_back(t.name);
  }
  for (const auto& d : dtypes) report.source_dtype += (report.source_dtype.empty() ? "" : "+") + d;
  return report;
}

}  // namespace grpo::model
