// Parity of the DeBERTa-v3 encoder with Hugging Face transformers 4.27.1 on the committed fixture.

#include "torch_test_util.hpp"

#include <grpo/io/safetensors.hpp>
#include <grpo/io/token_batch_json.hpp>
#include <grpo/model/deberta.hpp>

#include <nlohmann/json.hpp>

#include <iostream>

using namespace grpo;
using grpo::test::deberta_fixture;
using grpo::test::max_abs_diff;

namespace {

struct Fixture {
  model::DebertaConfig config = model::load_deberta_config(deberta_fixture("config.json"));
  model::DebertaModel model{config};
  io::TensorMap expected = io::load_tensors(deberta_fixture("expected.safetensors"));
  io::TensorMap debug = io::load_tensors(deberta_fixture("debug.safetensors"));
  at::Tensor ids, mask;

  Fixture() {
    model::load_encoder_weights(*model, io::SafetensorsFile::open(deberta_fixture("model.safetensors")));
    model->eval();
    const auto batch = io::read_token_batch_json(deberta_fixture("inputs.json"));
    ids = at::tensor(batch.input_ids, at::kLong).view({batch.batch, batch.length});
    mask = at::tensor(batch.attention_mask, at::kLong).view({batch.batch, batch.length});
  }
};

}  // namespace

TEST_CASE("relative position buckets equal Hugging Face's for three configurations") {
  const auto j = nlohmann::json::parse(grpo::test::read_file(deberta_fixture("relative_buckets.json")));
  REQUIRE(j.size() == 3);
  for (const auto& [name, cfg] : j.items()) {
    CAPTURE(name);
    const auto buckets = cfg["position_buckets"].get<std::int64_t>();
    const auto max_rel = cfg["max_relative_positions"].get<std::int64_t>();
    const auto& r = cfg["relative_position"];
    const auto& expected_bucket = cfg["bucket"];
    const auto& expected_index = cfg["c2p_index"];
    REQUIRE(r.size() == expected_bucket.size());
    std::size_t mismatches = 0;
    for (std::size_t i = 0; i < r.size(); ++i) {
      const auto b = model::log_bucket_position(r[i].get<std::int64_t>(), buckets, max_rel);
      const auto idx = std::clamp<std::int64_t>(b + buckets, 0, 2 * buckets - 1);
      mismatches += b != expected_bucket[i].get<std::int64_t>();
      mismatches += idx != expected_index[i].get<std::int64_t>();
    }
    CHECK(mismatches == 0);
  }
}

TEST_CASE("build_relative_position matches the fixture's relative_pos") {
  Fixture f;
  const auto L = f.ids.size(1);
  auto rel = model::build_relative_position(L, L, f.config.position_buckets, f.config.max_relative());
  CHECK(at::equal(rel, f.debug.at("relative_pos").squeeze(0)));
}

TEST_CASE("encoder hidden states, attention and pooling match Hugging Face") {
  Fixture f;
  torch::NoGradGuard no_grad;
  const auto out = f.model->forward(f.ids, f.mask);
  REQUIRE(out.hidden_states.size() == static_cast<std::size_t>(f.config.num_hidden_layers + 1));

  // Every position, padded ones included: the XSoftmax of 4.27.1 is reproduced exactly.
  double worst = 0;
  for (std::size_t k = 0; k < out.hidden_states.size(); ++k) {
    const auto d = max_abs_diff(out.hidden_states[k], f.expected.at("hidden_states." + std::to_string(k)));
    CAPTURE(k);
    CHECK(d <= 1e-5);
    worst = std::max(worst, d);
  }
  const auto d_last = max_abs_diff(out.last_hidden_state, f.expected.at("last_hidden_state"));
  CHECK(d_last <= 1e-5);
  // Real-token positions alone (what newer transformers releases still agree on).
  const auto m = f.mask.unsqueeze(-1).to(at::kFloat);
  CHECK(max_abs_diff(out.last_hidden_state * m, f.expected.at("last_hidden_state") * m) <= 1e-5);
  const auto pooled = model::mean_pool(out.last_hidden_state, f.mask);
  const auto d_pool = max_abs_diff(pooled, f.expected.at("mean_pooled"));
  CHECK(d_pool <= 1e-5);

  auto ctx = f.model->encoder->make_context(f.mask);
  CHECK(max_abs_diff(ctx.rel_embeddings, f.debug.at("rel_embeddings_normed")) <= 1e-5);
  at::Tensor x = out.hidden_states[0];
  for (std::int64_t k = 0; k < f.config.num_hidden_layers; ++k) {
    at::Tensor probs;
    x = f.model->encoder->layer_at(k)->forward(x, ctx, &probs);
    CAPTURE(k);
    CHECK(max_abs_diff(probs, f.debug.at("attention_probs." + std::to_string(k))) <= 1e-5);
  }
  std::cout << "parity: max |diff| hidden_states " << worst << ", last_hidden_state " << d_last << ", mean_pooled "
            << d_pool << "\n";
}

TEST_CASE("gradient of sum(mean_pooled^2) w.r.t. layer 1 query_proj matches Hugging Face") {
  Fixture f;
  for (auto& p : f.model->parameters()) p.set_requires_grad(false);
  auto weight = f.model->encoder->layer_at(1)->attention->self->query_proj->weight;
  weight.set_requires_grad(true);
  const auto out = f.model->forward(f.ids, f.mask);
  auto loss = model::mean_pool(out.last_hidden_state, f.mask).pow(2).sum();
  loss.backward();
  const auto& expected = f.expected.at("grad.query_proj.layer1");
  const double rel = max_abs_diff(weight.grad(), expected) / expected.abs().max().item<double>();
  CHECK(rel <= 1e-4);
  CHECK(loss.item<double>() == doctest::Approx(f.expected.at("grad.loss").item<double>()).epsilon(1e-5));
  std::cout << "parity: gradient relative error " << rel << "\n";
}
