#include "packed_linear.hpp"

#include <ATen/ATen.h>
#include <oneapi/dnnl/dnnl.hpp>

#include "grpo/io/tensor_io.hpp"

#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <vector>

namespace grpo::nn::detail {

// A primitive with the scratchpad layout its execution needs. Outside the anonymous namespace:
// PackedLinear::State holds these, and in a unity batch this file is not the main file, where gcc
// warns about a named class with members of an anonymous namespace's types (-Wsubobject-linkage).
template <class Primitive>
struct Prepared {
  Primitive primitive;
  dnnl::memory::desc scratchpad;
};

namespace {

using tag = dnnl::memory::format_tag;
using dt = dnnl::memory::data_type;
using dims = dnnl::memory::dims;

const dnnl::engine& cpu_engine() {
  static const dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

// Every primitive gets its scratchpad from the caller (scratchpad_mode::user): with the library's
// default mode, primitives share one scratchpad and must not run concurrently, while here a decision
// and an update run the same (shared) primitives on two threads at once.
dnnl::primitive_attr user_scratchpad() {
  dnnl::primitive_attr attr;
  attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
  return attr;
}

// Runs `p` with a scratchpad of its own (a fresh buffer per call, usually empty or small).
template <class Primitive>
void run(const Prepared<Primitive>& p, std::unordered_map<int, dnnl::memory> args) {
  at::Tensor buffer;
  if (p.scratchpad.get_size() > 0) {
    buffer = at::empty({static_cast<std::int64_t>(p.scratchpad.get_size())}, at::kByte);
    args.emplace(DNNL_ARG_SCRATCHPAD, dnnl::memory(p.scratchpad, cpu_engine(), buffer.data_ptr()));
  }
  dnnl::stream stream(cpu_engine());
  p.primitive.execute(stream, args);
  stream.wait();
}

}  // namespace

struct PackedLinear::State {
  std::int64_t in = 0, out = 0;
  dt type = dt::f32;     // of the packed weight and of the inputs the primitives take
  at::ScalarType storage = at::kFloat;
  at::Tensor weight_buffer;  // the blocked weight's bytes (ours, so that they can sit on huge pages)
  dnnl::memory weights;  // blocked, chosen by oneDNN for this shape
  dnnl::memory bias;     // [out], undefined without bias
  at::Tensor bias_copy;
  mutable std::mutex mutex;  // guards the primitive caches
  mutable std::map<std::int64_t, Prepared<dnnl::inner_product_forward>> forward;
  mutable std::map<std::int64_t, Prepared<dnnl::inner_product_backward_data>> backward;

  dnnl::inner_product_forward::desc forward_desc(std::int64_t rows, const dnnl::memory::desc& w, dnnl::prop_kind kind) const {
    const dnnl::memory::desc src({rows, in}, type, tag::ab), dst({rows, out}, dt::f32, tag::ab);
    if (bias_copy.defined())
      return dnnl::inner_product_forward::desc(kind, src, w, dnnl::memory::desc({out}, dt::f32, tag::a), dst);
    return dnnl::inner_product_forward::desc(kind, src, w, dst);
  }

  // The caches hold a copy of each primitive (a handle): callers run it without the lock.
  Prepared<dnnl::inner_product_forward> forward_for(std::int64_t rows) const {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = forward.find(rows);
    if (it == forward.end()) {
      dnnl::inner_product_forward::primitive_desc pd(
          forward_desc(rows, weights.get_desc(), dnnl::prop_kind::forward_inference), user_scratchpad(), cpu_engine());
      it = forward.emplace(rows, Prepared<dnnl::inner_product_forward>{dnnl::inner_product_forward(pd), pd.scratchpad_desc()})
               .first;
    }
    return it->second;
  }

