// config.json parsing with Hugging Face's absent-key defaults, and model directories.

#include "test_util.hpp"

#include <grpo/io/token_batch_json.hpp>
#include <grpo/model/config.hpp>
#include <grpo/model/model_dir.hpp>

#include <doctest/doctest.h>

using namespace grpo;
using grpo::test::TempDir;

TEST_CASE("the fixture config parses with list-form pos_att_type") {
  const auto c = model::load_deberta_config(grpo::test::fixture("deberta/config.json").string());
  CHECK(c.hidden_size == 32);
  CHECK(c.num_hidden_layers == 2);
  CHECK(c.num_attention_heads == 4);
  CHECK(c.head_dim() == 8);
  CHECK(c.c2p);
  CHECK(c.p2c);
  CHECK(c.position_buckets == 8);
  CHECK(c.attention_span() == 8);
  CHECK(c.max_relative() == 128);
  CHECK(c.scale_factor() == 3);
  CHECK(c.share_att_key);
  CHECK(c.norm_rel_ebd_layer_norm);
  CHECK_FALSE(c.position_biased_input);
  CHECK(c.layer_norm_eps == doctest::Approx(1e-7));
}

TEST_CASE("the real deberta-v3-base config (string pos_att_type) parses") {
  const auto c = model::parse_deberta_config(R"({
    "model_type": "deberta-v2", "attention_probs_dropout_prob": 0.1, "hidden_act": "gelu",
    "hidden_dropout_prob": 0.1, "hidden_size": 768, "initializer_range": 0.02, "intermediate_size": 3072,
    "max_position_embeddings": 512, "relative_attention": true, "position_buckets": 256,
    "norm_rel_ebd": "layer_norm", "share_att_key": true, "pos_att_type": "p2c|c2p", "layer_norm_eps": 1e-7,
    "max_relative_positions": -1, "position_biased_input": false, "num_attention_heads": 12,
    "num_hidden_layers": 12, "type_vocab_size": 0, "vocab_size": 128100})");
  CHECK(c.c2p);
  CHECK(c.p2c);
  CHECK(c.attention_span() == 256);
  CHECK(c.max_relative() == 512);
  CHECK(c.head_dim() == 64);
}

TEST_CASE("absent keys take Hugging Face's defaults") {
  const auto c = model::parse_deberta_config(R"({"model_type": "deberta-v2"})");
  CHECK(c.vocab_size == 128100);
  CHECK(c.hidden_size == 1536);
  CHECK_FALSE(c.relative_attention);
  CHECK(c.position_biased_input);
  CHECK(c.position_buckets == -1);
  CHECK_FALSE(c.share_att_key);
  CHECK_FALSE(c.norm_rel_ebd_layer_norm);
  CHECK_FALSE(c.c2p);
  CHECK(c.conv_kernel_size == 0);
  CHECK(c.pad_token_id == 0);
}

TEST_CASE("to_json round trips") {
  const auto c = model::load_deberta_config(grpo::test::fixture("deberta/config.json").string());
  const auto d = model::parse_deberta_config(c.to_json());
  CHECK(d.to_json() == c.to_json());
}

TEST_CASE("bad or unsupported configs fail with the key and the file") {
  CHECK_THROWS_WITH_AS(model::parse_deberta_config("{nope", "x/config.json"), doctest::Contains("x/config.json: not valid JSON"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"hidden_size": "big"})"), doctest::Contains("hidden_size"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"conv_kernel_size": 3})"), doctest::Contains("ConvLayer"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"model_type": "bert"})"), doctest::Contains("bert"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"pos_att_type": "p2p"})"), doctest::Contains("p2p"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"hidden_size": 30, "num_attention_heads": 4})"),
                       doctest::Contains("multiple"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(model::parse_deberta_config(R"({"hidden_act": "swish"})"), doctest::Contains("swish"),
                       std::invalid_argument);
  CHECK_THROWS_AS(model::load_deberta_config("/nonexistent/config.json"), std::runtime_error);
}

TEST_CASE("model directories: required files and the pytorch_model.bin hint") {
  TempDir dir;
  CHECK_THROWS_WITH_AS(model::resolve_model_directory((dir / "absent").string()), doctest::Contains("does not exist"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(model::resolve_model_directory(dir.path().string()), doctest::Contains("no config.json"),
                       std::runtime_error);
  grpo::test::write_file(dir / "config.json", "{}");
  CHECK_THROWS_WITH_AS(model::resolve_model_directory(dir.path().string()), doctest::Contains("no model.safetensors"),
                       std::runtime_error);
  grpo::test::write_file(dir / "pytorch_model.bin", "x");
  CHECK_THROWS_WITH_AS(model::resolve_model_directory(dir.path().string()), doctest::Contains("save_file"),
                       std::runtime_error);
  grpo::test::write_file(dir / "model.safetensors", "x");
  auto m = model::resolve_model_directory(dir.path().string());
  CHECK_FALSE(m.tokenizer_path.has_value());
  grpo::test::write_file(dir / "spm.model", "x");
  CHECK(model::resolve_model_directory(dir.path().string()).tokenizer_path.has_value());
}

TEST_CASE("token batches from JSON") {
  const auto b = io::read_token_batch_json(grpo::test::fixture("deberta/inputs.json").string());
  CHECK(b.batch == 3);
  CHECK(b.length == 40);
  CHECK(b.row_length(0) == 5);
  CHECK(b.row_length(1) == 17);
  CHECK(b.row_length(2) == 40);
  CHECK(b.input_ids[0] == 1);

  const auto d = io::parse_token_batch_json(R"({"input_ids": [[1, 5, 2]]})");
  CHECK(d.attention_mask == std::vector<std::int64_t>{1, 1, 1});
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json(R"({"input_ids": [[1, 2], [1]]})", "in.json"),
                       doctest::Contains("row 1 has 1 values"), std::runtime_error);
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json(R"({"input_ids": [[1, 2]], "attention_mask": [[1]]})"),
                       doctest::Contains("attention_mask"), std::runtime_error);
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json(R"({"input_ids": [[1, 2]], "attention_mask": [[1, 3]]})"),
                       doctest::Contains("0 or 1"), std::runtime_error);
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json(R"({"input_ids": [[1, "a"]]})"), doctest::Contains("not an integer"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json(R"({"input_ids": []})"), doctest::Contains("empty"), std::runtime_error);
  CHECK_THROWS_WITH_AS(io::parse_token_batch_json("[1"), doctest::Contains("not valid JSON"), std::runtime_error);
}
