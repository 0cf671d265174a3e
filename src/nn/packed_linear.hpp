#pragma once
// A frozen linear layer's weight reordered once into oneDNN's blocked layout (private to src/nn).
//
// oneDNN multiplies fastest with weights in its own blocked format; given plain row-major weights it
// reorders them on every call, which costs more than the product itself at decision sizes (32 rows).
// A PackedLinear does that reorder once, then serves y = x Wᵀ + b for any number of rows, and the
// input's gradient dL/dx = dL/dy W, from the same packed copy.
//
// The packed copy is float32 (exact: the same products as the unpacked layer, to rounding) or
// bfloat16 (half the bytes to stream per call; inputs are rounded to bfloat16 on the way in, the
// products accumulate and come out in float32, bias added in float32): the opt-in reduced precision.

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>

namespace grpo::nn::detail {

class PackedLinear {
 public:
  /// weight [out, in] float32 CPU, bias [out] or undefined. Copies both; the weight is stored as
  /// `storage` (at::kFloat or at::kBFloat16), the bias as float32.
  PackedLinear(const at::Tensor& weight, const at::Tensor& bias, at::ScalarType storage = at::kFloat);
  ~PackedLinear();
  PackedLinear(const PackedLinear&) = delete;
  PackedLinear& operator=(const PackedLinear&) = delete;

  /// x [..., in] float32 -> [..., out]. Thread-safe.
  at::Tensor forward(const at::Tensor& x) const;
  /// grad_y [..., out] -> grad_x [..., in]. Thread-safe.
  at::Tensor backward_input(const at::Tensor& grad_y) const;
  /// Bytes of the packed weight.
  std::size_t bytes() const;
  /// at::kFloat or at::kBFloat16.
  at::ScalarType storage() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

/// a [..., M, K] · b [..., K, N] -> [..., M, N] float32 CPU through oneDNN's matmul, any strides (no
/// copies of permuted or transposed views), batch dimensions of size 1 broadcast. No gradient.
at::Tensor onednn_matmul(const at::Tensor& a, const at::Tensor& b);

}  // namespace grpo::nn::detail