  Prepared<dnnl::inner_product_backward_data> backward_for(std::int64_t rows) const {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = backward.find(rows);
    if (it == backward.end()) {
      dnnl::inner_product_forward::primitive_desc hint(
          forward_desc(rows, weights.get_desc(), dnnl::prop_kind::forward_training), cpu_engine());
      dnnl::inner_product_backward_data::primitive_desc pd(
          dnnl::inner_product_backward_data::desc(dnnl::memory::desc({rows, in}, dt::f32, tag::ab), weights.get_desc(),
                                                  dnnl::memory::desc({rows, out}, type, tag::ab)),
          user_scratchpad(), cpu_engine(), hint);
      if (pd.weights_desc() != weights.get_desc())
        throw std::runtime_error("oneDNN wants another weight layout for the backward pass");
      it = backward
               .emplace(rows, Prepared<dnnl::inner_product_backward_data>{dnnl::inner_product_backward_data(pd),
                                                                           pd.scratchpad_desc()})
               .first;
    }
    return it->second;
  }
};

PackedLinear::PackedLinear(const at::Tensor& weight, const at::Tensor& bias, at::ScalarType storage)
    : state_(std::make_unique<State>()) {
  if (weight.dim() != 2 || weight.scalar_type() != at::kFloat || !weight.device().is_cpu())
    throw std::invalid_argument("PackedLinear needs a float32 CPU weight [out, in]");
  if (storage != at::kFloat && storage != at::kBFloat16)
    throw std::invalid_argument("PackedLinear stores its weight as float32 or bfloat16");
  auto& s = *state_;
  s.storage = storage;
  s.type = storage == at::kBFloat16 ? dt::bf16 : dt::f32;
  s.out = weight.size(0);
  s.in = weight.size(1);
  if (bias.defined()) s.bias_copy = bias.detach().to(at::kFloat).contiguous().clone();
  // The layout oneDNN picks for decision-sized inputs; the same serves any row count (checked
  // when each primitive is made).
  dnnl::inner_product_forward::primitive_desc pd(
      s.forward_desc(32, dnnl::memory::desc({s.out, s.in}, s.type, tag::any), dnnl::prop_kind::forward_inference),
      cpu_engine());
  const auto packed_bytes = static_cast<std::int64_t>(pd.weights_desc().get_size());
  s.weight_buffer = at::empty({packed_bytes + 64}, at::kByte);
  io::advise_huge_pages(s.weight_buffer.data_ptr(), static_cast<std::size_t>(packed_bytes));
  auto* aligned = reinterpret_cast<void*>((reinterpret_cast<std::uintptr_t>(s.weight_buffer.data_ptr()) + 63) / 64 * 64);
  s.weights = dnnl::memory(pd.weights_desc(), cpu_engine(), aligned);
  auto plain_weight = weight.detach().contiguous();
  dnnl::memory plain({{s.out, s.in}, dt::f32, tag::ab}, cpu_engine(), plain_weight.data_ptr<float>());
  dnnl::reorder::primitive_desc reorder_pd(plain, s.weights, user_scratchpad());
  run(Prepared<dnnl::reorder>{dnnl::reorder(reorder_pd), reorder_pd.scratchpad_desc()},
      {{DNNL_ARG_FROM, plain}, {DNNL_ARG_TO, s.weights}});
  if (s.bias_copy.defined()) s.bias = dnnl::memory({{s.out}, dt::f32, tag::a}, cpu_engine(), s.bias_copy.data_ptr<float>());
}

PackedLinear::~PackedLinear() = default;

std::size_t PackedLinear::bytes() const { return state_->weights.get_desc().get_size(); }
at::ScalarType PackedLinear::storage() const { return state_->storage; }

at::Tensor PackedLinear::forward(const at::Tensor& x) const {
  const auto& s = *state_;
  if (x.dim() < 1 || x.size(-1) != s.in) throw std::invalid_argument("PackedLinear: input width differs from the weight's");
  if (x.scalar_type() != at::kFloat) throw std::invalid_argument("PackedLinear: the input is not float32");
  const auto xc = s.storage == at::kFloat ? x.contiguous() : x.to(s.storage).contiguous();
  const auto rows = s.in > 0 ? xc.numel() / s.in : 0;
  auto sizes = x.sizes().vec();
  sizes.back() = s.out;
  auto y = at::empty(sizes, x.options());  // not a view: autograd may attach to it
  if (rows > 0) {
    const auto prim = s.forward_for(rows);
    dnnl::memory src({{rows, s.in}, s.type, tag::ab}, cpu_engine(), xc.data_ptr());
    dnnl::memory dst({{rows, s.out}, dt::f32, tag::ab}, cpu_engine(), y.data_ptr<float>());
    std::unordered_map<int, dnnl::memory> args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, s.weights}, {DNNL_ARG_DST, dst}};
    if (s.bias_copy.defined()) args.emplace(DNNL_ARG_BIAS, s.bias);
    run(prim, std::move(args));
  }
  return y;
}

