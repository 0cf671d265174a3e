// Adapters written by PEFT itself (tests/fixtures/peft, a copy of ../shared/fixtures/peft): every
// layout loads and reproduces PEFT's own probabilities; what grpo writes stays loadable by PEFT.

#include "torch_test_util.hpp"

#include <grpo/policy/adapters.hpp>
#include <grpo/policy/policy_io.hpp>

#include <ATen/ATen.h>
#include <nlohmann/json.hpp>
#include <torch/csrc/autograd/grad_mode.h>

#include <filesystem>
#include <functional>
#include <set>

using namespace grpo;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const json& expected() {
  static const json j = json::parse(grpo::test::read_file(grpo::test::fixture("peft/expected.json")));
  return j;
}

std::string fixture_dir(const std::string& relative) { return grpo::test::fixture("peft/" + relative).string(); }

// The probabilities of every text of expected.json, one text per forward pass as PEFT ran them: [T, K].
at::Tensor probabilities(policy::EmotionPolicyImpl& p) {
  torch::NoGradGuard no_grad;
  p.eval();
  std::vector<at::Tensor> rows;
  for (const auto& text : expected().at("texts")) {
    const auto ids_vec = text.at("input_ids").get<std::vector<std::int64_t>>();
    auto ids = at::tensor(ids_vec, at::kLong).view({1, -1});
    rows.push_back(at::softmax(p.forward(ids, at::ones_like(ids)), -1)[0]);
  }
  return at::stack(rows);
}

at::Tensor expected_probs(const json& probs) {
  std::vector<double> flat;
  for (const auto& row : probs)
    for (const auto& v : row) flat.push_back(v.get<double>());
  return at::tensor(flat, at::kDouble).view({static_cast<std::int64_t>(probs.size()), -1});
}

std::set<std::string> adapted_modules(policy::EmotionPolicyImpl& p) {
  std::set<std::string> out;
  for (auto& [name, lin] : p.lora_layers())
    if (lin->has_adapter()) out.insert(name);
  return out;
}

}  // namespace

TEST_CASE("the committed PEFT fixture is the one in ../shared when that is at hand") {
  const auto shared = grpo::test::source_dir() / ".." / "shared" / "fixtures" / "peft";
  if (!fs::is_directory(shared)) return;  // a clone elsewhere has only the committed copy
  std::size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(shared)) {
    if (!entry.is_regular_file()) continue;
    const auto relative = fs::relative(entry.path(), shared);
    INFO(relative.string());
    CHECK(grpo::test::read_file(entry.path()) == grpo::test::read_file(grpo::test::fixture("peft/" + relative.string())));
    ++files;
  }
  CHECK(files > 10);
}

TEST_CASE("the fixture's policy alone gives PEFT's base probabilities") {
  auto loaded = policy::load_policy(fixture_dir("policy"));
  CHECK(grpo::test::max_abs_diff(probabilities(*loaded.policy), expected_probs(expected().at("base").at("probs"))) <
        expected().at("tolerance").at("probs_abs").get<double>());
}

TEST_CASE("every adapter directory PEFT wrote loads as PEFT applies it (probabilities within 1e-5)") {
  const double tolerance = expected().at("tolerance").at("probs_abs").get<double>();
  std::size_t loaded_dirs = 0;
  for (const auto& [name, entry] : expected().at("adapters").items()) {
    if (entry.at("weights_format") != "safetensors") continue;  // the pickle: next test
    INFO(name);
    auto loaded = policy::load_policy(fixture_dir("policy"));
    const auto options = policy::load_adapters(*loaded.policy, fixture_dir(name), loaded.fingerprint);
    const auto& lora = entry.at("lora_config");
    CHECK(options.lora.r() == lora.at("r").get<std::int64_t>());
    CHECK(options.lora.scaling() == doctest::Approx(lora.at("scaling").get<double>()));
    const auto wrapped = lora.at("lora_modules").get<std::set<std::string>>();
    CHECK(adapted_modules(*loaded.policy) == wrapped);
    const bool head_replaced = !lora.at("modules_to_save_applied").empty();
    CHECK(static_cast<bool>(loaded.policy->trainable_classifier) == head_replaced);
    const double diff = grpo::test::max_abs_diff(probabilities(*loaded.policy), expected_probs(entry.at("probs")));
    MESSAGE(name << ": max |p - PEFT| = " << diff);
    CHECK(diff < tolerance);
    ++loaded_dirs;
  }
  CHECK(loaded_dirs == 6);
}

