#pragma once
// "[2, 3]": the shape of a tensor in error messages (shared by the loaders and the loss checks).

#include <c10/util/ArrayRef.h>

#include <cstdint>
#include <string>

namespace grpo::detail {

inline std::string shape_string(c10::ArrayRef<std::int64_t> shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

}  // namespace grpo::detail
