// The emotion policy: adapters (PEFT names, off = reference, gradients), directories, SFT.

#include "torch_test_util.hpp"

#include <grpo/data/synth.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/policy_io.hpp>
#include <grpo/text/trainer.hpp>
#include <grpo/train/grpo_offline.hpp>
#include <grpo/train/sft.hpp>
#include <grpo/train/sft_run.hpp>
#include <grpo/io/tensor_io.hpp>

#include <filesystem>

#include <nlohmann/json.hpp>

#include <torch/csrc/autograd/grad_mode.h>

#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <set>

using namespace grpo;
using grpo::test::max_abs_diff;
using grpo::test::TempDir;

namespace {

model::DebertaConfig four_layer_config() {
  auto c = model::load_deberta_config(grpo::test::deberta_fixture("config.json"));
  c.num_hidden_layers = 4;
  return c;
}

policy::EmotionPolicy make_policy(std::uint64_t seed = 7) {
  policy::EmotionPolicy p(four_layer_config(), 6);
  policy::init_weights(*p, seed);
  p->eval();
  return p;
}

std::pair<at::Tensor, at::Tensor> some_batch() {
  auto ids = at::tensor(std::vector<std::int64_t>{1, 17, 42, 99, 2, 0, 1, 5, 6, 7, 8, 2}, at::kLong).view({2, 6});
  auto mask = at::tensor(std::vector<std::int64_t>{1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1}, at::kLong).view({2, 6});
  return {ids, mask};
}

void perturb_adapters(policy::EmotionPolicyImpl& p) {
  torch::NoGradGuard no_grad;
  for (auto& t : policy::adapter_parameters(p)) t.add_(at::randn_like(t) * 0.1);
}

// A SentencePiece model trained in `dir` on a small corpus (ids < 300 for the fixture's vocabulary).
std::string small_tokenizer(const TempDir& dir, const std::vector<data::DialogueRecord>& records) {
  const auto corpus = (dir / "corpus.txt").string();
  {
    std::ofstream f(corpus);
    for (const auto& r : records) f << data::format_text(r) << "\n";
  }
  return grpo::test::train_test_tokenizer(corpus, (dir / "spm").string(), 280);
}

}  // namespace

TEST_CASE("policy parameter names are Hugging Face's DebertaV2For* keys") {
  auto p = make_policy();
  const auto names = p->named_parameters();
  CHECK(names.contains("deberta.embeddings.word_embeddings.weight"));
  CHECK(names.contains("deberta.encoder.layer.3.attention.self.query_proj.weight"));
  CHECK(names.contains("classifier.weight"));
  CHECK(names["classifier.weight"].sizes() == at::IntArrayRef({6, 32}));
  auto [ids, mask] = some_batch();
  const auto logp = p->log_probs(ids, mask);
  CHECK(logp.sizes() == at::IntArrayRef({2, 6}));
  CHECK(max_abs_diff(logp.exp().sum(-1), at::ones({2})) <= 1e-6);
}