TEST_CASE("adapter_model.bin is refused with the command that converts it, the policy left as it was") {
  auto loaded = policy::load_policy(fixture_dir("policy"));
  const auto dir = fixture_dir("peft-0.4.0/bin-format");
  CHECK_THROWS_WITH_AS(policy::load_adapters(*loaded.policy, dir), doctest::Contains("st.save_file"), std::runtime_error);
  CHECK_FALSE(loaded.policy->has_adapters());
}

TEST_CASE("a SEQ_CLS directory without a saved head keeps the policy's head, as PEFT does") {
  grpo::test::TempDir tmp;
  const auto dir = tmp / "adapters";
  fs::copy(fixture_dir("peft-0.4.0/seq-cls-no-modules-to-save"), dir);
  // The same directory with the head's tensors taken out of the weights.
  const auto weights = (dir / "adapter_model.safetensors").string();
  auto tensors = io::load_tensors(weights);
  tensors.erase("base_model.model.classifier.weight");
  tensors.erase("base_model.model.classifier.bias");
  io::save_tensors(weights, tensors);
  CHECK(policy::read_adapter_config(dir.string()).head == policy::HeadMode::kFrozen);  // as load_adapters has it
  auto loaded = policy::load_policy(fixture_dir("policy"));
  const auto options = policy::load_adapters(*loaded.policy, dir.string());
  CHECK(options.head == policy::HeadMode::kFrozen);
  CHECK_FALSE(loaded.policy->trainable_classifier);
  CHECK(policy::read_adapter_config(fixture_dir("peft-0.4.0/seq-cls-no-modules-to-save")).head == policy::HeadMode::kFullCopy);
}

TEST_CASE("what grpo writes: only keys PEFT 0.4.0 itself writes (PEFT 0.6-0.13 refuse others), the rest beside it") {
  const json peft = json::parse(grpo::test::read_file(grpo::test::fixture("peft/peft-0.4.0/project-layout/adapter_config.json")));
  auto loaded = policy::load_policy(fixture_dir("policy"));
  grpo::test::TempDir tmp;
  struct Case {
    const char* name;
    policy::AdapterOptions options;
  };
  std::vector<Case> cases(4);
  cases[0].name = "default";
  cases[0].options.lora = nn::LoraOptions(4).alpha(8);
  cases[1].name = "every layer, frozen head";
  cases[1].options.all_layers = true;
  cases[1].options.targets = {"query_proj", "value_proj"};
  cases[1].options.head = policy::HeadMode::kFrozen;
  cases[2].name = "pattern, head LoRA";
  cases[2].options.target_pattern = R"(.*\.layer\.(1|3)\.attention\.self\.(query|value)_proj|classifier)";
  cases[2].options.all_layers = true;
  cases[2].options.head = policy::HeadMode::kLora;
  cases[3].name = "rsLoRA";
  cases[3].options.lora = nn::LoraOptions(4).alpha(8).use_rslora(true);
  for (auto& c : cases) {
    INFO(c.name);
    const auto dir = (tmp / c.name).string();
    auto source = policy::load_policy(fixture_dir("policy"));
    policy::inject_adapters(*source.policy, c.options);
    {
      torch::NoGradGuard no_grad;
      for (auto& t : policy::adapter_parameters(*source.policy)) t.add_(at::randn_like(t) * 0.1);
    }
    const auto modules = adapted_modules(*source.policy);
    policy::save_adapters(*source.policy, c.options, dir, "policy", source.fingerprint);
    const json written = json::parse(grpo::test::read_file(fs::path(dir) / "adapter_config.json"));
    for (const auto& [key, value] : written.items()) {
      INFO(key);
      CHECK((peft.contains(key) || (key == "use_rslora" && value == true)));
    }
    const json sidecar = json::parse(grpo::test::read_file(fs::path(dir) / "grpo_adapter.json"));
    CHECK(sidecar.at("fingerprint") == source.fingerprint);

    auto again = policy::load_policy(fixture_dir("policy"));
    const auto read = policy::load_adapters(*again.policy, dir, again.fingerprint);
    CHECK(read.head == c.options.head);
    CHECK(read.target_pattern == c.options.target_pattern);
    CHECK(read.lora.use_rslora() == c.options.lora.use_rslora());
    CHECK(adapted_modules(*again.policy) == modules);
    CHECK(at::equal(probabilities(*again.policy), probabilities(*source.policy)));
  }
}

