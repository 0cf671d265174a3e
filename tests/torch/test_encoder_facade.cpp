// The torch-free facade and the grpo encode / info commands, on the parity fixture.

#include "torch_test_util.hpp"

#include <grpo/encoder.hpp>
#include <grpo/io/token_batch_json.hpp>
#include <grpo/runtime.hpp>

#include <cstdlib>
#include <filesystem>

using namespace grpo;
using grpo::test::deberta_fixture;
using grpo::test::max_abs_diff;
using grpo::test::TempDir;

namespace {

at::Tensor as_tensor(const FloatTensor& t) {
  return at::tensor(t.values, at::kFloat).view(t.shape);
}

std::string fixture_dir() { return grpo::test::fixture("deberta").string(); }

std::string cli() {
  const char* path = std::getenv("GRPO_CLI");
  REQUIRE_MESSAGE(path != nullptr, "GRPO_CLI is not set (ctest sets it to the built grpo binary)");
  return path;
}

int run(const std::string& command) { return std::system((command + " > /dev/null 2>&1").c_str()); }

}  // namespace

TEST_CASE("Encoder::load reports the model and reproduces the reference outputs") {
  const auto encoder = Encoder::load(fixture_dir(), EncoderOptions{"cpu", 1, 512});
  const auto& info = encoder.info();
  CHECK(info.config.hidden_size == 32);
  CHECK(info.parameter_count == 300 * 32 + 2 * 32 + 16 * 32 + 2 * 32 +
                                    2 * (3 * (32 * 32 + 32) + (32 * 32 + 32) + 2 * 32 + (64 * 32 + 64) + (32 * 64 + 32) + 2 * 32));
  CHECK(info.weights_dtype == "F32");
  CHECK(info.unexpected_keys.empty());
  CHECK_FALSE(info.has_tokenizer);
  CHECK(info.num_threads == 1);
  CHECK(info.load_seconds > 0);

  const auto out = encoder.encode(io::read_token_batch_json(deberta_fixture("inputs.json")));
  const auto expected = io::load_tensors(deberta_fixture("expected.safetensors"));
  REQUIRE(out.hidden_states.size() == 3);
  for (std::size_t k = 0; k < out.hidden_states.size(); ++k)
    CHECK(max_abs_diff(as_tensor(out.hidden_states[k]), expected.at("hidden_states." + std::to_string(k))) <= 1e-5);
  CHECK(max_abs_diff(as_tensor(out.mean_pooled), expected.at("mean_pooled")) <= 1e-5);
}

TEST_CASE("Encoder refuses bad input with clear errors") {
  const auto encoder = Encoder::load(fixture_dir());
  text::TokenBatch bad;
  bad.batch = 1;
  bad.length = 3;
  bad.input_ids = {1, 300, 2};
  bad.attention_mask = {1, 1, 1};
  CHECK_THROWS_WITH_AS(encoder.encode(bad), doctest::Contains("token id 300 is outside the vocabulary of 300"),
                       std::invalid_argument);
  bad.input_ids = {1, 2};
  CHECK_THROWS_AS(encoder.encode(bad), std::invalid_argument);
  CHECK_THROWS_WITH_AS(encoder.tokenize({"hello"}), doctest::Contains("no spm.model"), std::runtime_error);
  CHECK_THROWS_WITH_AS(Encoder::load(fixture_dir(), EncoderOptions{"tpu", 0, 512}), doctest::Contains("unknown device"),
                       std::invalid_argument);
  if (!cuda_available())
    CHECK_THROWS_WITH_AS(Encoder::load(fixture_dir(), EncoderOptions{"cuda", 0, 512}),
                         doctest::Contains("no CUDA device"), std::invalid_argument);
}

TEST_CASE("grpo encode reproduces expected.safetensors; grpo info runs") {
  TempDir dir;
  const auto out = (dir / "out.safetensors").string();
  REQUIRE(run(cli() + " encode --model " + fixture_dir() + " --inputs " + deberta_fixture("inputs.json") +
              " --output " + out) == 0);
  const auto got = io::load_tensors(out);
  const auto expected = io::load_tensors(deberta_fixture("expected.safetensors"));
  for (const char* name : {"hidden_states.0", "hidden_states.1", "hidden_states.2", "last_hidden_state", "mean_pooled"}) {
    CAPTURE(name);
    REQUIRE(got.count(name) == 1);
    CHECK(max_abs_diff(got.at(name), expected.at(name)) <= 1e-5);
  }
  CHECK(got.size() == 5);
  CHECK(run(cli() + " info --model " + fixture_dir()) == 0);
  CHECK(run(cli() + " info --json --model " + fixture_dir()) == 0);

  // Errors exit non-zero and leave no output file behind.
  const auto bad = (dir / "bad.json").string();
  grpo::test::write_file(bad, R"({"input_ids": [[1, 2], [3]]})");
  CHECK(run(cli() + " encode --model " + fixture_dir() + " --inputs " + bad + " --output " + (dir / "x.st").string()) != 0);
  CHECK_FALSE(std::filesystem::exists(dir / "x.st"));
  CHECK(run(cli() + " info --model " + (dir / "nowhere").string()) != 0);
}