TEST_CASE("inject_adapters: PEFT key names, and only adapters and the head copy train") {
  auto p = make_policy();
  policy::AdapterOptions options;
  const auto adapted = policy::inject_adapters(*p, options);
  CHECK(adapted.size() == 2 * 4 + 1);

  std::set<std::string> expected;
  for (int layer : {2, 3})
    for (const char* m : {"attention.self.query_proj", "attention.self.key_proj", "attention.self.value_proj",
                          "attention.output.dense"})
      for (const char* ab : {"lora_A", "lora_B"})
        expected.insert("base_model.model.deberta.encoder.layer." + std::to_string(layer) + "." + m + "." + ab + ".weight");
  expected.insert("base_model.model.classifier.weight");
  expected.insert("base_model.model.classifier.bias");
  std::set<std::string> got;
  for (const auto& [k, v] : policy::adapter_state(*p)) got.insert(k);
  CHECK(got == expected);

  std::set<std::string> trainable;
  for (const auto& item : p->named_parameters())
    if (item.value().requires_grad()) trainable.insert(item.key());
  CHECK(trainable.size() == expected.size());
  CHECK(trainable.count("trainable_classifier.weight") == 1);
  CHECK(trainable.count("deberta.encoder.layer.3.attention.self.query_proj.lora_A.weight") == 1);
  CHECK(trainable.count("classifier.weight") == 0);

  p->train();
  auto [ids, mask] = some_batch();
  p->log_probs(ids, mask).sum().backward();
  for (const auto& item : p->named_parameters()) {
    CAPTURE(item.key());
    CHECK(item.value().grad().defined() == item.value().requires_grad());
  }
  CHECK_THROWS_AS(policy::inject_adapters(*p, options), std::invalid_argument);
  policy::AdapterOptions bad;
  bad.targets = {"nonexistent_proj"};
  CHECK_THROWS_WITH_AS(policy::inject_adapters(*make_policy(), bad), doctest::Contains("nonexistent_proj"),
                       std::invalid_argument);
}

TEST_CASE("adapters off give exactly the starting policy (the GRPO reference)") {
  auto base = make_policy(3);
  auto p = make_policy(3);
  policy::inject_adapters(*p, policy::AdapterOptions{});
  auto [ids, mask] = some_batch();
  torch::NoGradGuard no_grad;
  const auto reference = base->forward(ids, mask);
  CHECK(at::equal(p->forward(ids, mask), reference));  // fresh adapters: B = 0, head copy = head
  perturb_adapters(*p);
  CHECK(max_abs_diff(p->forward(ids, mask), reference) > 1e-4);
  p->set_adapters_enabled(false);
  CHECK(at::equal(p->forward(ids, mask), reference));
  p->set_adapters_enabled(true);
  CHECK(max_abs_diff(p->forward(ids, mask), reference) > 1e-4);
}

TEST_CASE("policy and adapter directories round-trip every output; mismatched adapters are refused") {
  TempDir dir;
  const auto records = data::generate_synthetic({200, 5}).records;
  const auto spm = small_tokenizer(dir, records);
  auto p = make_policy(11);
  const auto labels = data::LabelSet::paper_default();
  policy::save_policy(*p, spm, labels, 64, (dir / "policy").string());
  auto loaded = policy::load_policy((dir / "policy").string());
  CHECK(loaded.fingerprint == policy::policy_fingerprint(*p));
  {  // config.json says what it is (no Auto class of transformers builds a DebertaV2For* from it)
    const auto config = nlohmann::json::parse(grpo::test::read_file(dir / "policy" / "config.json"));
    CHECK(config.at("model_type") == model::kPolicyModelType);
    CHECK(config.at("architectures") == nlohmann::json::array({"GrpoEmotionPolicy"}));
    CHECK(model::load_deberta_config((dir / "policy" / "config.json").string()).model_type == "deberta-v2");
  }
  CHECK(loaded.labels.size() == 6);
  auto [ids, mask] = some_batch();
  {
    torch::NoGradGuard no_grad;
    CHECK(at::equal(loaded.policy->forward(ids, mask), p->forward(ids, mask)));
  }

  policy::AdapterOptions options;
  options.lora = nn::LoraOptions(4).alpha(8);
  policy::inject_adapters(*p, options);
  perturb_adapters(*p);
  policy::save_adapters(*p, options, (dir / "adapters").string(), (dir / "policy").string(), loaded.fingerprint);
  const auto read = policy::read_adapter_config((dir / "adapters").string());
  CHECK(read.lora.r() == 4);
  CHECK(read.resolved_layers(4) == std::vector<std::int64_t>{2, 3});
  policy::load_adapters(*loaded.policy, (dir / "adapters").string(), loaded.fingerprint);
  {
    torch::NoGradGuard no_grad;
    CHECK(at::equal(loaded.policy->forward(ids, mask), p->forward(ids, mask)));
  }

  // Another base: a different fingerprint, or a different shape.
  auto other = make_policy(12);
  CHECK_THROWS_WITH_AS(policy::load_adapters(*other, (dir / "adapters").string(), policy::policy_fingerprint(*other)),
                       doctest::Contains("another policy"), std::runtime_error);
  auto c = four_layer_config();
  c.hidden_size = 16;
  c.intermediate_size = 32;
  policy::EmotionPolicy narrow(c, 6);
  CHECK_THROWS_WITH_AS(policy::load_adapters(*narrow, (dir / "adapters").string()), doctest::Contains("shape"),
                       std::runtime_error);

  // A corrupted policy directory fails with the file named.
  grpo::test::write_file(dir / "policy" / "labels.json", "{");
  CHECK_THROWS_WITH_AS(policy::load_policy((dir / "policy").string()), doctest::Contains("labels.json"), std::exception);
}

