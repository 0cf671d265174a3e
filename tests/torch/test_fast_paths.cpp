// The fast paths give the straightforward results: cached relative projections and only the used
// relative rows (what decisions do) against every projection over all 2S rows; oneDNN kernels
// against BLAS, forward and backward; loading a checkpoint without a second copy.

#include "small_policy.hpp"
#include "torch_test_util.hpp"

#include <grpo/io/safetensors.hpp>
#include <grpo/io/tensor_io.hpp>
#include <grpo/nn/lora.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/emotion_policy.hpp>
#include <grpo/runtime.hpp>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <filesystem>

using grpo::test::adapted_policy;
using grpo::test::max_abs_diff;
using grpo::test::small_config;

namespace {

struct KernelsGuard {
  explicit KernelsGuard(grpo::MatmulKernels k) { grpo::set_matmul_kernels(k); }
  ~KernelsGuard() { grpo::set_matmul_kernels(grpo::MatmulKernels::kAuto); }
};

}  // namespace

TEST_CASE("cached projections over the used relative rows give the probabilities of the straightforward way") {
  auto p = adapted_policy(3);
  auto& encoder = *p->deberta->encoder;
  const auto first = grpo::policy::first_adapted_layer(*p);
  REQUIRE(first == 1);
  torch::NoGradGuard no_grad;
  const auto projections = encoder.relative_projections();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(11);
  for (const std::int64_t L : {2, 5, 17, 40}) {
    CAPTURE(L);
    auto ids = at::randint(3, 120, {2, L}, gen, at::TensorOptions().dtype(at::kLong));
    auto mask = at::ones({2, L}, at::kLong);
    mask[1].slice(0, L / 2).fill_(0);  // a padded row too
    auto ctx = encoder.make_context(mask);
    CHECK(ctx.rel_count <= std::min<std::int64_t>(2 * L - 1, 32));
    CHECK(ctx.rel_index.min().item<std::int64_t>() == 0);
    CHECK(ctx.rel_index.max().item<std::int64_t>() == ctx.rel_count - 1);

    const auto cached = at::softmax(p->logits_from(p->hidden_below(ids, mask, first, projections), mask, first, projections), -1);
    encoder.set_use_all_relative_rows(true);
    CHECK(encoder.make_context(mask).rel_count == 32);
    const auto naive = at::softmax(p->forward(ids, mask), -1);
    encoder.set_use_all_relative_rows(false);
    CHECK(max_abs_diff(cached, naive) <= 1e-5);
    // The reference (adapters off) the same way.
    grpo::policy::AdaptersOff off(*p);
    const auto ref_cached = at::softmax(p->logits_from(p->hidden_below(ids, mask, first), mask, first), -1);
    encoder.set_use_all_relative_rows(true);
    const auto ref_naive = at::softmax(p->forward(ids, mask), -1);
    encoder.set_use_all_relative_rows(false);
    CHECK(max_abs_diff(ref_cached, ref_naive) <= 1e-5);
    CHECK(max_abs_diff(ref_cached, cached) > 1e-4);  // the adapters do change something
  }
}

TEST_CASE("relative projections from the frozen ones plus the adapters' branches equal those computed whole") {
  auto p = adapted_policy(5);
  auto& encoder = *p->deberta->encoder;
  const auto first = grpo::policy::first_adapted_layer(*p);
  std::vector<grpo::model::RelativeProjections> frozen;
  {
    grpo::policy::AdaptersOff off(*p);
    frozen = encoder.relative_projections();
  }
  const auto whole = encoder.relative_projections();
  const auto added = encoder.relative_projections(first, frozen);
  REQUIRE(added.size() == whole.size());
  for (std::size_t i = 0; i < whole.size(); ++i) {
    CAPTURE(i);
    // The same products, the branch added the same way: equal to the bit.
    CHECK(at::equal(added[i].pos_key, whole[i].pos_key));
    CHECK(at::equal(added[i].pos_query, whole[i].pos_query));
    const bool adapted = static_cast<std::int64_t>(i) >= first;
    CHECK(at::equal(added[i].pos_key, frozen[i].pos_key) == !adapted);  // the adapters change the adapted layers'
  }
  CHECK_THROWS_WITH_AS(encoder.relative_projections(first, {}), "relative_projections: no frozen projections for layer 0",
                       std::invalid_argument);
}

