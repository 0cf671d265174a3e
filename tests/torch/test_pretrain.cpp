// Pretraining (grpo/train/pretrain.hpp): masking, the replaced-token loss by hand, the job end to end
// (files, the loss curve going down, GDES's embedding sharing), strict errors, and the snapshot as a
// --base-model for SFT.

#include "torch_test_util.hpp"

#include <grpo/data/synth.hpp>
#include <grpo/io/safetensors.hpp>
#include <grpo/model/config.hpp>
#include <grpo/model/deberta.hpp>
#include <grpo/policy/policy_io.hpp>
#include <grpo/train/pretrain.hpp>
#include <grpo/train/sft_run.hpp>

#include <ATen/CPUGeneratorImpl.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace {

using namespace grpo;
using grpo::test::TempDir;
namespace fs = std::filesystem;

// A small corpus with structure to learn: "the <animal> <verb> on the <thing>" and the like.
std::string write_corpus(const TempDir& dir, int lines) {
  const char* animals[] = {"cat", "dog", "bird", "fish", "horse", "mouse"};
  const char* verbs[] = {"sat", "slept", "jumped", "waited", "played"};
  const char* things[] = {"mat", "rug", "bed", "chair", "grass", "table", "box"};
  const auto path = (dir / "corpus.txt").string();
  std::ofstream f(path);
  for (int i = 0; i < lines; ++i)
    f << "the " << animals[i % 6] << " " << verbs[(i / 6) % 5] << " on the " << things[(i / 30) % 7] << "\n";
  return path;
}

train::PretrainOptions small_options(const TempDir& dir, const std::string& corpus) {
  train::PretrainOptions o;
  o.corpus = {corpus};
  // Under a sanitizer the tokenizer cannot be trained in process: it is trained beforehand and given.
  if (grpo::test::sanitizer_build()) o.tokenizer = grpo::test::train_test_tokenizer(corpus, (dir / "given").string(), 40);
  o.out_dir = (dir / "pretrained").string();
  o.tokenizer_vocab = 40;
  o.steps = 60;
  o.batch_size = 16;
  o.max_length = 16;
  o.learning_rate = 3e-3;
  o.eval_every = 20;
  o.held_out_every = 10;
  return o;
}

}  // namespace

TEST_CASE("choose_masked_positions: never a special or padded position, at least one per row, about p of the rest") {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(7);
  // Rows: [CLS] w w w [SEP] [PAD]..., ids 1 and 2 special, 0 padding.
  auto ids = at::full({400, 12}, 0, at::kLong);
  auto mask = at::zeros({400, 12}, at::kLong);
  for (int b = 0; b < 400; ++b) {
    const int len = 3 + b % 9;  // 3..11 real tokens
    ids[b][0] = 1;
    for (int t = 1; t < len - 1; ++t) ids[b][t] = 5 + (b + t) % 20;
    ids[b][len - 1] = 2;
    mask.slice(1, 0, len).select(0, b).fill_(1);
  }
  const auto masked = train::choose_masked_positions(ids, mask, {1, 2, 0}, 0.15, gen);
  CHECK((masked.scalar_type() == at::kBool));
  CHECK_FALSE((masked & (ids.eq(1) | ids.eq(2) | mask.eq(0))).any().item<bool>());
  CHECK(masked.any(1).all().item<bool>());  // a row with one word gets that word
  const double maskable = (mask.eq(1) & ids.gt(2)).sum().item<double>();
  const double share = masked.sum().item<double>() / maskable;
  // Rows of n = 1..9 words: 0.15 n + 0.85^n masked on average (the draw, plus the forced pick when
  // it drew none): 11.10 of 45, a share of 0.247.
  CHECK(share == doctest::Approx(0.247).epsilon(0.1));
  at::Generator again = at::make_generator<at::CPUGeneratorImpl>(7);
  CHECK(train::choose_masked_positions(ids, mask, {1, 2, 0}, 0.15, again).equal(masked));
  CHECK_THROWS_AS(train::choose_masked_positions(ids, mask, {}, 1.0, gen), std::invalid_argument);
}

