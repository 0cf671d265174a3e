#include "grpo/io/tensor_io.hpp"

#include <ATen/ATen.h>
#include <sys/mman.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <vector>

namespace grpo::io {

void advise_huge_pages(void* data, std::size_t bytes) {
  constexpr std::size_t huge = std::size_t{2} << 20;
  if (data == nullptr || bytes < 2 * huge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(data) + huge - 1) / huge * huge;
  const auto end = (reinterpret_cast<std::uintptr_t>(data) + bytes) / huge * huge;
  if (end > begin) (void)::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

c10::ScalarType to_scalar_type(DType dtype, const std::string& tensor_name) {
  switch (dtype) {
    case DType::BOOL: return at::kBool;
    case DType::U8: return at::kByte;
    case DType::I8: return at::kChar;
    case DType::I16: return at::kShort;
    case DType::F16: return at::kHalf;
    case DType::BF16: return at::kBFloat16;
    case DType::I32: return at::kInt;
    case DType::F32: return at::kFloat;
    case DType::F64: return at::kDouble;
    case DType::I64: return at::kLong;
    case DType::U16:
    case DType::U32:
    case DType::U64: break;
  }
  throw std::runtime_error("tensor '" + tensor_name + "' has dtype " + std::string(dtype_name(dtype)) +
                           ", which libtorch cannot represent");
}

DType from_scalar_type(c10::ScalarType type) {
  switch (type) {
    case at::kBool: return DType::BOOL;
    case at::kByte: return DType::U8;
    case at::kChar: return DType::I8;
    case at::kShort: return DType::I16;
    case at::kHalf: return DType::F16;
    case at::kBFloat16: return DType::BF16;
    case at::kInt: return DType::I32;
    case at::kFloat: return DType::F32;
    case at::kDouble: return DType::F64;
    case at::kLong: return DType::I64;
    default: break;
  }
  throw std::invalid_argument(std::string("safetensors cannot store dtype ") + c10::toString(type));
}

at::Tensor read_tensor(const SafetensorsFile& file, const TensorInfo& info, std::optional<c10::ScalarType> float_dtype) {
  const auto type = to_scalar_type(info.dtype, info.name);
  // from_blob does not copy; clone() gives the tensor its own storage (the map may go away).
  auto view = at::from_blob(const_cast<std::uint8_t*>(file.data(info)), info.shape, at::TensorOptions().dtype(type));
  auto t = view.clone();
  if (float_dtype && at::isFloatingType(type) && type != *float_dtype) t = t.to(*float_dtype);
  return t;
}

void copy_tensor_into(const SafetensorsFile& file, const TensorInfo& info, at::Tensor& dst) {
  if (at::IntArrayRef(info.shape) != dst.sizes())
    throw std::runtime_error(file.path() + ": tensor '" + info.name + "' has the wrong shape for its destination");
  const auto type = to_scalar_type(info.dtype, info.name);
  if (type != dst.scalar_type() && !(at::isFloatingType(type) && at::isFloatingType(dst.scalar_type())))
    throw std::runtime_error(file.path() + ": tensor '" + info.name + "' is not of the destination's dtype");
  auto view = at::from_blob(const_cast<std::uint8_t*>(file.data(info)), info.shape, at::TensorOptions().dtype(type));
  if (dst.is_contiguous() && dst.device().is_cpu()) advise_huge_pages(dst.data_ptr(), dst.nbytes());
  // In slices of about 16 MB along the first dimension: the file's pages of a slice are mapped in
  // one call, copied, and let go, so a large table never has all its file pages resident at once.
  const auto bytes = static_cast<std::size_t>(info.end - info.begin);
  const std::int64_t rows = info.shape.empty() ? 1 : info.shape.front();
  const std::size_t row_bytes = rows > 0 ? bytes / static_cast<std::size_t>(rows) : bytes;
  const auto step = std::max<std::int64_t>(1, static_cast<std::int64_t>((std::size_t{16} << 20) / std::max<std::size_t>(row_bytes, 1)));
  if (info.shape.empty() || rows <= step) {
    file.prefetch(info, 0, bytes);
    dst.copy_(view);
    file.release(info);
    return;
  }
  for (std::int64_t r = 0; r < rows; r += step) {
    const auto n = std::min(step, rows - r);
    const auto offset = static_cast<std::size_t>(r) * row_bytes, length = static_cast<std::size_t>(n) * row_bytes;
    file.prefetch(info, offset, length);
    dst.narrow(0, r, n).copy_(view.narrow(0, r, n));
    file.release(info, offset, length);
  }
}

TensorMap load_tensors(const std::string& path, std::optional<c10::ScalarType> float_dtype) {
  const auto file = SafetensorsFile::open(path);
  TensorMap out;
  for (const auto& info : file.tensors()) out.emplace(info.name, read_tensor(file, info, float_dtype));
  return out;
}

void save_tensors(const std::string& path, const TensorMap& tensors, std::map<std::string, std::string> metadata) {
  std::vector<at::Tensor> keep;  // contiguous CPU copies stay alive until written
  std::vector<TensorData> entries;
  keep.reserve(tensors.size());
  for (const auto& [name, tensor] : tensors) {
    keep.push_back(tensor.detach().to(at::kCPU).contiguous());
    const auto& t = keep.back();
    entries.push_back({name, from_scalar_type(t.scalar_type()), t.sizes().vec(), t.data_ptr(), t.nbytes()});
  }
  write_safetensors(path, entries, std::move(metadata));
}

}  // namespace grpo::io