TEST_CASE("SFT on a tiny model and a small set reduces the loss and beats chance clearly") {
  TempDir dir;
  auto set = data::generate_synthetic({900, 3}).records;
  std::vector<data::DialogueRecord> train(set.begin(), set.begin() + 750), test(set.begin() + 750, set.end());
  const auto tokenizer = text::DebertaTokenizer::load(small_tokenizer(dir, set));
  auto c = four_layer_config();
  c.num_hidden_layers = 2;
  policy::EmotionPolicy p(c, 6, 0.1);
  policy::init_weights(*p, 1);
  train::SftOptions options;
  options.learning_rate = 3e-3;
  options.epochs = 4;
  options.batch_size = 16;
  const auto history = train::train_sft(*p, tokenizer, train, &test, data::LabelSet::paper_default(), options);
  REQUIRE(history.size() == 4);
  MESSAGE("SFT loss " << history.front().train_loss << " -> " << history.back().train_loss << ", test accuracy "
                      << history.back().eval->accuracy);
  CHECK(history.back().train_loss < history.front().train_loss * 0.8);
  CHECK(history.back().eval->accuracy > 0.45);  // chance is 1/6
}

TEST_CASE("SFT with weight averaging ends on the polynomial-decay average of the steps' weights") {
  TempDir dir;
  auto set = data::generate_synthetic({120, 5}).records;
  std::vector<data::DialogueRecord> train(set.begin(), set.begin() + 100), test(set.begin() + 100, set.end());
  const auto tokenizer = text::DebertaTokenizer::load(small_tokenizer(dir, set));
  auto c = four_layer_config();
  c.num_hidden_layers = 1;
  policy::EmotionPolicy p(c, 6, 0.0);
  policy::init_weights(*p, 2);
  train::SftOptions options;
  options.learning_rate = 1e-2;
  options.epochs = 2;
  options.batch_size = 16;
  options.average_weights = true;
  // The average by hand from the live weights after every step (on_progress sees them).
  const auto head = p->classifier->weight;
  auto expect = head.detach().clone();
  at::Tensor last_live;
  std::int64_t t = 0;
  const auto history = train::train_sft(*p, tokenizer, train, &test, data::LabelSet::paper_default(), options,
                                        [&](const train::SftProgress&) {
                                          const double r = (1.0 + static_cast<double>(t)) / (10.0 + static_cast<double>(t));
                                          expect = expect * r + head.detach() * (1 - r);
                                          last_live = head.detach().clone();
                                          ++t;
                                        });
  REQUIRE(t == 14);  // 7 steps x 2 epochs
  CHECK(at::allclose(p->classifier->weight, expect, 1e-6, 1e-7));
  // The live weights of the last step are not what it holds.
  CHECK(!at::allclose(p->classifier->weight, last_live, 1e-4, 1e-6));
  REQUIRE(history.size() == 2);
  CHECK(history.back().eval.has_value());
}