TEST_CASE("matmul kernels: names, and oneDNN and BLAS agree forward and in the adapters' gradients") {
  CHECK(grpo::parse_matmul_kernels("auto") == grpo::MatmulKernels::kAuto);
  CHECK(grpo::parse_matmul_kernels("blas") == grpo::MatmulKernels::kBlas);
  CHECK(grpo::parse_matmul_kernels("onednn") == grpo::MatmulKernels::kOneDnn);
  CHECK_THROWS_WITH_AS(grpo::parse_matmul_kernels("mkl"), "unknown matmul kernels 'mkl' (use auto, blas or onednn)",
                       std::invalid_argument);
  CHECK(grpo::matmul_kernels() != grpo::MatmulKernels::kAuto);
  if (!at::hasMKLDNN()) return;

  auto p = adapted_policy(5);
  const auto first = grpo::policy::first_adapted_layer(*p);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(13);
  auto ids = at::randint(3, 120, {3, 9}, gen, at::TensorOptions().dtype(at::kLong));
  auto mask = at::ones({3, 9}, at::kLong);
  const auto params = grpo::policy::adapter_parameters(*p);
  auto run = [&](grpo::MatmulKernels k) {
    KernelsGuard guard(k);
    at::Tensor hidden;
    {
      torch::NoGradGuard no_grad;
      hidden = p->hidden_below(ids, mask, first);
    }
    auto logp = at::log_softmax(p->logits_from(hidden, mask, first), -1);
    for (auto& t : params) t.mutable_grad() = at::Tensor();
    (logp[0][1] + logp[1][4] - logp[2][0]).backward();
    std::vector<at::Tensor> grads;
    for (auto& t : params) grads.push_back(t.grad().clone());
    return std::make_pair(logp.detach(), grads);
  };
  const auto [logp_blas, grad_blas] = run(grpo::MatmulKernels::kBlas);
  const auto [logp_dnn, grad_dnn] = run(grpo::MatmulKernels::kOneDnn);
  CHECK(max_abs_diff(logp_blas, logp_dnn) <= 1e-5);
  REQUIRE(grad_blas.size() == grad_dnn.size());
  double worst = 0;
  for (std::size_t i = 0; i < grad_blas.size(); ++i) {
    const double scale = std::max(1e-3, grad_blas[i].abs().max().item<double>());
    worst = std::max(worst, max_abs_diff(grad_blas[i], grad_dnn[i]) / scale);
  }
  CHECK(worst <= 1e-4);
  // A linear layer whose weight trains keeps at::linear (oneDNN gets no weight gradient here).
  KernelsGuard guard(grpo::MatmulKernels::kOneDnn);
  grpo::nn::LoraLinear lin(6, 4);
  auto x = torch::randn({3, 6});
  CHECK(at::equal(lin(x), torch::linear(x, lin->weight, lin->bias)));
}

TEST_CASE("copy_tensor_into loads straight into a tensor, converting, and the file stays readable") {
  grpo::test::TempDir dir;
  const auto path = (dir / "w.safetensors").string();
  auto a = at::randn({300, 700});  // more than a page
  auto h = at::randn({5, 3}).to(at::kHalf);
  grpo::io::save_tensors(path, {{"a", a}, {"h", h}});
  const auto file = grpo::io::SafetensorsFile::open(path);
  auto dst = at::empty({300, 700});
  grpo::io::copy_tensor_into(file, file.tensor("a"), dst);
  CHECK(at::equal(dst, a));
  auto dst2 = at::empty({300, 700});
  grpo::io::copy_tensor_into(file, file.tensor("a"), dst2);  // released pages are read again
  CHECK(at::equal(dst2, a));
  auto hf = at::empty({5, 3});
  grpo::io::copy_tensor_into(file, file.tensor("h"), hf);
  CHECK(at::equal(hf, h.to(at::kFloat)));
  auto wrong = at::empty({3, 5});
  CHECK_THROWS_AS(grpo::io::copy_tensor_into(file, file.tensor("h"), wrong), std::runtime_error);
}

TEST_CASE("copy_tensor_into copies a large table slice by slice, converting, to the same values") {
  grpo::test::TempDir dir;
  const auto path = (dir / "big.safetensors").string();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  auto big = at::randn({5000, 1024}, gen);  // 20 MB: two slices of at most 16 MB
  grpo::io::save_tensors(path, {{"big", big}});
  const auto file = grpo::io::SafetensorsFile::open(path);
  auto exact = at::empty({5000, 1024});
  grpo::io::copy_tensor_into(file, file.tensor("big"), exact);
  CHECK(at::equal(exact, big));
  auto half = at::empty({5000, 1024}, at::kHalf);
  grpo::io::copy_tensor_into(file, file.tensor("big"), half);
  CHECK(at::equal(half, big.to(at::kHalf)));
  // Advice on ranges outside the data changes nothing.
  file.prefetch(file.tensor("big"), 1u << 30, 4096);
  file.release(file.tensor("big"), 0, 0);
  grpo::io::advise_huge_pages(nullptr, 1u << 30);
  CHECK(at::equal(exact, big));
}

