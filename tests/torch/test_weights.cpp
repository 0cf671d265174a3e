// Strict loading of encoder checkpoints: prefixes, dtypes, missing, mismatched and unexpected keys.

#include "torch_test_util.hpp"

#include <grpo/io/safetensors.hpp>
#include <grpo/io/tensor_io.hpp>
#include <grpo/model/deberta.hpp>

#include <torch/csrc/autograd/grad_mode.h>

using namespace grpo;
using grpo::test::deberta_fixture;
using grpo::test::max_abs_diff;
using grpo::test::TempDir;

namespace {

model::DebertaConfig fixture_config() { return model::load_deberta_config(deberta_fixture("config.json")); }

io::TensorMap fixture_weights() { return io::load_tensors(deberta_fixture("model.safetensors")); }

std::string load_error(const io::TensorMap& tensors) {
  TempDir dir;
  const auto path = (dir / "w.safetensors").string();
  io::save_tensors(path, tensors);
  model::DebertaModel m(fixture_config());
  try {
    model::load_encoder_weights(*m, io::SafetensorsFile::open(path));
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

at::Tensor pooled_output(model::DebertaModel& m) {
  torch::NoGradGuard no_grad;
  auto ids = at::tensor(std::vector<std::int64_t>{1, 17, 42, 99, 2}, at::kLong).view({1, 5});
  auto out = m->forward(ids);
  return model::mean_pool(out.last_hidden_state, at::ones_like(ids));
}

}  // namespace

TEST_CASE("parameter names equal the checkpoint keys without the deberta. prefix") {
  model::DebertaModel m(fixture_config());
  const auto weights = fixture_weights();
  std::size_t n = 0;
  for (const auto& p : m->named_parameters()) {
    CAPTURE(p.key());
    CHECK(weights.count("deberta." + p.key()) == 1);
    ++n;
  }
  CHECK(n == weights.size());  // 38: every fixture tensor is a parameter
}

TEST_CASE("a checkpoint without the prefix loads to the same outputs") {
  TempDir dir;
  io::TensorMap stripped;
  for (const auto& [k, v] : fixture_weights()) stripped.emplace(k.substr(std::string("deberta.").size()), v);
  const auto path = (dir / "model.safetensors").string();
  io::save_tensors(path, stripped);

  model::DebertaModel a(fixture_config()), b(fixture_config());
  const auto ra = model::load_encoder_weights(*a, io::SafetensorsFile::open(deberta_fixture("model.safetensors")));
  const auto rb = model::load_encoder_weights(*b, io::SafetensorsFile::open(path));
  CHECK(ra.prefix == "deberta.");
  CHECK(rb.prefix.empty());
  CHECK(ra.loaded == 38);
  CHECK(rb.loaded == 38);
  CHECK(max_abs_diff(pooled_output(a), pooled_output(b)) == 0.0);
}

TEST_CASE("F16 and BF16 checkpoints are converted to float32 on load") {
  for (auto dtype : {at::kHalf, at::kBFloat16}) {
    TempDir dir;
    io::TensorMap half;
    for (const auto& [k, v] : fixture_weights()) half.emplace(k, v.to(dtype));
    const auto path = (dir / "model.safetensors").string();
    io::save_tensors(path, half);
    model::DebertaModel m(fixture_config());
    const auto report = model::load_encoder_weights(*m, io::SafetensorsFile::open(path));
    CHECK(report.source_dtype == std::string(dtype == at::kHalf ? "F16" : "BF16"));
    for (const auto& p : m->parameters()) CHECK((p.scalar_type() == at::kFloat));
    // The loaded weights are exactly the rounded values, widened.
    const auto& w = m->named_parameters()["embeddings.word_embeddings.weight"];
    CHECK(at::equal(w, half.at("deberta.embeddings.word_embeddings.weight").to(at::kFloat)));
  }
}

TEST_CASE("missing keys, wrong shapes and non-float tensors are errors that name them") {
  auto weights = fixture_weights();
  SUBCASE("missing") {
    weights.erase("deberta.encoder.layer.1.output.dense.bias");
    const auto e = load_error(weights);
    CHECK(e.find("missing 1 encoder tensor") != std::string::npos);
    CHECK(e.find("deberta.encoder.layer.1.output.dense.bias") != std::string::npos);
  }
  SUBCASE("wrong shape") {
    weights["deberta.encoder.rel_embeddings.weight"] = at::zeros({8, 32});
    const auto e = load_error(weights);
    CHECK(e.find("deberta.encoder.rel_embeddings.weight has shape [8, 32]") != std::string::npos);
  }
  SUBCASE("integer tensor") {
    weights["deberta.embeddings.LayerNorm.bias"] = at::zeros({32}, at::kLong);
    CHECK(load_error(weights).find("floating-point") != std::string::npos);
  }
}

TEST_CASE("unexpected keys are reported, known-unused keys are ignored") {
  TempDir dir;
  auto weights = fixture_weights();
  weights["deberta.embeddings.position_embeddings.weight"] = at::zeros({128, 32});
  weights["deberta.embeddings.position_ids"] = at::arange(128, at::kLong).view({1, 128});
  weights["lm_predictions.lm_head.bias"] = at::zeros({300});
  weights["mask_predictions.classifier.weight"] = at::zeros({1, 32});
  weights["classifier.weight"] = at::zeros({6, 32});
  const auto path = (dir / "model.safetensors").string();
  io::save_tensors(path, weights);
  model::DebertaModel m(fixture_config());
  const auto report = model::load_encoder_weights(*m, io::SafetensorsFile::open(path));
  CHECK(report.ignored.size() == 4);
  REQUIRE(report.unexpected.size() == 1);
  CHECK(report.unexpected[0] == "classifier.weight");
}

TEST_CASE("config options beyond DeBERTa-v3's defaults build and run") {
  auto c = fixture_config();
  c.share_att_key = false;      // separate pos_key_proj / pos_query_proj
  c.position_biased_input = true;
  c.type_vocab_size = 2;
  c.embedding_size = 16;        // embed_proj
  c.position_buckets = -1;      // no log buckets: span = max_relative = 128
  c.hidden_act = "gelu_new";
  model::DebertaModel m(c);
  const auto names = m->named_parameters();
  CHECK(names.contains("encoder.layer.0.attention.self.pos_key_proj.weight"));
  CHECK(names.contains("encoder.layer.0.attention.self.pos_query_proj.weight"));
  CHECK(names.contains("embeddings.embed_proj.weight"));
  CHECK(names.contains("embeddings.position_embeddings.weight"));
  CHECK(names.contains("embeddings.token_type_embeddings.weight"));
  CHECK(names["encoder.rel_embeddings.weight"].size(0) == 256);
  const auto pooled = pooled_output(m);
  CHECK((pooled.sizes() == at::IntArrayRef({1, 32})));
  CHECK(at::isfinite(pooled).all().item<bool>());

  c.relative_attention = false;  // plain attention, scale sqrt(d) only
  model::DebertaModel plain(c);
  CHECK_FALSE(plain->named_parameters().contains("encoder.rel_embeddings.weight"));
  CHECK(at::isfinite(pooled_output(plain)).all().item<bool>());
}

TEST_CASE("padding does not change real-token outputs") {
  model::DebertaModel m(fixture_config());
  model::load_encoder_weights(*m, io::SafetensorsFile::open(deberta_fixture("model.safetensors")));
  m->eval();
  torch::NoGradGuard no_grad;
  auto ids = at::tensor(std::vector<std::int64_t>{1, 17, 42, 99, 2}, at::kLong).view({1, 5});
  auto padded = at::cat({ids, at::zeros({1, 7}, at::kLong)}, 1);
  auto mask = at::cat({at::ones({1, 5}, at::kLong), at::zeros({1, 7}, at::kLong)}, 1);
  auto a = m->forward(ids).last_hidden_state;
  auto b = m->forward(padded, mask).last_hidden_state.slice(1, 0, 5);
  CHECK(max_abs_diff(a, b) <= 1e-5);
}