TEST_CASE("a LoRA head with a target pattern that PEFT would not apply to it is refused before anything is written") {
  auto source = policy::load_policy(fixture_dir("policy"));
  policy::AdapterOptions options;
  options.target_pattern = R"(.*\.layer\.3\.attention\.self\.query_proj)";
  options.all_layers = true;
  options.head = policy::HeadMode::kLora;
  policy::inject_adapters(*source.policy, options);
  grpo::test::TempDir tmp;
  CHECK_THROWS_WITH_AS(policy::save_adapters(*source.policy, options, (tmp / "a").string(), "policy"),
                       doctest::Contains("add |classifier"), std::invalid_argument);
  CHECK_FALSE(fs::exists(tmp / "a" / "adapter_config.json"));
}

TEST_CASE("directories written before grpo_adapter.json (grpo_* keys in adapter_config.json) still read") {
  auto source = policy::load_policy(fixture_dir("policy"));
  policy::AdapterOptions options;
  options.head = policy::HeadMode::kLora;
  policy::inject_adapters(*source.policy, options);
  grpo::test::TempDir tmp;
  const auto dir = tmp / "old";
  policy::save_adapters(*source.policy, options, dir.string(), "policy", source.fingerprint);
  json config = json::parse(grpo::test::read_file(dir / "adapter_config.json"));
  config["grpo_head_mode"] = "lora";
  config["grpo_fingerprint"] = "0123456789abcdef";
  config["grpo_format_version"] = 1;
  config["use_rslora"] = false;
  fs::remove(dir / "grpo_adapter.json");
  grpo::test::write_file(dir / "adapter_config.json", config.dump(2));
  const auto read = policy::read_adapter_config(dir.string());
  CHECK(read.head == policy::HeadMode::kLora);
  CHECK(read.fingerprint == "0123456789abcdef");
  auto other = policy::load_policy(fixture_dir("policy"));
  CHECK_THROWS_WITH_AS(policy::load_adapters(*other.policy, dir.string(), other.fingerprint),
                       doctest::Contains("another policy"), std::runtime_error);
}

TEST_CASE("PEFT settings that would change the arithmetic are refused, naming the file and the key") {
  grpo::test::TempDir tmp;
  const json base = json::parse(grpo::test::read_file(grpo::test::fixture("peft/peft-0.8.2/project-layout/adapter_config.json")));
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& j) { j["fan_in_fan_out"] = true; }, "fan_in_fan_out"},
      {[](json& j) { j["bias"] = "all"; }, "bias"},
      {[](json& j) { j["rank_pattern"] = {{"query_proj", 8}}; }, "rank_pattern"},
      {[](json& j) { j["use_dora"] = true; }, "use_dora"},
      {[](json& j) { j["layers_pattern"] = "h"; }, "layers_pattern"},
      {[](json& j) { j["target_modules"] = "(unclosed"; }, "not a regular expression"},
      {[](json& j) { j["target_modules"] = ".*nothing_here"; }, "matches no projection"},
      {[](json& j) { j["modules_to_save"] = {"pooler"}; }, "pooler"},
      {[](json& j) { j["peft_type"] = "IA3"; }, "only LORA"},
  };
  for (const auto& [edit, message] : cases) {
    INFO(message);
    const auto dir = tmp / "case";
    fs::remove_all(dir);
    fs::copy(fixture_dir("peft-0.8.2/project-layout"), dir);
    json config = base;
    edit(config);
    grpo::test::write_file(dir / "adapter_config.json", config.dump());
    auto loaded = policy::load_policy(fixture_dir("policy"));
    CHECK_THROWS_WITH_AS(policy::load_adapters(*loaded.policy, dir.string()), doctest::Contains(message.c_str()), std::runtime_error);
    CHECK_THROWS_WITH_AS(policy::load_adapters(*loaded.policy, dir.string()), doctest::Contains("adapter_config.json"),
                         std::runtime_error);
    CHECK_FALSE(loaded.policy->has_adapters());
  }
}