TEST_CASE("packed frozen weights give the unpacked results, forward and in the adapters' gradients") {
  if (!at::hasMKLDNN()) return;
  KernelsGuard guard(grpo::MatmulKernels::kOneDnn);
  auto p = adapted_policy(7);
  const auto first = grpo::policy::first_adapted_layer(*p);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(17);
  auto ids = at::randint(3, 120, {2, 11}, gen, at::TensorOptions().dtype(at::kLong));
  auto mask = at::ones({2, 11}, at::kLong);
  const auto params = grpo::policy::adapter_parameters(*p);
  auto run = [&] {
    at::Tensor hidden;
    {
      torch::NoGradGuard no_grad;
      hidden = p->hidden_below(ids, mask, first);
    }
    auto logp = at::log_softmax(p->logits_from(hidden, mask, first), -1);
    for (auto& t : params) t.mutable_grad() = at::Tensor();
    (logp[0][2] - logp[1][5]).backward();
    std::vector<at::Tensor> grads;
    for (auto& t : params) grads.push_back(t.grad().clone());
    return std::make_pair(logp.detach(), grads);
  };
  const auto [logp_plain, grad_plain] = run();
  const auto bytes = grpo::policy::pack_frozen_weights(*p);
  // 3 layers x (4 x 32x32 + 2 x 32x64) floats: every frozen product of the encoder.
  CHECK(bytes == 3 * (4 * 32 * 32 + 2 * 32 * 64) * sizeof(float));
  auto q = p->deberta->encoder->layer_at(0)->attention->self->query_proj;
  CHECK(q->packed());
  const auto [logp_packed, grad_packed] = run();
  CHECK(max_abs_diff(logp_plain, logp_packed) <= 1e-5);
  for (std::size_t i = 0; i < grad_plain.size(); ++i) {
    const double scale = std::max(1e-3, grad_plain[i].abs().max().item<double>());
    CHECK(max_abs_diff(grad_plain[i], grad_packed[i]) / scale <= 1e-4);
  }
  // A weight changed after packing is used as it is now (the packed copy is stale, not used).
  auto x = at::randn({4, 32}, gen);
  {
    torch::NoGradGuard no_grad;
    q->weight.mul_(2.0);
  }
  torch::NoGradGuard no_grad;
  CHECK(max_abs_diff(q->base_forward(x), at::linear(x, q->weight, q->bias)) <= 1e-5);
  CHECK(q->pack());
  CHECK(max_abs_diff(q->base_forward(x), at::linear(x, q->weight, q->bias)) <= 1e-5);
  // Weights that train are never packed; nor with BLAS kernels.
  grpo::nn::LoraLinear trainable(8, 4);
  CHECK_FALSE(trainable->pack());
  grpo::set_matmul_kernels(grpo::MatmulKernels::kBlas);
  CHECK_FALSE(q->pack());
  CHECK_FALSE(q->packed());
}

