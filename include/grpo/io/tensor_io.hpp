#pragma once
/// \file
/// safetensors <-> torch::Tensor (torch-level API).
///
/// Example:
///
///     auto tensors = grpo::io::load_tensors("adapter_model.safetensors");   // name -> tensor
///     grpo::io::save_tensors("copy.safetensors", tensors, {{"step", "42"}});

#include "grpo/io/safetensors.hpp"

#include <ATen/core/Tensor.h>

#include <map>
#include <optional>
#include <string>

namespace grpo::io {

using TensorMap = std::map<std::string, at::Tensor>;

/// The torch dtype of a safetensors dtype; throws std::runtime_error for U16/U32/U64, which
/// libtorch 1.13 lacks.
c10::ScalarType to_scalar_type(DType dtype, const std::string& tensor_name = "");
/// The safetensors dtype of a torch dtype; throws std::invalid_argument for one it cannot store.
DType from_scalar_type(c10::ScalarType type);

/// Asks the kernel to back the whole 2 MB pages inside [data, data + bytes) with transparent huge
/// pages (madvise MADV_HUGEPAGE; advice only, ignored where unsupported), before they are first
/// written: filling a large tensor then costs one page fault per 2 MB instead of per 4 KB.
void advise_huge_pages(void* data, std::size_t bytes);

/// Copies `info`'s data into `dst` (same shape; floating-point data converted to dst's dtype) with
/// no intermediate tensor, then releases the file's pages of it (SafetensorsFile::release): loading a
/// checkpoint this way peaks at the size of the model, not twice that. Throws std::runtime_error
/// naming the tensor and file when the shapes differ.
void copy_tensor_into(const SafetensorsFile& file, const TensorInfo& info, at::Tensor& dst);

/// A CPU tensor holding a copy of `info`'s data. Floating-point data is converted to
/// `float_dtype` when given (F16/BF16 checkpoints load as float32 that way).
at::Tensor read_tensor(const SafetensorsFile& file, const TensorInfo& info,
                       std::optional<c10::ScalarType> float_dtype = std::nullopt);

/// Every tensor of a file.
TensorMap load_tensors(const std::string& path, std::optional<c10::ScalarType> float_dtype = std::nullopt);

/// Writes tensors (moved to CPU, made contiguous) atomically, with {"format": "pt"} metadata.
void save_tensors(const std::string& path, const TensorMap& tensors, std::map<std::string, std::string> metadata = {});

}  // namespace grpo::io