TEST_CASE("a short offline GRPO run keeps the KL bounded and does not lower test accuracy") {
  TempDir dir;
  auto set = data::generate_synthetic({900, 4}).records;
  std::vector<data::DialogueRecord> train(set.begin(), set.begin() + 750), test(set.begin() + 750, set.end());
  const auto tokenizer = text::DebertaTokenizer::load(small_tokenizer(dir, set));
  auto c = four_layer_config();
  policy::EmotionPolicy p(c, 6, 0.1);
  policy::init_weights(*p, 2);
  train::SftOptions sft;
  sft.learning_rate = 3e-3;
  sft.epochs = 3;
  const auto labels = data::LabelSet::paper_default();
  train::train_sft(*p, tokenizer, train, nullptr, labels, sft);

  auto [probe_ids, probe_mask] = some_batch();
  at::Tensor sft_logp;
  {
    at::NoGradGuard no_grad;
    p->eval();
    sft_logp = p->log_probs(probe_ids, probe_mask);
  }
  train::GrpoOfflineOptions o;  // the paper's values, few steps
  o.steps = 25;
  o.learning_rate = 5e-4;
  o.eval_every = 0;
  const auto r = train::train_grpo_offline(*p, tokenizer, train, test, labels, o);
  REQUIRE(r.history.size() == 25);
  REQUIRE(r.evals.size() == 2);
  MESSAGE("GRPO: accuracy " << r.evals.front().accuracy << " -> " << r.evals.back().accuracy << ", KL "
                            << r.evals.back().kl_mean << ", last loss " << r.history.back().loss);
  CHECK(r.evals.front().kl_mean == doctest::Approx(0.0).epsilon(1e-9));  // step 0: the policy is the reference
  CHECK(r.evals.back().kl_mean > 0);
  CHECK(r.evals.back().kl_mean < 0.05);
  CHECK(r.evals.back().accuracy >= r.evals.front().accuracy - 0.01);
  for (const auto& s : r.history) {
    CHECK(std::isfinite(s.loss));
    CHECK(s.clip_fraction == 0.0);  // one pass per fresh batch: ratios are 1
    CHECK(s.zero_std_fraction >= 0.0);
  }
  // The reference really is the SFT policy, bit for bit: adapters off.
  at::NoGradGuard no_grad;
  {
    policy::AdaptersOff reference(*p);
    CHECK(at::equal(p->log_probs(probe_ids, probe_mask), sft_logp));
  }
  CHECK(p->adapters_enabled());
  CHECK(max_abs_diff(p->log_probs(probe_ids, probe_mask), sft_logp) > 0);
  // A policy that already carries adapters is refused (its adapters-off reference would not be it).
  CHECK_THROWS_AS(train::train_grpo_offline(*p, tokenizer, train, test, labels, o), std::invalid_argument);
}

TEST_CASE("offline GRPO: the adapters' first draw comes from --seed, not from libtorch's global generator") {
  TempDir dir;
  auto set = data::generate_synthetic({120, 4}).records;
  std::vector<data::DialogueRecord> train(set.begin(), set.begin() + 100), test(set.begin() + 100, set.end());
  const auto tokenizer = text::DebertaTokenizer::load(small_tokenizer(dir, set));
  const auto labels = data::LabelSet::paper_default();
  auto run = [&](std::uint64_t seed) {
    auto p = make_policy(5);
    (void)at::randn({17});  // whatever else drew from the global generator before
    train::GrpoOfflineOptions o;
    o.steps = 1;
    o.batch_size = 4;
    o.eval_every = 0;
    o.seed = seed;
    train::train_grpo_offline(*p, tokenizer, train, test, labels, o);
    std::map<std::string, at::Tensor> out;
    for (auto& [key, t] : policy::adapter_state(*p)) out[key] = t.detach().clone();
    return out;
  };
  const auto a = run(1), b = run(1), c = run(2);
  REQUIRE(a.size() == b.size());
  for (const auto& [key, t] : a) {
    INFO(key);
    CHECK(at::equal(t, b.at(key)));
  }
  const auto key = std::string("base_model.model.deberta.encoder.layer.3.attention.self.query_proj.lora_A.weight");
  REQUIRE(a.count(key) == 1);
  CHECK_FALSE(at::equal(a.at(key), c.at(key)));
}