TEST_CASE("bfloat16 packs hold half the bytes and compute the products of the bfloat16-rounded operands") {
  if (!at::hasMKLDNN()) return;
  KernelsGuard guard(grpo::MatmulKernels::kOneDnn);
  grpo::nn::LoraLinear lin(256, 128);
  lin->weight.set_requires_grad(false);
  lin->bias.set_requires_grad(false);
  REQUIRE(lin->pack(grpo::Precision::kFloat32));
  const auto f32_bytes = lin->packed_bytes();
  CHECK(f32_bytes == 256 * 128 * sizeof(float));
  REQUIRE(lin->pack(grpo::Precision::kBFloat16));
  CHECK(lin->packed_precision() == grpo::Precision::kBFloat16);
  CHECK(lin->packed_bytes() * 2 == f32_bytes);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(5);
  auto x = at::randn({7, 256}, gen);
  const auto round = [](const at::Tensor& t) { return t.to(at::kBFloat16).to(at::kFloat); };
  at::Tensor y;
  {
    torch::NoGradGuard no_grad;
    y = lin->base_forward(x);
    // Exactly the float32 product of the rounded input and weight (float32 accumulation), bias in float32 ...
    CHECK(max_abs_diff(y, at::linear(round(x), round(lin->weight), lin->bias)) <= 1e-4);
    // ... which is not the float32 layer's result.
    CHECK(max_abs_diff(y, at::linear(x, lin->weight, lin->bias)) > 1e-4);
  }
  // The input's gradient comes from the same bfloat16 weight.
  auto xg = x.clone().set_requires_grad(true);
  auto gy = at::randn({7, 128}, gen);
  (lin->base_forward(xg) * gy).sum().backward();
  CHECK(max_abs_diff(xg.grad(), at::matmul(round(gy), round(lin->weight))) <= 1e-4);
  // Once the dense weight is gone the precision cannot change.
  lin->release_dense_weight();
  CHECK(lin->pack(grpo::Precision::kBFloat16));
  CHECK_THROWS_AS(lin->pack(grpo::Precision::kFloat32), std::logic_error);
  CHECK(grpo::parse_precision("bfloat16") == grpo::Precision::kBFloat16);
  CHECK_THROWS_WITH_AS(grpo::parse_precision("int8"), "unknown precision 'int8' (use float32 or bfloat16)", std::invalid_argument);
}

TEST_CASE("nn::matmul through oneDNN equals torch::matmul on permuted, transposed and broadcast views") {
  KernelsGuard guard(grpo::MatmulKernels::kOneDnn);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({2, 7, 4, 8});             // [B, L, nh, d]
  auto q = x.permute({0, 2, 1, 3});                // [B, nh, L, d], not contiguous
  auto k = torch::randn({2, 4, 7, 8});
  CHECK(max_abs_diff(grpo::nn::matmul(q, k.transpose(-1, -2)), torch::matmul(q, k.transpose(-1, -2))) <= 1e-5);
  auto r = torch::randn({1, 4, 13, 8}).narrow(2, 3, 9);  // shared over the batch, a row window
  CHECK(max_abs_diff(grpo::nn::matmul(q, r.transpose(-1, -2)), torch::matmul(q, r.transpose(-1, -2))) <= 1e-5);
  auto e = torch::randn({1, 4, 8, 5}).expand({2, 4, 8, 5});  // stride 0: falls back, same result
  CHECK(max_abs_diff(grpo::nn::matmul(q, e), torch::matmul(q, e)) <= 1e-5);
  CHECK(grpo::nn::matmul(q, k.transpose(-1, -2)).sizes() == at::IntArrayRef({2, 4, 7, 7}));
}

TEST_CASE("nn::matmul's gradients through oneDNN equal torch::matmul's, broadcast batch dimensions summed") {
  KernelsGuard guard(grpo::MatmulKernels::kOneDnn);
  torch::manual_seed(3);
  auto x = torch::randn({2, 7, 4, 8}).set_requires_grad(true);  // q = x permuted: not contiguous
  auto r = torch::randn({1, 4, 13, 8}).set_requires_grad(true);  // shared over the batch, a row window
  auto v = torch::randn({2, 4, 7, 8}).set_requires_grad(true);
  const auto w = torch::randn({2, 4, 7, 9});  // weights of the loss: every output counts differently
  auto loss_with = [&](auto&& product) {
    const auto q = x.permute({0, 2, 1, 3});
    const auto scores = product(q, r.narrow(2, 3, 9).transpose(-1, -2));  // [2, 4, 7, 9]
    const auto probs = torch::softmax(scores.narrow(3, 0, 7), -1);    // [2, 4, 7, 7]
    return (scores * w).sum() + product(probs, v).pow(2).sum();
  };
  loss_with([](const at::Tensor& a, const at::Tensor& b) { return grpo::nn::matmul(a, b); }).backward();
  const auto gx = x.grad().clone(), gr = r.grad().clone(), gv = v.grad().clone();
  x.mutable_grad().reset();
  r.mutable_grad().reset();
  v.mutable_grad().reset();
  loss_with([](const at::Tensor& a, const at::Tensor& b) { return torch::matmul(a, b); }).backward();
  CHECK(max_abs_diff(gx, x.grad()) <= 1e-4);
  CHECK(max_abs_diff(gr, r.grad()) <= 1e-4);
  CHECK(max_abs_diff(gv, v.grad()) <= 1e-4);
  CHECK(gr.abs().sum().item<double>() > 0);
  // A gradient that arrives expanded (of a plain sum) is made real before it reaches oneDNN.
  auto a = torch::randn({2, 3, 5}).set_requires_grad(true);
  auto b = torch::randn({2, 5, 4}).set_requires_grad(true);
  grpo::nn::matmul(a, b).sum().backward();
  CHECK(max_abs_diff(a.grad(), torch::ones({2, 3, 4}).matmul(b.transpose(-1, -2))) <= 1e-5);
  CHECK(max_abs_diff(b.grad(), a.transpose(-1, -2).matmul(torch::ones({2, 3, 4}))) <= 1e-5);
}

