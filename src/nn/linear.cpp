#include "grpo/nn/lora.hpp"

#include "grpo/runtime.hpp"
#include "packed_linear.hpp"

#include <ATen/ATen.h>
#include <torch/autograd.h>

namespace grpo::nn {
namespace {

// x [N, in] dense -> [N, out] dense through oneDNN's inner product.
at::Tensor onednn_2d(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  const c10::optional<at::Tensor> b = bias.defined() ? c10::optional<at::Tensor>(bias) : c10::nullopt;
  return at::mkldnn_linear(x.contiguous().to_mkldnn(), weight, b).to_dense();
}

at::Tensor onednn_nd(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  auto sizes = x.sizes().vec();
  auto y = onednn_2d(x.reshape({-1, x.size(-1)}), weight, bias);
  sizes.back() = weight.size(0);
  return y.view(sizes);
}

// A frozen linear layer whose input needs a gradient: dL/dx = dL/dy W, also through oneDNN.
struct FrozenLinear : torch::autograd::Function<FrozenLinear> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& x, const at::Tensor& weight,
                            const at::Tensor& bias) {
    ctx->saved_data["weight"] = weight;
    return onednn_nd(x, weight, bias);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto weight = ctx->saved_data["weight"].toTensor();
    // grad [.., out] · W [out, in] = linear(grad, Wᵀ) with Wᵀ [in, out] contiguous.
    auto grad_x = onednn_nd(grads[0].contiguous(), weight.t().contiguous(), at::Tensor());
    return {grad_x, at::Tensor(), at::Tensor()};
  }
};

bool onednn_applies(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  if (matmul_kernels() != MatmulKernels::kOneDnn) return false;
  if (!x.device().is_cpu() || !weight.device().is_cpu() || x.numel() == 0 || x.dim() < 1) return false;
  const auto t = weight.scalar_type();
  if ((t != at::kFloat && t != at::kBFloat16) || x.scalar_type() != t) return false;
  if (bias.defined() && bias.scalar_type() != t) return false;
  if (!weight.is_contiguous()) return false;
  const bool grad = at::GradMode::is_enabled();
  return !(grad && (weight.requires_grad() || (bias.defined() && bias.requires_grad())));
}

}  // namespace

at::Tensor linear(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  if (!onednn_applies(x, weight, bias)) return at::linear(x, weight, bias);
  if (at::GradMode::is_enabled() && x.requires_grad()) return FrozenLinear::apply(x, weight, bias);
  return onednn_nd(x, weight, bias);
}

namespace {

// Whether oneDNN's matmul takes a · b as they are: float32 CPU, equal rank >= 2, real strides
// (no expanded views), batch dimensions equal or 1.
bool onednn_matmul_applies(const at::Tensor& a, const at::Tensor& b) {
  if (matmul_kernels() != MatmulKernels::kOneDnn || a.dim() != b.dim() || a.dim() < 2 ||
      a.scalar_type() != at::kFloat || b.scalar_type() != at::kFloat || !a.device().is_cpu() || !b.device().is_cpu() ||
      a.size(-1) != b.size(-2))
    return false;
  for (std::int64_t i = 0; i < a.dim(); ++i)
    if (a.stride(i) < 0 || b.stride(i) < 0 || (a.stride(i) == 0 && a.size(i) > 1) || (b.stride(i) == 0 && b.size(i) > 1))
      return false;  // expanded views: oneDNN wants real strides
  for (std::int64_t i = 0; i < a.dim() - 2; ++i)
    if (a.size(i) != b.size(i) && a.size(i) != 1 && b.size(i) != 1) return false;
  return true;
}

// `grad` (of the broadcast product) summed back to `like`'s batch dimensions of size 1.
at::Tensor unbroadcast(at::Tensor grad, const at::Tensor& like) {
  std::vector<std::int64_t> dims;
  for (std::int64_t i = 0; i < like.dim() - 2; ++i)
    if (like.size(i) == 1 && grad.size(i) != 1) dims.push_back(i);
  return dims.empty() ? grad : grad.sum(dims, /*keepdim=*/true);
}

// a · b with both gradients through oneDNN's matmul too (dL/da = g bᵀ, dL/db = aᵀ g, on the
// tensors' own strides): libtorch's CPU bmm loops over the batch in small products, several times
// slower at the attention's sizes (96 products of 32 x 64 in an 8-turn update).
struct OneDnnMatmul : torch::autograd::Function<OneDnnMatmul> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& a, const at::Tensor& b) {
    ctx->save_for_backward({a, b});
    return detail::onednn_matmul(a, b);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto &a = saved[0], &b = saved[1];
    auto g = grads[0];
    for (std::int64_t i = 0; i < g.dim(); ++i)
      if (g.stride(i) == 0 && g.size(i) > 1) {
        g = g.contiguous();  // an expanded gradient (of a sum, say): oneDNN wants real strides
        break;
      }
    at::Tensor grad_a, grad_b;
    if (ctx->needs_input_grad(0)) grad_a = unbroadcast(detail::onednn_matmul(g, b.transpose(-1, -2)), a);
    if (ctx->needs_input_grad(1)) grad_b = unbroadcast(detail::onednn_matmul(a.transpose(-1, -2), g), b);
    return {grad_a, grad_b};
  }
};

}  // namespace

torch::Tensor matmul(const torch::Tensor& a, const torch::Tensor& b) {
  if (!onednn_matmul_applies(a, b)) return at::matmul(a, b);
  if (at::GradMode::is_enabled() && (a.requires_grad() || b.requires_grad())) return OneDnnMatmul::apply(a, b);
  return detail::onednn_matmul(a, b);
}

}  // namespace grpo::nn