TEST_CASE("replaced_token_loss is the masked mean of binary cross-entropy (by hand)") {
  const auto logits = at::tensor({0.0f, 2.0f, -1.0f}).view({1, 3});
  const auto replaced = at::tensor({1, 0, 1}, at::kLong).view({1, 3}).to(at::kBool);
  // BCE(0, 1) = log 2, BCE(2, 0) = log(1 + e^2), BCE(-1, 1) = log(1 + e).
  const double all = (std::log(2.0) + std::log(1 + std::exp(2.0)) + std::log(1 + std::exp(1.0))) / 3;
  CHECK(train::replaced_token_loss(logits, replaced, at::ones({1, 3}, at::kLong)).item<double>() == doctest::Approx(all).epsilon(1e-6));
  const auto first_two = at::tensor({1, 1, 0}, at::kLong).view({1, 3});
  CHECK(train::replaced_token_loss(logits, replaced, first_two).item<double>() ==
        doctest::Approx((std::log(2.0) + std::log(1 + std::exp(2.0))) / 2).epsilon(1e-6));
  CHECK_THROWS_AS(train::replaced_token_loss(logits, replaced, at::ones({1, 2}, at::kLong)), std::invalid_argument);
}

TEST_CASE("run_pretrain (rtd): a snapshot that loads strictly, a held-out loss that falls, the curve in pretrain.json") {
  TempDir dir;
  const auto o = small_options(dir, write_corpus(dir, 210));
  const auto result = train::run_pretrain(o);
  CHECK(result.steps_done == 60);
  CHECK(result.held_out_texts == 21);
  CHECK(result.train_texts == 189);
  for (const char* f : {"config.json", "model.safetensors", "spm.model", "generator.safetensors", "generator_config.json",
                        "pretrain.json"})
    CHECK_MESSAGE(fs::is_regular_file(dir / "pretrained" / f), f);
  CHECK_FALSE(fs::exists(dir / "pretrained" / "tokenizer-corpus.txt"));

  // The curve: three evaluations (steps 20, 40, 60); the generator learns the corpus, and the
  // discriminator tells replaced tokens better than "nothing replaced" would.
  std::vector<const train::PretrainPoint*> evals;
  for (const auto& p : result.curve)
    if (p.held_out_mlm_loss) evals.push_back(&p);
  REQUIRE(evals.size() == 3);
  MESSAGE("held-out mlm loss " << *evals.front()->held_out_mlm_loss << " -> " << *evals.back()->held_out_mlm_loss
          << ", uniform " << std::log(static_cast<double>(result.vocab_size)));
  CHECK(*evals.back()->held_out_mlm_loss < *evals.front()->held_out_mlm_loss);
  CHECK(*evals.back()->held_out_mlm_loss < 0.8 * std::log(static_cast<double>(result.vocab_size)));
  CHECK(*evals.back()->held_out_rtd_accuracy > 1.0 - *evals.back()->held_out_replaced);
  const auto record = nlohmann::json::parse(grpo::test::read_file(dir / "pretrained" / "pretrain.json"));
  CHECK(record["objective"] == "rtd");
  CHECK(record["curve"].size() == result.curve.size());
  CHECK(record["corpus"][0]["texts"] == 210);
  CHECK(record["options"]["generator_layers"] == 2);  // half the tiny preset's four

  // The encoder loads strictly as a DeBERTa-v3 model (every key, right shapes).
  const auto config = model::load_deberta_config((dir / "pretrained" / "config.json").string());
  CHECK(config.num_hidden_layers == 4);
  CHECK(config.vocab_size == result.vocab_size);
  model::DebertaModel encoder(config);
  const auto report = model::load_encoder_weights(*encoder, io::SafetensorsFile::open((dir / "pretrained" / "model.safetensors").string()));
  CHECK(report.unexpected.empty());
  CHECK(report.prefix == "deberta.");
}

TEST_CASE("run_pretrain: GDES, the encoder's table is the generator's plus a residual only the RTD loss trains") {
  TempDir dir;
  const auto corpus = write_corpus(dir, 200);
  auto o = small_options(dir, corpus);
  o.steps = 10;
  o.eval_every = 0;
  o.max_grad_norm = 0;  // no global clipping, which would couple the two losses' step sizes
  const auto tensors = [&](const char* file) { return io::load_tensors((dir / "pretrained" / file).string()); };
  const std::string table = "deberta.embeddings.word_embeddings.weight";
  o.rtd_weight = 0;  // no RTD gradient: the residual stays zero, the tables are one
  train::run_pretrain(o);
  CHECK(tensors("model.safetensors").at(table).equal(tensors("generator.safetensors").at(table)));
  const auto generator_without = tensors("generator.safetensors");
  o.rtd_weight = 50;
  train::run_pretrain(o);
  const double apart = grpo::test::max_abs_diff(tensors("model.safetensors").at(table), tensors("generator.safetensors").at(table));
  CHECK(apart > 1e-4);
  CHECK(apart < 0.5);  // a residual, not a second table
  // No RTD gradient reaches the generator, its shared table included: every generator tensor is
  // the same bit for bit whatever the RTD weight (the stop-gradient of GDES).
  const auto generator_with = tensors("generator.safetensors");
  REQUIRE(generator_with.size() == generator_without.size());
  for (const auto& [name, value] : generator_without) CHECK_MESSAGE(generator_with.at(name).equal(value), name);
}