TEST_CASE("token packing: the layers on the real tokens alone give the padded batch's values") {
  const auto mask = at::tensor({1, 1, 1, 0, 1, 1, 0, 0, 1, 1, 1, 1}, at::kLong).view({3, 4});
  const auto packing = grpo::model::pack_tokens(mask);
  CHECK(packing.tokens() == 9);
  CHECK(packing.saves_rows());
  CHECK(at::equal(packing.index, at::tensor({0, 1, 2, 4, 5, 8, 9, 10, 11}, at::kLong)));
  auto gen = at::make_generator<at::CPUGeneratorImpl>(19);
  const auto x = at::randn({3, 4, 5}, gen);
  CHECK(at::equal(packing.unpack(packing.pack(x)), x * mask.unsqueeze(-1).to(at::kFloat)));
  CHECK_FALSE(grpo::model::pack_tokens(at::ones({2, 3}, at::kLong)).saves_rows());
  CHECK_THROWS_AS(packing.pack(at::zeros({3, 5, 5})), std::invalid_argument);
  CHECK_THROWS_AS(packing.unpack(at::zeros({8, 5})), std::invalid_argument);
  CHECK_THROWS_AS(grpo::model::pack_tokens(at::ones({3}, at::kLong)), std::invalid_argument);

  for (const auto kernels : {grpo::MatmulKernels::kBlas, grpo::MatmulKernels::kOneDnn}) {
    if (kernels == grpo::MatmulKernels::kOneDnn && !at::hasMKLDNN()) continue;
    CAPTURE(grpo::matmul_kernels_name(kernels));
    KernelsGuard guard(kernels);
    auto p = adapted_policy(13);
    auto& encoder = *p->deberta->encoder;
    torch::NoGradGuard no_grad;
    auto ids = at::randint(3, 120, {3, 4}, gen, at::TensorOptions().dtype(at::kLong));
    auto embedded = p->deberta->embeddings->forward(ids, mask);
    const auto ctx = encoder.make_context(mask);
    const auto padded = encoder.forward_layers(embedded, ctx, 0, 3);
    const auto packed = encoder.forward_layers_packed(packing.pack(embedded), ctx, packing, 0, 3);
    CHECK(max_abs_diff(packing.unpack(packed), padded * mask.unsqueeze(-1).to(at::kFloat)) <= 1e-5);
    // hidden_below packs a batch with padding: each turn's rows are those of its forward alone.
    const auto below = p->hidden_below(ids, mask, 2);
    for (std::int64_t b = 0; b < 3; ++b) {
      const auto n = mask[b].sum().item<std::int64_t>();
      const auto alone = p->hidden_below(ids[b].slice(0, 0, n).unsqueeze(0), at::ones({1, n}, at::kLong), 2);
      CHECK(max_abs_diff(below[b].slice(0, 0, n), alone[0]) <= 1e-5);
    }
    CHECK_THROWS_AS(encoder.forward_layers_packed(packing.pack(embedded), ctx, packing, 2, 4), std::out_of_range);

    // An update's pass (logits_from with gradients) on the packed rows: the adapters' gradients of
    // the whole padded forward.
    torch::AutoGradMode grad(true);
    const auto params = grpo::policy::adapter_parameters(*p);
    const auto first = grpo::policy::first_adapted_layer(*p);
    auto gradients = [&](bool packed) {
      at::Tensor hidden;
      {
        torch::NoGradGuard frozen;
        hidden = p->hidden_below(ids, mask, first);
      }
      const auto logits = packed ? p->logits_from(hidden, mask, first) : p->forward(ids, mask);
      const auto logp = at::log_softmax(logits, -1);
      for (auto& t : params) t.mutable_grad() = at::Tensor();
      (logp[0][1] + logp[1][4] - logp[2][0]).backward();
      std::vector<at::Tensor> grads;
      for (auto& t : params) grads.push_back(t.grad().clone());
      return grads;
    };
    const auto packed_grads = gradients(true), padded_grads = gradients(false);
    for (std::size_t i = 0; i < params.size(); ++i) {
      const double scale = std::max(1e-3, padded_grads[i].abs().max().item<double>());
      CHECK(max_abs_diff(packed_grads[i], padded_grads[i]) / scale <= 1e-4);
    }
  }
}

