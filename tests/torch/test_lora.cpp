// LoraLinear: PEFT's LoRA arithmetic, switching off, merging, and what trains.

#include "torch_test_util.hpp"

#include <grpo/nn/lora.hpp>

#include <torch/csrc/autograd/grad_mode.h>

using grpo::nn::LoraLinear;
using grpo::nn::LoraOptions;
using grpo::test::max_abs_diff;

TEST_CASE("a plain LoraLinear is torch::nn::Linear: names and output") {
  torch::manual_seed(0);
  LoraLinear lin(6, 4);
  const auto names = lin->named_parameters();
  CHECK(names.size() == 2);
  CHECK(names.contains("weight"));
  CHECK(names.contains("bias"));
  auto x = torch::randn({3, 6});
  CHECK(at::equal(lin(x), torch::linear(x, lin->weight, lin->bias)));
  LoraLinear no_bias(6, 4, /*bias=*/false);
  CHECK(no_bias->named_parameters().size() == 1);
}

TEST_CASE("scaling is alpha / r, or alpha / sqrt(r) with rsLoRA") {
  CHECK(LoraOptions(8).alpha(16).scaling() == doctest::Approx(2.0));
  CHECK(LoraOptions(4).alpha(8).use_rslora(true).scaling() == doctest::Approx(4.0));
  CHECK_THROWS_AS(LoraOptions(0).scaling(), std::invalid_argument);
}

TEST_CASE("a fresh adapter (B = 0) and a switched-off adapter give exactly the base output") {
  torch::manual_seed(1);
  LoraLinear lin(8, 5);
  auto x = torch::randn({2, 3, 8});
  const auto base = lin(x);
  lin->add_adapter(LoraOptions(4).alpha(8));
  CHECK(lin->named_parameters().contains("lora_A.weight"));
  CHECK(lin->named_parameters().contains("lora_B.weight"));
  CHECK(lin->lora_A->weight.sizes() == at::IntArrayRef({4, 8}));
  CHECK(lin->lora_B->weight.sizes() == at::IntArrayRef({5, 4}));
  CHECK(lin->lora_B->weight.abs().sum().item<float>() == 0.0f);
  CHECK(lin->lora_A->weight.abs().sum().item<float>() > 0.0f);  // Kaiming-uniform, not zero
  // Kaiming-uniform with a = sqrt(5) on fan_in 8: bound = sqrt(6 / ((1 + 5) * 8)) = 1 / sqrt(8).
  CHECK(lin->lora_A->weight.abs().max().item<double>() <= 1.0 / std::sqrt(8.0) + 1e-7);
  // The frozen weight may go through other kernels than the trainable one did (grpo::nn::linear):
  // the same to float rounding, and exactly the frozen base product.
  CHECK(max_abs_diff(lin(x), base) <= 1e-6);
  const auto frozen_base = grpo::nn::linear(x, lin->weight, lin->bias);
  CHECK(at::equal(lin(x), frozen_base));

  {
    torch::NoGradGuard no_grad;
    lin->lora_B->weight.normal_();
  }
  const auto adapted = lin(x);
  CHECK(max_abs_diff(adapted, base) > 1e-3);
  // Hand-computed: base + (x A^T) B^T * alpha / r.
  const auto expected = base + torch::matmul(torch::matmul(x, lin->lora_A->weight.t()), lin->lora_B->weight.t()) * 2.0;
  CHECK(max_abs_diff(adapted, expected) <= 1e-5);

  lin->set_adapter_enabled(false);
  CHECK(at::equal(lin(x), frozen_base));
  lin->set_adapter_enabled(true);
  CHECK(at::equal(lin(x), adapted));
}

TEST_CASE("merge folds the adapter into the weight; unmerge restores the weight exactly") {
  torch::manual_seed(2);
  LoraLinear lin(8, 5);
  lin->add_adapter(LoraOptions(2).alpha(4));
  {
    torch::NoGradGuard no_grad;
    lin->lora_B->weight.normal_();
  }
  auto x = torch::randn({4, 8});
  const auto adapted = lin(x);
  const auto original = lin->weight.clone();
  lin->merge();
  CHECK(lin->merged());
  CHECK(max_abs_diff(lin->weight, original + lin->delta_weight()) <= 1e-6);
  CHECK(max_abs_diff(lin(x), adapted) <= 1e-5);
  CHECK_THROWS_AS(lin->set_adapter_enabled(false), std::logic_error);
  lin->unmerge();
  CHECK_FALSE(lin->merged());
  CHECK(at::equal(lin->weight, original));
  CHECK(at::equal(lin(x), adapted));
}

TEST_CASE("with an adapter only lora_A and lora_B receive gradients") {
  torch::manual_seed(3);
  LoraLinear lin(8, 5);
  lin->add_adapter(LoraOptions(4));
  CHECK_FALSE(lin->weight.requires_grad());
  CHECK_FALSE(lin->bias.requires_grad());
  lin(torch::randn({3, 8})).pow(2).sum().backward();
  CHECK_FALSE(lin->weight.grad().defined());
  CHECK_FALSE(lin->bias.grad().defined());
  CHECK(lin->lora_A->weight.grad().defined());  // B = 0 makes dA zero, but it is computed
  REQUIRE(lin->lora_B->weight.grad().defined());
  CHECK(lin->lora_B->weight.grad().abs().sum().item<float>() > 0.0f);

  lin->remove_adapter();
  CHECK_FALSE(lin->has_adapter());
  CHECK(lin->named_parameters().size() == 2);
  CHECK(lin->weight.requires_grad());
  lin->add_adapter(LoraOptions(4));
  CHECK_THROWS_AS(lin->add_adapter(LoraOptions(4)), std::logic_error);
}

TEST_CASE("dropout applies to the LoRA branch only, and only in training") {
  torch::manual_seed(4);
  LoraLinear lin(16, 16);
  lin->add_adapter(LoraOptions(4).dropout(0.5));
  {
    torch::NoGradGuard no_grad;
    lin->lora_B->weight.normal_();
  }
  auto x = torch::randn({8, 16});
  lin->eval();
  const auto a = lin(x), b = lin(x);
  CHECK(at::equal(a, b));
  lin->train();
  CHECK_FALSE(at::equal(lin(x), lin(x)));
  lin->set_adapter_enabled(false);
  CHECK(at::equal(lin(x), grpo::nn::linear(x, lin->weight, lin->bias)));
}