TEST_CASE("offline GRPO: cached and uncached frozen layers agree; several passes clip; all-classes runs") {
  TempDir dir;
  auto set = data::generate_synthetic({600, 8}).records;
  std::vector<data::DialogueRecord> train(set.begin(), set.begin() + 500), test(set.begin() + 500, set.end());
  const auto tokenizer = text::DebertaTokenizer::load(small_tokenizer(dir, set));
  const auto labels = data::LabelSet::paper_default();
  auto fresh = [&] {
    auto p = make_policy(21);
    train::SftOptions sft;
    sft.learning_rate = 3e-3;
    sft.epochs = 1;
    train::train_sft(*p, tokenizer, train, nullptr, labels, sft);
    return p;
  };
  train::GrpoOfflineOptions o;
  o.steps = 6;
  o.batch_size = 16;
  o.learning_rate = 1e-3;
  o.eval_every = 0;
  auto a = fresh(), b = fresh();
  const auto cached = train::train_grpo_offline(*a, tokenizer, train, test, labels, o);
  o.cache_frozen = false;
  const auto uncached = train::train_grpo_offline(*b, tokenizer, train, test, labels, o);
  for (std::size_t i = 0; i < cached.history.size(); ++i) {
    CAPTURE(i);
    CHECK(cached.history[i].loss == doctest::Approx(uncached.history[i].loss).epsilon(1e-3));
  }
  CHECK(cached.evals.back().accuracy == doctest::Approx(uncached.evals.back().accuracy));
  CHECK(cached.evals.back().kl_mean == doctest::Approx(uncached.evals.back().kl_mean).epsilon(1e-3));

  // Several optimizer passes over one batch move the ratios away from 1: clipping shows.
  o.cache_frozen = true;
  o.update_epochs = 4;
  o.learning_rate = 2e-2;
  auto c = fresh();
  const auto multi = train::train_grpo_offline(*c, tokenizer, train, test, labels, o);
  double clipped = 0;
  for (const auto& s : multi.history) clipped += s.clip_fraction;
  CHECK(clipped > 0);

  o.update_epochs = 1;
  o.learning_rate = 1e-3;
  o.objective = rl::GrpoObjective::kAllClasses;
  auto d = fresh();
  const auto all = train::train_grpo_offline(*d, tokenizer, train, test, labels, o);
  CHECK(all.evals.back().kl_mean > 0);
  for (const auto& s : all.history) CHECK(std::isfinite(s.loss));

  // A step that cannot be trusted is rolled back (train::grpo_step): with an infinite learning rate
  // every step's weights become non-finite, every step is discarded, and the policy ends as it began.
  o.objective = rl::GrpoObjective::kSampledGroups;
  o.learning_rate = std::numeric_limits<double>::infinity();
  o.steps = 2;
  auto e = fresh();
  const auto wild = train::train_grpo_offline(*e, tokenizer, train, test, labels, o);
  REQUIRE(wild.history.size() == 2);
  for (const auto& s : wild.history) {
    CHECK(s.discarded);
    CHECK(s.discard_reason == "an adapter weight became non-finite");
  }
  CHECK(wild.evals.back().accuracy == wild.evals.front().accuracy);
  CHECK(wild.evals.back().kl_mean == wild.evals.front().kl_mean);
  for (const auto& [key, t] : policy::adapter_state(*e)) CHECK(at::isfinite(t).all().item<bool>());
}

