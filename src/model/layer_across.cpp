#include "grpo/model/layer_across.hpp"

#include <ATen/ATen.h>
#include <stdexcept>
#include <string>

namespace grpo::model {

namespace {

using Projection = grpo::nn::LoraLinear (*)(DebertaLayerImpl&);

grpo::nn::LoraLinear query_of(DebertaLayerImpl& l) { return l.attention->self->query_proj; }
grpo::nn::LoraLinear key_of(DebertaLayerImpl& l) { return l.attention->self->key_proj; }
grpo::nn::LoraLinear value_of(DebertaLayerImpl& l) { return l.attention->self->value_proj; }
grpo::nn::LoraLinear attention_dense_of(DebertaLayerImpl& l) { return l.attention->output->dense; }
grpo::nn::LoraLinear intermediate_of(DebertaLayerImpl& l) { return l.intermediate->dense; }
grpo::nn::LoraLinear output_dense_of(DebertaLayerImpl& l) { return l.output->dense; }

constexpr Projection kProjections[] = {query_of, key_of, value_of, attention_dense_of, intermediate_of, output_dense_of};

bool same_storage(const torch::Tensor& a, const torch::Tensor& b) {
  return a.defined() == b.defined() && (!a.defined() || a.data_ptr() == b.data_ptr());
}

bool same_layer_norm(const torch::nn::LayerNorm& a, const torch::nn::LayerNorm& b) {
  return same_storage(a->weight, b->weight) && same_storage(a->bias, b->bias);
}

// One projection for every user: the frozen product once over all rows, then each user's
// adapter branch added to its own rows.
torch::Tensor project(const std::vector<DebertaLayer>& copies, Projection of, const torch::Tensor& x,
                      const std::vector<LayerSegment>& segments) {
  auto y = of(*copies.front().ptr())->base_forward(x);
  for (std::size_t u = 0; u < copies.size(); ++u) {
    const auto& s = segments[u];
    const auto delta = of(*copies[u].ptr())->adapter_delta(x.narrow(0, s.begin, s.count));
    if (delta.defined()) y.narrow(0, s.begin, s.count).add_(delta);
  }
  return y;
}

}  // namespace

bool shares_frozen_weights(DebertaLayerImpl& a, DebertaLayerImpl& b) {
  for (const auto of : kProjections)
    if (!of(a)->shares_base_with(*of(b))) return false;
  return same_layer_norm(a.attention->output->LayerNorm, b.attention->output->LayerNorm) &&
         same_layer_norm(a.output->LayerNorm, b.output->LayerNorm);
}

torch::Tensor forward_layer_across(const std::vector<DebertaLayer>& copies, std::int64_t layer_index,
                                   const torch::Tensor& x, const std::vector<LayerSegment>& segments) {
  // The message's prefix, built only for an error (this runs for every layer of every pass).
  const auto where = [layer_index] { return "forward_layer_across (layer " + std::to_string(layer_index) + "): "; };
  if (at::GradMode::is_enabled()) throw std::logic_error(where() + "for decisions only: gradients are enabled");
  if (copies.empty() || copies.size() != segments.size())
    throw std::invalid_argument(where() + std::to_string(copies.size()) + " copies of the layer for " +
                                std::to_string(segments.size()) + " segments");
  if (x.dim() != 2) throw std::invalid_argument(where() + "x must be packed rows [T, H]");
  std::int64_t next = 0;
  for (std::size_t u = 0; u < copies.size(); ++u) {
    const auto& s = segments[u];
    if (s.packing == nullptr || s.ctx == nullptr || s.begin != next || s.count != s.packing->tokens())
      throw std::invalid_argument(where() + "segment " + std::to_string(u) + " is not the next run of rows with its packing and context");
    if (u > 0 && !shares_frozen_weights(*copies.front().ptr(), *copies[u].ptr()))
      throw std::invalid_argument(where() + "copy " + std::to_string(u) + " does not share the first copy's frozen weights");
    next += s.count;
  }
  if (next != x.size(0))
    throw std::invalid_argument(where() + "the segments cover " + std::to_string(next) + " of " + std::to_string(x.size(0)) + " rows");

  auto& first = *copies.front().ptr();
  const auto q = project(copies, query_of, x, segments);
  const auto k = project(copies, key_of, x, segments);
  const auto v = project(copies, value_of, x, segments);
  auto context = at::empty_like(q);
  for (std::size_t u = 0; u < copies.size(); ++u) {
    const auto& s = segments[u];
    const auto& p = *s.packing;
    const auto rows = [&](const torch::Tensor& t) { return p.unpack(t.narrow(0, s.begin, s.count)); };
    context.narrow(0, s.begin, s.count)
        .copy_(p.pack(copies[u].ptr()->attention->self->attend(rows(q), rows(k), rows(v), *s.ctx, nullptr,
                                                          cached_projections(*s.ctx, layer_index))));
  }
  const auto a = first.attention->output->LayerNorm(project(copies, attention_dense_of, context, segments) + x);
  const auto h = first.intermediate->activate(project(copies, intermediate_of, a, segments));
  return first.output->LayerNorm(project(copies, output_dense_of, h, segments) + a);
}

}  // namespace grpo::model