namespace {
// A policy on `base`'s frozen tensors (the same storage, as grpo serve's users have) with adapters
// and a head copy of its own; with oneDNN kernels, base's packed copies too.
grpo::policy::EmotionPolicy on_base(grpo::policy::EmotionPolicyImpl& base, std::uint64_t seed) {
  auto p = adapted_policy(seed);
  torch::NoGradGuard no_grad;
  const auto mine = base.named_parameters();
  for (auto& item : p->named_parameters()) {
    const auto& name = item.key();
    if (name.find("lora_") == std::string::npos && name.find("trainable_classifier") == std::string::npos)
      item.value().set_data(mine[name]);
  }
  const auto base_layers = base.lora_layers();
  auto layers = p->lora_layers();
  for (std::size_t i = 0; i < layers.size(); ++i)
    if (base_layers[i].second->packed()) layers[i].second->share_pack(*base_layers[i].second);
  return p;
}
}  // namespace

TEST_CASE("logits_across: users on one base, each over its own rows, get their own logits_from's logits") {
  for (const auto kernels : {grpo::MatmulKernels::kBlas, grpo::MatmulKernels::kOneDnn}) {
    if (kernels == grpo::MatmulKernels::kOneDnn && !at::hasMKLDNN()) continue;
    CAPTURE(grpo::matmul_kernels_name(kernels));
    KernelsGuard guard(kernels);
    auto ann = adapted_policy(21);
    const auto first = grpo::policy::first_adapted_layer(*ann);
    CHECK((grpo::policy::pack_frozen_weights(*ann, first) > 0) == (kernels == grpo::MatmulKernels::kOneDnn));
    auto ben = on_base(*ann, 22), cleo = on_base(*ann, 23);
    torch::NoGradGuard no_grad;
    auto gen = at::make_generator<at::CPUGeneratorImpl>(29);
    auto ids = at::randint(3, 120, {4, 9}, gen, at::TensorOptions().dtype(at::kLong));
    auto mask = at::ones({4, 9}, at::kLong);
    mask[0].slice(0, 6).fill_(0);
    mask[2].slice(0, 3).fill_(0);
    const auto hidden = ann->hidden_below(ids, mask, first);
    const auto p_ann = ann->deberta->encoder->relative_projections(first);
    const auto p_ben = ben->deberta->encoder->relative_projections(first);
    // ann rows 0-1, ben row 2 (3 tokens: its own batch is cut to them), cleo row 3 without cached projections.
    const auto got = grpo::policy::logits_across({{ann.get(), &p_ann, 0, 2}, {ben.get(), &p_ben, 2, 1}, {cleo.get(), nullptr, 3, 1}},
                                                 hidden, mask, first);
    REQUIRE(got.size() == 3);
    const auto own = [&](grpo::policy::EmotionPolicy& p, std::int64_t begin, std::int64_t count) {
      return p->logits_from(hidden.narrow(0, begin, count), mask.narrow(0, begin, count), first);
    };
    CHECK(max_abs_diff(got[0], own(ann, 0, 2)) <= 1e-5);
    CHECK(max_abs_diff(got[1], own(ben, 2, 1)) <= 1e-5);
    CHECK(max_abs_diff(got[2], own(cleo, 3, 1)) <= 1e-5);
    CHECK(max_abs_diff(got[1], own(ann, 2, 1)) > 1e-4);  // ben's adapters, not ann's

    auto stranger = adapted_policy(24);  // a base of its own
    CHECK_THROWS_AS(grpo::policy::logits_across({{ann.get(), &p_ann, 0, 3}, {stranger.get(), nullptr, 3, 1}}, hidden, mask, first),
                    std::invalid_argument);
    CHECK_THROWS_AS(grpo::policy::logits_across({{ann.get(), &p_ann, 0, 3}}, hidden, mask, first), std::invalid_argument);
    CHECK_THROWS_AS(grpo::policy::logits_across({{ann.get(), &p_ann, 1, 3}}, hidden, mask, first), std::invalid_argument);
    {
      torch::AutoGradMode grad(true);
      CHECK_THROWS_AS(grpo::policy::logits_across({{ann.get(), &p_ann, 0, 4}}, hidden, mask, first), std::logic_error);
    }
  }
}