at::Tensor PackedLinear::backward_input(const at::Tensor& grad_y) const {
  const auto& s = *state_;
  if (grad_y.scalar_type() != at::kFloat) throw std::invalid_argument("PackedLinear: the gradient is not float32");
  const auto gc = s.storage == at::kFloat ? grad_y.contiguous() : grad_y.to(s.storage).contiguous();
  const auto rows = s.out > 0 ? gc.numel() / s.out : 0;
  auto sizes = grad_y.sizes().vec();
  sizes.back() = s.in;
  auto gx = at::empty(sizes, grad_y.options());
  if (rows > 0) {
    const auto prim = s.backward_for(rows);
    dnnl::memory diff_dst({{rows, s.out}, s.type, tag::ab}, cpu_engine(), gc.data_ptr());
    dnnl::memory diff_src({{rows, s.in}, dt::f32, tag::ab}, cpu_engine(), gx.data_ptr<float>());
    run(prim, {{DNNL_ARG_DIFF_DST, diff_dst}, {DNNL_ARG_WEIGHTS, s.weights}, {DNNL_ARG_DIFF_SRC, diff_src}});
  }
  return gx;
}

namespace {

struct MatmulKey {
  std::vector<std::int64_t> a_dims, a_strides, b_dims, b_strides;
  bool operator<(const MatmulKey& o) const {
    return std::tie(a_dims, a_strides, b_dims, b_strides) < std::tie(o.a_dims, o.a_strides, o.b_dims, o.b_strides);
  }
};

std::mutex matmul_mutex;
std::map<MatmulKey, Prepared<dnnl::matmul>>& matmul_cache() {
  static std::map<MatmulKey, Prepared<dnnl::matmul>> cache;
  return cache;
}

}  // namespace

at::Tensor onednn_matmul(const at::Tensor& a, const at::Tensor& b) {
  if (a.dim() != b.dim() || a.dim() < 2 || a.size(-1) != b.size(-2))
    throw std::invalid_argument("onednn_matmul: shapes do not multiply");
  const auto n = a.dim();
  std::vector<std::int64_t> out_dims(a.sizes().begin(), a.sizes().end());
  for (std::int64_t i = 0; i < n - 2; ++i) {
    if (a.size(i) != b.size(i) && a.size(i) != 1 && b.size(i) != 1)
      throw std::invalid_argument("onednn_matmul: batch dimensions do not broadcast");
    out_dims[i] = std::max(a.size(i), b.size(i));
  }
  out_dims[n - 1] = b.size(-1);
  auto out = at::empty(out_dims, a.options());
  if (out.numel() == 0) return out;
  MatmulKey key{a.sizes().vec(), a.strides().vec(), b.sizes().vec(), b.strides().vec()};
  Prepared<dnnl::matmul> prim;
  {
    std::lock_guard<std::mutex> lock(matmul_mutex);
    auto& cache = matmul_cache();
    auto it = cache.find(key);
    if (it == cache.end()) {
      if (cache.size() > 4096) cache.clear();  // bounded: shapes come and go with turn lengths
      dnnl::matmul::primitive_desc pd(
          dnnl::matmul::desc(dnnl::memory::desc(key.a_dims, dt::f32, key.a_strides),
                             dnnl::memory::desc(key.b_dims, dt::f32, key.b_strides),
                             dnnl::memory::desc(out_dims, dt::f32, out.strides().vec())),
          user_scratchpad(), cpu_engine());
      it = cache.emplace(key, Prepared<dnnl::matmul>{dnnl::matmul(pd), pd.scratchpad_desc()}).first;
    }
    prim = it->second;
  }
  dnnl::memory ma({key.a_dims, dt::f32, key.a_strides}, cpu_engine(), a.data_ptr<float>());
  dnnl::memory mb({key.b_dims, dt::f32, key.b_strides}, cpu_engine(), b.data_ptr<float>());
  dnnl::memory mo({out_dims, dt::f32, out.strides().vec()}, cpu_engine(), out.data_ptr<float>());
  run(prim, {{DNNL_ARG_SRC, ma}, {DNNL_ARG_WEIGHTS, mb}, {DNNL_ARG_DST, mo}});
  return out;
}

}  // namespace grpo::nn::detail
