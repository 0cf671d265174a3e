// Encoder forward latency with random weights (no download needed), batch 1.
//
//   grpo_bench_encoder [--base] [--length L] [--runs N] [--threads T]
//
// --base uses the microsoft/deberta-v3-base shape (12 layers, hidden 768, 12 heads, intermediate
// 3072, vocabulary 128100, 256 buckets); the default is the tiny parity-fixture shape. Prints the
// median and p95 of N timed runs after 3 warm-up runs; every run gets fresh random token ids.

#include <grpo/model/deberta.hpp>
#include <grpo/runtime.hpp>

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  bool base = false;
  std::int64_t length = 32;
  int runs = 20, threads = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&] {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      return std::string(argv[++i]);
    };
    if (a == "--base") base = true;
    else if (a == "--length") length = std::stoll(next());
    else if (a == "--runs") runs = std::stoi(next());
    else if (a == "--threads") threads = std::stoi(next());
    else {
      std::cerr << "usage: grpo_bench_encoder [--base] [--length L] [--runs N] [--threads T]\n";
      return 2;
    }
  }
  grpo::set_num_threads(threads);

  grpo::model::DebertaConfig c;
  c.relative_attention = true;
  c.position_biased_input = false;
  c.c2p = c.p2c = true;
  c.share_att_key = true;
  c.norm_rel_ebd_layer_norm = true;
  if (base) {
    c.vocab_size = 128100; c.hidden_size = 768; c.num_hidden_layers = 12; c.num_attention_heads = 12;
    c.intermediate_size = 3072; c.max_position_embeddings = 512; c.position_buckets = 256;
  } else {
    c.vocab_size = 300; c.hidden_size = 32; c.num_hidden_layers = 2; c.num_attention_heads = 4;
    c.intermediate_size = 64; c.max_position_embeddings = 128; c.position_buckets = 8;
  }
  grpo::model::DebertaModel model(c);
  model->eval();
  torch::NoGradGuard no_grad;

  auto once = [&] {
    auto ids = at::randint(4, c.vocab_size, {1, length}, at::kLong);
    const auto start = std::chrono::steady_clock::now();
    auto out = model->forward(ids);
    (void)out.last_hidden_state.sum().item<float>();
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  };
  for (int i = 0; i < 3; ++i) once();
  std::vector<double> ms;
  for (int i = 0; i < runs; ++i) ms.push_back(once());
  std::sort(ms.begin(), ms.end());
  const auto pct = [&](double q) { return ms[static_cast<std::size_t>(q * (ms.size() - 1))]; };
  std::cout << (base ? "deberta-v3-base" : "tiny") << " shape, L=" << length << ", threads=" << grpo::num_threads()
            << ": median " << pct(0.5) << " ms, p95 " << pct(0.95) << " ms over " << runs << " runs\n";
  return 0;
}