TEST_CASE("run_pretrain (mlm) and its errors") {
  TempDir dir;
  const auto corpus = write_corpus(dir, 200);
  auto o = small_options(dir, corpus);
  o.objective = "mlm";
  o.steps = 5;
  o.eval_every = 0;
  const auto result = train::run_pretrain(o);
  CHECK(result.curve.back().held_out_mlm_loss.has_value());
  CHECK_FALSE(result.curve.back().held_out_rtd_loss.has_value());
  CHECK_FALSE(fs::exists(dir / "pretrained" / "generator.safetensors"));

  // --float16: the encoder saved in 16 bits, loaded as float32 to the same values.
  auto half = o;
  half.float16 = true;
  train::run_pretrain(half);
  const auto file = io::SafetensorsFile::open((dir / "pretrained" / "model.safetensors").string());
  CHECK(file.find("deberta.embeddings.word_embeddings.weight")->dtype == io::DType::F16);
  const auto config = model::load_deberta_config((dir / "pretrained" / "config.json").string());
  model::DebertaModel encoder(config);
  CHECK(model::load_encoder_weights(*encoder, file).source_dtype == "F16");

  // A time limit stops before the first step: no step done, one evaluated curve point, a snapshot.
  auto timed = o;
  timed.max_seconds = 0.0;
  const auto stopped = train::run_pretrain(timed);
  CHECK(stopped.steps_done == 0);
  REQUIRE(stopped.curve.size() == 1);
  CHECK(stopped.curve[0].step == 0);
  CHECK(stopped.curve[0].held_out_mlm_loss.has_value());
  CHECK(fs::is_regular_file(dir / "pretrained" / "pretrain.json"));

  // A given tokenizer is used as it is and copied into the snapshot.
  auto given = o;
  given.tokenizer = grpo::test::train_test_tokenizer(corpus, (dir / "given-mlm").string(), 30);
  const auto with_given = train::run_pretrain(given);
  CHECK(grpo::test::read_file(dir / "pretrained" / "spm.model") == grpo::test::read_file(given.tokenizer));
  CHECK(with_given.vocab_size < result.vocab_size);

  auto bad = o;
  bad.objective = "electra";
  CHECK_THROWS_WITH_AS(train::run_pretrain(bad), doctest::Contains("unknown objective 'electra'"), std::invalid_argument);
  bad = o;
  bad.corpus = {(dir / "missing.txt").string()};
  const auto record = grpo::test::read_file(dir / "pretrained" / "pretrain.json");
  CHECK_THROWS_WITH_AS(train::run_pretrain(bad), doctest::Contains("missing.txt"), std::runtime_error);
  CHECK(grpo::test::read_file(dir / "pretrained" / "pretrain.json") == record);  // the earlier run's record survives
  bad = o;
  bad.corpus.clear();
  CHECK_THROWS_AS(train::run_pretrain(bad), std::invalid_argument);
}

TEST_CASE("a pretrained snapshot is a --base-model for SFT, with the synthetic turns in its corpus") {
  TempDir dir;
  data::write_synthetic_dataset((dir / "data").string(), {300, 4});
  auto o = small_options(dir, write_corpus(dir, 200));
  o.synthetic_dir = (dir / "data").string();
  o.tokenizer_vocab = 200;
  o.max_length = 48;
  o.steps = 10;
  o.eval_every = 0;
  const auto pre = train::run_pretrain(o);
  CHECK(pre.synthetic_texts > 0);
  CHECK(pre.train_texts == 180 + pre.synthetic_texts);  // the synthetic turns are never held out

  train::SftRunOptions run;
  run.data_dir = (dir / "data").string();
  run.out_dir = (dir / "policy").string();
  run.base_model = o.out_dir;
  train::SftOptions sft;
  sft.epochs = 1;
  sft.learning_rate = 1e-3;
  run.sft = sft;
  run.max_length = 48;
  const auto result = train::run_sft(run);
  CHECK(result.epochs.size() == 1);
  const auto loaded = policy::load_policy(run.out_dir);
  CHECK(loaded.fingerprint == result.fingerprint);
  CHECK(loaded.policy->config().vocab_size == pre.vocab_size);
}