TEST_CASE("hidden_below + logits_from equal forward; failed injections roll back") {
  auto p = make_policy(5);
  auto [ids, mask] = some_batch();
  at::NoGradGuard no_grad;
  for (std::int64_t layer : {0, 2, 4})
    CHECK(max_abs_diff(p->logits_from(p->hidden_below(ids, mask, layer), mask, layer), p->forward(ids, mask)) <= 1e-6);

  policy::AdapterOptions bad;
  bad.targets = {"query_proj", "no_such_proj"};
  CHECK_THROWS_AS(policy::inject_adapters(*p, bad), std::invalid_argument);
  CHECK_FALSE(p->has_adapters());
  for (const auto& t : p->parameters()) CHECK(t.requires_grad());
  policy::inject_adapters(*p, policy::AdapterOptions{});  // still possible afterwards
  CHECK(p->has_adapters());

  nn::LoraLinear lin(4, 4);
  lin->add_adapter(nn::LoraOptions(2));
  lin->set_adapter_enabled(false);
  CHECK_THROWS_AS(lin->merge(), std::logic_error);
}

TEST_CASE("run_sft fine-tunes a Hugging Face snapshot (--base-model) and writes a loadable policy") {
  TempDir dir;
  namespace fs = std::filesystem;
  data::write_synthetic_dataset((dir / "data").string(), {400, 6});
  const auto records = train::read_splits((dir / "data").string(), {"sft", "grpo", "test"}, data::LabelSet::paper_default());
  const auto spm = small_tokenizer(dir, records);
  fs::create_directories(dir / "base");
  for (const char* f : {"config.json", "model.safetensors"})
    fs::copy_file(grpo::test::fixture(std::string("deberta/") + f), dir / "base" / f);
  fs::copy_file(spm, dir / "base" / "spm.model");

  train::SftRunOptions run;
  run.data_dir = (dir / "data").string();
  run.out_dir = (dir / "policy").string();
  run.base_model = (dir / "base").string();
  train::SftOptions sft;  // the paper's defaults, but one epoch
  sft.epochs = 1;
  run.sft = sft;
  const auto result = train::run_sft(run);
  CHECK(result.train_examples == 40);  // the sft split only, as the paper
  CHECK(result.epochs.size() == 1);
  auto loaded = policy::load_policy(run.out_dir);
  CHECK(loaded.fingerprint == result.fingerprint);
  // The encoder started from the snapshot: a lr 2e-5 epoch leaves it within 1e-2 of the fixture.
  const auto base = io::load_tensors(grpo::test::deberta_fixture("model.safetensors"));
  const auto w = loaded.policy->named_parameters()["deberta.encoder.layer.1.attention.self.query_proj.weight"];
  CHECK(max_abs_diff(w, base.at("deberta.encoder.layer.1.attention.self.query_proj.weight")) < 1e-2);
  CHECK(fs::is_regular_file(dir / "policy" / "metrics.json"));
}

TEST_CASE("a policy loaded with float16 word embeddings: the same fingerprint, half the table, probabilities within 1e-3") {
  TempDir dir;
  const auto records = data::generate_synthetic({200, 5}).records;
  const auto spm = small_tokenizer(dir, records);
  auto p = make_policy(13);
  policy::save_policy(*p, spm, data::LabelSet::paper_default(), 64, (dir / "policy").string());
  policy::LoadOptions lo;
  lo.float16_word_embeddings = true;
  auto half = policy::load_policy((dir / "policy").string(), lo);
  const auto& words = half.policy->deberta->embeddings->word_embeddings->weight;
  CHECK((words.scalar_type() == at::kHalf));
  CHECK(half.fingerprint == policy::policy_fingerprint(*p));  // fingerprint.json was checked on load too
  auto [ids, mask] = some_batch();
  torch::NoGradGuard no_grad;
  const auto exact = at::softmax(p->forward(ids, mask), -1);
  const auto approx = at::softmax(half.policy->forward(ids, mask), -1);
  CHECK((approx.scalar_type() == at::kFloat));
  const auto d = max_abs_diff(exact, approx);
  CHECK(d <= 1e-3);
  CHECK(d > 0);  // it is 16-bit storage, not a copy of the float32 table
}
