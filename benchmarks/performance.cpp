#include "performance.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/data/percentiles.hpp>
#include <grpo/model/deberta.hpp>
#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/protocol_child.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/emotion_policy.hpp>
#include <grpo/policy/policy_io.hpp>
#include <grpo/rl/loss.hpp>
#include <grpo/rl/sampler.hpp>
#include <grpo/runtime.hpp>
#include <grpo/text/tokenizer.hpp>
#include <grpo/train/presets.hpp>

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adamw.h>

#include <fcntl.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

namespace grpo::bench {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Median (p50), p95, p99 by nearest rank (grpo/data/percentiles.hpp) and mean of a sample, in ms.
json summary(std::vector<double> v) {
  if (v.empty()) return json(nullptr);
  double mean = 0;
  for (double x : v) mean += x;
  const auto at = data::percentiles(v, {50, 95, 99});
  return {{"median", *at[0]}, {"p95", *at[1]}, {"p99", *at[2]}, {"mean", mean / static_cast<double>(v.size())},
          {"runs", v.size()}};
}

double median_of(const json& s) { return s.is_null() ? 0.0 : s.at("median").get<double>(); }

// The encoder presets' shapes (grpo/train/presets.hpp) with the vocabulary of the model they stand
// for: microsoft/deberta-v3-base's 128,100, and for tiny the tokenizer's own (the built-in default
// model's: 8,001 pieces of the pretrained tiny-wordnet encoder), so that the loop's update and the
// sessions can run the policy on that tokenizer's ids.
model::DebertaConfig shape_config(const std::string& shape, std::int64_t tokenizer_vocab) {
  if (shape != "tiny" && shape != "base") throw std::invalid_argument("unknown shape '" + shape + "' (use tiny or base)");
  auto c = train::preset(shape).encoder;
  c.vocab_size = shape == "base" ? std::max<std::int64_t>(128100, tokenizer_vocab) : tokenizer_vocab;
  c.validate("bench shape " + shape);
  return c;
}

// A policy with random weights and the online loop's adapters (top two layers, rank 8, head copy),
// the adapters non-zero so that policy and reference differ.
policy::EmotionPolicy make_policy(const model::DebertaConfig& c, std::uint64_t seed, policy::AdapterOptions* used,
                                  Precision precision = Precision::kFloat32) {
  policy::EmotionPolicy p(c, 6);
  policy::init_weights(*p, seed);
  policy::AdapterOptions a;
  policy::inject_adapters(*p, a);
  {
    at::NoGradGuard no_grad;
    auto gen = at::make_generator<at::CPUGeneratorImpl>(seed + 1);
    for (auto& [name, t] : policy::adapter_state(*p))
      if (name.find("lora_B") != std::string::npos) t.normal_(0.0, 0.02, gen);
  }
  p->eval();
  policy::pack_frozen_weights(*p, 0, precision);  // what the online loop does (no-op with BLAS kernels)
  if (used != nullptr) *used = a;
  return p;
}

at::Tensor random_ids(std::int64_t B, std::int64_t L, std::int64_t vocab, at::Generator& gen) {
  auto ids = at::randint(5, vocab, {B, L}, gen, at::TensorOptions().dtype(at::kLong));
  ids.select(1, 0).fill_(1);      // [CLS]
  ids.select(1, L - 1).fill_(2);  // [SEP]
  return ids;
}

// The encoder's linear layers one decision multiplies through (the relative projections are cached).
std::vector<nn::LoraLinear> decision_linears(policy::EmotionPolicyImpl& p) {
  std::vector<nn::LoraLinear> out;
  for (auto& [name, lin] : p.lora_layers()) {
    if (name.rfind("deberta.encoder.layer.", 0) != 0) continue;
    if (name.find("pos_") != std::string::npos) continue;
    out.push_back(lin);
  }
  return out;
}

double decision_gflop(policy::EmotionPolicyImpl& p, std::int64_t L) {
  double f = 0;
  for (auto& lin : decision_linears(p))
    f += 2.0 * static_cast<double>(L) * static_cast<double>(lin->in_features()) * static_cast<double>(lin->out_features());
  return f / 1e9;
}

struct Interleaved {
  std::vector<std::string> names;
  std::vector<std::function<double()>> runs;  // each returns its own timed ms
};

// Runs every variant `warmup` times, then `runs` rounds of one run each (so that a slow moment of
// the machine hits every variant alike); returns a summary per name.
std::map<std::string, json> interleave(const Interleaved& v, int runs, int warmup) {
  for (int i = 0; i < warmup; ++i)
    for (const auto& f : v.runs) f();
  std::map<std::string, std::vector<double>> ms;
  for (int i = 0; i < runs; ++i)
    for (std::size_t k = 0; k < v.runs.size(); ++k) ms[v.names[k]].push_back(v.runs[k]());
  std::map<std::string, json> out;
  for (auto& [name, xs] : ms) out[name] = summary(xs);
  return out;
}

// `reduced`: the same policy with bfloat16 packs, or null.
json bench_decisions(policy::EmotionPolicyImpl& p, policy::EmotionPolicyImpl* reduced, const model::DebertaConfig& c,
                     const BenchOptions& o, at::Generator& gen) {
  const auto first = policy::first_adapted_layer(p);
  auto& encoder = *p.deberta->encoder;
  const auto projections = encoder.relative_projections();  // at load time / once per published update
  rl::SamplerOptions sopt;
  sopt.group_size = o.group_size;
  auto sample_gen = at::make_generator<at::CPUGeneratorImpl>(o.seed + 7);
  json rows = json::array();
  for (const auto L : o.lengths) {
    if (L < 2 || L > c.max_position_embeddings) throw std::invalid_argument("decision length out of range: " + std::to_string(L));
    const auto mask = at::ones({1, L}, at::kLong);
    at::NoGradGuard no_grad;
    // Same results: the probabilities of the two ways on one input.
    {
      auto ids = random_ids(1, L, c.vocab_size, gen);
      auto cached = at::softmax(p.logits_from(p.hidden_below(ids, mask, first, projections), mask, first, projections), -1);
      encoder.set_use_all_relative_rows(true);
      auto naive = at::softmax(p.forward(ids, mask), -1);
      encoder.set_use_all_relative_rows(false);
      rows.push_back({{"length", L}, {"max_prob_diff", (cached - naive).abs().max().item<double>()}});
      if (reduced != nullptr) {  // 32 turns: how far bfloat16 moves the probabilities
        auto many = random_ids(32, L, c.vocab_size, gen);
        const auto m32 = at::ones({32, L}, at::kLong);
        auto exact = at::softmax(p.logits_from(p.hidden_below(many, m32, first, projections), m32, first, projections), -1);
        auto bf = at::softmax(reduced->forward(many, m32), -1);
        rows.back()["bfloat16_max_prob_diff"] = (exact - bf).abs().max().item<double>();
        rows.back()["bfloat16_argmax_agreement"] = (exact.argmax(-1) == bf.argmax(-1)).to(at::kFloat).mean().item<double>();
      }
    }
    auto& row = rows.back();
    // grpo's decision of B turns of L tokens through `q` (EmotionManager::decide, or decide_batch
    // for B > 1), in ms per turn.
    const auto decision_run = [&](policy::EmotionPolicyImpl& q, const std::vector<model::RelativeProjections>& proj,
                                  std::int64_t B) {
      return [&, B] {
        auto ids = random_ids(B, L, c.vocab_size, gen);
        const auto mb = at::ones({B, L}, at::kLong);
        const auto t0 = Clock::now();
        auto hidden = q.hidden_below(ids, mb, first, proj);
        auto logits = q.logits_from(hidden, mb, first, proj);
        auto s = rl::sample_groups(logits, sopt, sample_gen);
        (void)s.displayed_class[0].item<std::int64_t>();
        return ms_since(t0) / static_cast<double>(B);
      };
    };
    // The floor: the same linear products alone, same kernels and threads.
    const auto floor_run = [&](std::vector<nn::LoraLinear> linears) {
      return [&, linears]() mutable {
        std::vector<at::Tensor> inputs;
        for (auto& lin : linears) inputs.push_back(at::randn({1, L, lin->in_features()}, gen));
        const auto t0 = Clock::now();
        at::Tensor y;
        for (std::size_t i = 0; i < linears.size(); ++i) y = linears[i]->base_forward(inputs[i]);
        (void)y[0][0][0].item<float>();
        return ms_since(t0);
      };
    };
    Interleaved v;
    v.names = {"cached", "naive", "floor", "reference"};
    v.runs.push_back(decision_run(p, projections, 1));  // what EmotionManager::decide does
    v.runs.push_back([&] {  // the straightforward way: one Hugging Face-style forward (every relative row), no reference
      auto ids = random_ids(1, L, c.vocab_size, gen);
      const auto t0 = Clock::now();
      encoder.set_use_all_relative_rows(true);
      auto logits = p.forward(ids, mask);
      encoder.set_use_all_relative_rows(false);
      auto s = rl::sample_groups(logits, sopt, sample_gen);
      (void)s.displayed_class[0].item<std::int64_t>();
      return ms_since(t0);
    });
    v.runs.push_back(floor_run(decision_linears(p)));
    v.runs.push_back([&] {  // off the critical path: the reference's log-probabilities of a buffered turn
      auto ids = random_ids(1, L, c.vocab_size, gen);
      auto hidden = p.hidden_below(ids, mask, first, projections);
      const auto t0 = Clock::now();
      policy::AdaptersOff off(p);
      auto ref = at::log_softmax(p.logits_from(hidden, mask, first), -1);
      (void)ref[0][0].item<float>();
      return ms_since(t0);
    });
    // The opt-in variants.
    const auto reduced_projections = reduced != nullptr ? reduced->deberta->encoder->relative_projections()
                                                        : std::vector<model::RelativeProjections>{};
    if (reduced != nullptr) {
      v.names.push_back("bfloat16");  // grpo's decision with the bfloat16 frozen weights
      v.runs.push_back(decision_run(*reduced, reduced_projections, 1));
      v.names.push_back("bfloat16_floor");
      v.runs.push_back(floor_run(decision_linears(*reduced)));
    }
    const auto nb = o.decision_batch;
    if (nb > 1) {
      v.names.push_back("batched");  // decide_batch: nb pending turns in one pass; the time per turn
      v.runs.push_back(decision_run(p, projections, nb));
    }
    auto s = interleave(v, o.runs, o.warmup);
    row["gflop"] = decision_gflop(p, L);
    for (auto& [name, js] : s) row[name] = js;
    row["naive_over_cached"] = median_of(s["naive"]) / median_of(s["cached"]);
    row["cached_over_floor"] = median_of(s["cached"]) / median_of(s["floor"]);
    row["floor_gflops"] = decision_gflop(p, L) / (median_of(s["floor"]) / 1000.0);
    if (reduced != nullptr) {
      row["float32_over_bfloat16"] = median_of(s["cached"]) / median_of(s["bfloat16"]);
      row["bfloat16_over_floor"] = median_of(s["bfloat16"]) / median_of(s["bfloat16_floor"]);
    }
    if (nb > 1) {
      row["batch"] = nb;
      row["single_over_batched"] = median_of(s["cached"]) / median_of(s["batched"]);
    }
    std::cerr << "  decision L=" << L << ": cached " << median_of(s["cached"]) << " ms, naive " << median_of(s["naive"])
              << " ms, floor " << median_of(s["floor"]) << " ms";
    if (reduced != nullptr) std::cerr << ", bfloat16 " << median_of(s["bfloat16"]) << " ms";
    if (nb > 1) std::cerr << ", batched " << median_of(s["batched"]) << " ms per decision";
    std::cerr << "\n";
  }
  return rows;
}

// How far 16-bit word embeddings (the online loop's default) move the probabilities: 32 random
// turns of 32 tokens, the policy with its adapters.
double embeddings16_effect(policy::EmotionPolicyImpl& p, const model::DebertaConfig& c, at::Generator& gen) {
  at::NoGradGuard no_grad;
  auto ids = random_ids(32, 32, c.vocab_size, gen);
  auto mask = at::ones({32, 32}, at::kLong);
  auto& words = p.deberta->embeddings->word_embeddings->weight;
  const auto exact = at::softmax(p.forward(ids, mask), -1);
  auto fp32 = words.detach().clone();
  words.set_data(fp32.to(at::kHalf));
  const auto half = at::softmax(p.forward(ids, mask), -1);
  words.set_data(fp32);
  return (exact - half).abs().max().item<double>();
}

json bench_update(policy::EmotionPolicyImpl& p, const model::DebertaConfig& c, const BenchOptions& o,
                  at::Generator& gen) {
  const auto first = policy::first_adapted_layer(p);
  auto& encoder = *p.deberta->encoder;
  const auto projections = encoder.relative_projections();
  const auto B = o.update_batch, L = o.update_length, G = o.group_size;
  const auto mask = at::ones({B, L}, at::kLong);
  const auto params = policy::adapter_parameters(p);
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(1e-5));
  rl::SamplerOptions sopt;
  sopt.group_size = G;
  rl::LossOptions lopt;
  auto sample_gen = at::make_generator<at::CPUGeneratorImpl>(o.seed + 9);

  // One batch of buffered turns as the loop keeps them: the frozen layers' output, the decision's
  // sampling distribution and candidates, the rewards, and the reference's log-probabilities.
  struct Batch {
    at::Tensor ids, hidden, logp_old, candidates, advantages, logp_ref;
  };
  auto make_batch = [&] {
    at::NoGradGuard no_grad;
    Batch b;
    b.ids = random_ids(B, L, c.vocab_size, gen);
    b.hidden = p.hidden_below(b.ids, mask, first, projections);
    auto logits = p.logits_from(b.hidden, mask, first, projections);
    auto s = rl::sample_groups(logits, sopt, sample_gen);
    b.candidates = s.candidates;
    b.logp_old = s.logp;
    auto rewards = at::randint(-1, 3, {B, G}, gen).to(at::kFloat);
    b.advantages = rl::group_advantages(rewards).values;
    policy::AdaptersOff off(p);
    b.logp_ref = at::log_softmax(p.logits_from(b.hidden, mask, first, projections), -1);
    return b;
  };
  auto step = [&](const at::Tensor& logp, const Batch& b, const at::Tensor& logp_ref) {
    auto terms = rl::grpo_loss(logp, b.logp_old, b.candidates, b.advantages, logp_ref, lopt);
    optimizer.zero_grad();
    terms.loss.backward();
    torch::nn::utils::clip_grad_norm_(params, 1.0);
    optimizer.step();
  };
  Interleaved v;
  v.names = {"one_pass", "naive"};
  v.runs.push_back([&] {  // one of the loop's optimizer passes: the trainable layers from the kept frozen outputs and reference
    auto b = make_batch();
    const auto t0 = Clock::now();
    auto logp = at::log_softmax(p.logits_from(b.hidden, mask, first), -1);
    step(logp, b, b.logp_ref);
    return ms_since(t0);
  });
  v.runs.push_back([&] {  // as a PEFT user writes it: the whole policy with gradients, the whole reference, one step
    auto b = make_batch();
    const auto t0 = Clock::now();
    encoder.set_use_all_relative_rows(true);
    auto logp = at::log_softmax(p.forward(b.ids, mask), -1);
    at::Tensor ref;
    {
      at::NoGradGuard no_grad;
      policy::AdaptersOff off(p);
      ref = at::log_softmax(p.forward(b.ids, mask), -1);
    }
    encoder.set_use_all_relative_rows(false);
    step(logp, b, ref);
    return ms_since(t0);
  });
  const int runs = std::max(5, o.runs / 3);
  auto s = interleave(v, runs, std::min(o.warmup, 2));
  json out = {{"batch", B}, {"length", L}, {"group", G}, {"optimizer_steps", 1}, {"adapted_layers", c.num_hidden_layers - first}};
  for (auto& [name, js] : s) out[name] = js;
  out["naive_over_one_pass"] = median_of(s["naive"]) / median_of(s["one_pass"]);
  std::cerr << "  update " << B << " x " << L << ": one optimizer pass from the cache " << median_of(s["one_pass"])
            << " ms, naive (forward, reference, step) " << median_of(s["naive"]) << " ms\n";
  return out;
}

// ---------------------------------------------------------------------------------------------
// The loop's update as it runs: EmotionManager's own update (the reference's pass, every optimizer
// pass, publishing, the checkpoint), in this process, on a policy directory, each part timed by the
// manager itself (UpdateReport::times).

std::string turn_text(std::mt19937_64& rng, int words);  // below, with the sessions

struct SizedTurn {
  std::string human, robot;
  std::int64_t tokens = 0;  // of format_turn(human, robot)
};

// A turn of at least `tokens` tokens with this tokenizer (words added until it is that long).
SizedTurn turn_of_length(const text::DebertaTokenizer& tok, std::mt19937_64& rng, std::int64_t tokens) {
  SizedTurn t{turn_text(rng, 1), "Wow!", 0};
  for (;;) {
    t.tokens = static_cast<std::int64_t>(tok.encode(text::format_turn(t.human, t.robot)).size());
    if (t.tokens >= tokens) return t;
    t.human += " " + turn_text(rng, 1);
  }
}

// Median of fsync() of a freshly written 4 KB file in `dir`: what each file of a checkpoint pays.
json fsync_alone(const std::string& dir, int runs) {
  std::vector<double> ms;
  const std::string path = (fs::path(dir) / "fsync-probe").string();
  const std::string block(4096, 'x');
  for (int i = 0; i < runs; ++i) {
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) throw std::runtime_error("cannot write " + path);
    if (::write(fd, block.data(), block.size()) != static_cast<ssize_t>(block.size())) {
      ::close(fd);
      throw std::runtime_error("cannot write " + path);
    }
    const auto t0 = Clock::now();
    const int rc = ::fsync(fd);
    ms.push_back(ms_since(t0));
    ::close(fd);
    if (rc != 0) throw std::runtime_error("fsync failed on " + path);
  }
  fs::remove(path);
  return summary(ms);
}

json bench_loop_update(const std::string& policy_dir, const BenchOptions& o, const std::string& shape, int replay_turns,
                       Precision precision) {
  const auto state = (fs::path(o.work_dir) / (shape + "-update-state")).string();
  fs::remove_all(state);
  online::OnlineOptions oo;
  oo.policy_dir = policy_dir;
  oo.state_dir = state;
  oo.batch_turns = static_cast<int>(o.update_batch);
  oo.group_size = o.group_size;
  oo.replay_turns = replay_turns;
  oo.sync_updates = true;  // each batch's last answer runs the update: the parts are this update's alone
  oo.num_threads = o.threads;
  oo.kernels = o.kernels;
  oo.seed = o.seed;
  oo.precision = precision;
  std::vector<online::UpdateReport> reports;
  json out;
  {
    online::EmotionManager m(oo);
    m.on_update([&reports](const online::UpdateReport& r) { reports.push_back(r); });
    const auto tok = text::DebertaTokenizer::load((fs::path(policy_dir) / "spm.model").string());
    std::mt19937_64 rng(o.seed + 11);
    // Warm-up updates until the replay memory holds what a long session's does (and one more), and
    // at least 3: the first updates of a process make oneDNN's primitives for their row counts and
    // grow the heap (measured at base size: the second update 20% slower than the fourth).
    const int warm =
        std::max(3, replay_turns > 0 ? static_cast<int>((replay_turns + o.update_batch - 1) / o.update_batch) + 1 : 0);
    const int timed = std::max(3, o.runs / 10);
    std::vector<double> tokens;
    for (int u = 0; u < warm + timed; ++u)
      for (std::int64_t k = 0; k < o.update_batch; ++k) {
        const auto turn = turn_of_length(tok, rng, o.update_length);
        tokens.push_back(static_cast<double>(turn.tokens));
        const auto d = m.decide(turn.human, turn.robot);
        m.feedback(d.id, rng() % 3 != 0);  // the batch's last answer returns after its update
      }
    m.finish();
    if (static_cast<int>(reports.size()) != warm + timed)
      throw std::runtime_error("the loop's update: " + std::to_string(reports.size()) + " updates, expected " +
                               std::to_string(warm + timed));
    reports.erase(reports.begin(), reports.begin() + warm);
    std::vector<double> total, prepare, reference, publish, checkpoint, without_checkpoint, replayed;
    std::vector<std::vector<double>> passes;
    for (const auto& r : reports) {
      if (r.discarded) throw std::runtime_error("the loop's update was discarded: " + r.error);
      total.push_back(r.ms);
      prepare.push_back(r.times.prepare);
      reference.push_back(r.times.reference);
      publish.push_back(r.times.publish);
      checkpoint.push_back(r.times.checkpoint);
      without_checkpoint.push_back(r.ms - r.times.checkpoint);
      replayed.push_back(static_cast<double>(r.replayed));
      if (passes.size() < r.times.passes.size()) passes.resize(r.times.passes.size());
      for (std::size_t i = 0; i < r.times.passes.size(); ++i) passes[i].push_back(r.times.passes[i]);
    }
    json pass_rows = json::array();
    for (auto& p : passes) pass_rows.push_back(summary(p));
    out = {{"precision", precision_name(oo.precision)}, {"new_turns", o.update_batch}, {"replayed_turns", summary(replayed)}, {"tokens_per_turn", summary(tokens)},
           {"group", o.group_size}, {"passes", oo.update_epochs}, {"updates_timed", timed},
           {"total", summary(total)}, {"without_checkpoint", summary(without_checkpoint)}, {"prepare", summary(prepare)},
           {"reference", summary(reference)}, {"pass", pass_rows}, {"publish", summary(publish)},
           {"checkpoint", summary(checkpoint)}};
  }
  out["fsync_4kb"] = fsync_alone(o.work_dir, 20);
  fs::remove_all(state);
  std::cerr << "  the loop's update (" << precision_name(oo.precision) << ", " << o.update_batch << " new turns + " << median_of(out["replayed_turns"])
            << " replayed, " << oo.update_epochs << " passes): " << median_of(out["total"]) << " ms, of which reference "
            << median_of(out["reference"]) << ", passes";
  for (const auto& p : out["pass"]) std::cerr << " " << median_of(p);
  std::cerr << ", publish " << median_of(out["publish"]) << ", checkpoint " << median_of(out["checkpoint"])
            << " (fsync of 4 KB alone " << median_of(out["fsync_4kb"]) << ")\n";
  return out;
}

// How long feedback() takes to acknowledge an answer, per answer (median ms), with its log record
// synced (disk, the default), handed to the kernel only (os), and eight answers given together
// (feedback_batch, one sync; the time divided by 8). No update runs: the answers stay buffered.
json bench_answer_ack(const std::string& policy_dir, const BenchOptions& o, const std::string& shape) {
  const auto tok = text::DebertaTokenizer::load((fs::path(policy_dir) / "spm.model").string());
  json out;
  for (const char* mode : {"disk", "os", "disk_batch_of_8"}) {
    const auto state = (fs::path(o.work_dir) / (shape + "-ack-state")).string();
    fs::remove_all(state);
    online::OnlineOptions oo;
    oo.policy_dir = policy_dir;
    oo.state_dir = state;
    oo.batch_turns = 100000;  // never an update: only the answer's own cost is timed
    oo.feedback_window = 100000;
    oo.num_threads = o.threads;
    oo.kernels = o.kernels;
    oo.seed = o.seed;
    oo.answer_durability = std::string(mode) == "os" ? online::AnswerDurability::kOs : online::AnswerDurability::kDisk;
    const bool batched = std::string(mode) == "disk_batch_of_8";
    std::vector<double> per_answer;
    {
      online::EmotionManager m(oo);
      std::mt19937_64 rng(o.seed + 13);
      const auto turn = turn_of_length(tok, rng, 16);
      const int rounds = std::max(20, o.runs);
      for (int r = 0; r < rounds; ++r) {
        std::vector<online::Answer> answers;
        for (int k = 0; k < (batched ? 8 : 1); ++k) answers.push_back({m.decide(turn.human, turn.robot).id, rng() % 2 == 0});
        const auto t0 = Clock::now();
        if (batched) m.feedback_batch(answers);
        else m.feedback(answers[0].id, answers[0].approved);
        per_answer.push_back(ms_since(t0) / static_cast<double>(answers.size()));
      }
      m.finish();
    }
    fs::remove_all(state);
    out[mode] = summary(per_answer);
  }
  std::cerr << "  an answer acknowledged: disk " << median_of(out["disk"]) << " ms, os " << median_of(out["os"])
            << " ms, disk in a batch of 8 " << median_of(out["disk_batch_of_8"]) << " ms per answer\n";
  return out;
}

// ---------------------------------------------------------------------------------------------
// Sessions: `grpo online` as a robot stack drives it, in a fresh process.

std::map<std::string, double> proc_status_kb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::map<std::string, double> out;
  for (std::string line; std::getline(in, line);) {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    const auto key = line.substr(0, colon);
    if (key == "VmHWM" || key == "VmRSS") out[key] = std::atof(line.c_str() + colon + 1);
  }
  return out;
}

std::string turn_text(std::mt19937_64& rng, int words) {
  static const std::vector<std::string> vocab = {
      "i",     "like",  "the",   "red",   "ball",   "we",    "can",    "play",  "together", "today", "look",
      "at",    "my",    "new",   "drawing", "it",   "is",    "a",      "big",   "dog",      "that",  "runs",
      "fast",  "why",   "did",   "you",   "stop",   "please", "come",  "here",  "tell",     "me",    "story",
      "about", "space", "and",   "stars", "friends", "happy", "sad",   "wow",   "no",       "yes",   "again"};
  std::string out;
  for (int i = 0; i < words; ++i) {
    if (i) out += ' ';
    out += vocab[rng() % vocab.size()];
  }
  return out;
}

json run_session(const std::string& shape, const std::string& policy_dir, const BenchOptions& o, Precision precision) {
  const auto state = (fs::path(o.work_dir) / (shape + "-state")).string();
  fs::remove_all(state);
  std::vector<std::string> argv = {o.grpo_binary, "online", "--mode", "jsonl", "--policy", policy_dir,
                                   "--state", state, "--threads", std::to_string(o.threads), "--kernels", matmul_kernels_name(o.kernels),
                                   "--precision", precision_name(precision)};
  if (!o.session_yield) argv.push_back("--no-yield");
  std::mt19937_64 rng(o.seed);
  auto turn = [&](int i) {
    return json{{"type", "turn"}, {"id", "b" + std::to_string(i)}, {"human", turn_text(rng, 12)},
                {"robot", turn_text(rng, 9)}};
  };
  const auto t0 = Clock::now();
  online::ProtocolChild child(argv);
  child.send(turn(0));
  double ready_ms = 0, first_ms = 0;
  std::vector<double> decision_ms, update_ms, update_turns, round_trip_ms;
  int updates = 0;
  // Every wait is bounded: a session that stops answering is killed and reported, never waited for.
  constexpr int kReplyTimeoutMs = 300000;
  auto read_until = [&](const std::string& type) {
    for (;;) {
      auto j = child.receive(kReplyTimeoutMs);
      const auto t = j.value("type", "");
      if (t == "ready") ready_ms = ms_since(t0);
      if (t == "update" && !j.value("discarded", false)) {  // a discarded update applied nothing
        ++updates;
        update_ms.push_back(j.value("ms", 0.0));
        update_turns.push_back(j.value("batch", 0.0));
      }
      if (t == "error") throw std::runtime_error("grpo online answered an error: " + j.dump());
      if (t == type) return j;
    }
  };
  auto first = read_until("decision");
  first_ms = ms_since(t0);
  const double first_latency = first.value("latency_ms", 0.0);  // cold: reported apart from the others
  const int n = o.session_decisions;
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      const auto t1 = Clock::now();
      child.send(turn(i));
      auto d = read_until("decision");
      round_trip_ms.push_back(ms_since(t1));
      decision_ms.push_back(d.value("latency_ms", 0.0));
    }
    child.send({{"type", "feedback"}, {"id", "b" + std::to_string(i)}, {"approved", rng() % 3 != 0}});
    read_until("ack");
  }
  // Until every answer that fills a batch is applied: a learner that fell behind merges waiting
  // turns into larger updates, so the number of updates is not known in advance; the stats say
  // when nothing is running and less than a batch waits.
  const auto settle_deadline = Clock::now() + std::chrono::milliseconds(kReplyTimeoutMs);
  for (int k = 0;; ++k) {
    child.send({{"type", "stats"}, {"id", "settle" + std::to_string(k)}});
    const auto st = read_until("stats");
    if (!st.value("update_running", true) && st.value("buffered", 0) < 8) break;  // 8: grpo online's batch
    if (Clock::now() > settle_deadline) {
      child.kill();
      throw std::runtime_error("grpo online's updates did not finish within " + std::to_string(kReplyTimeoutMs / 1000) + " s");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  double applied = 0, update_total = 0;
  for (std::size_t i = 0; i < update_ms.size(); ++i) {
    applied += update_turns[i];
    update_total += update_ms[i];
  }
  const auto mem = proc_status_kb(child.pid());
  child.close_input();
  read_until("summary");
  const int status = child.wait();
  fs::remove_all(state);
  if (status != 0) throw std::runtime_error("grpo online exited with status " + std::to_string(status));
  return {{"precision", precision_name(precision)}, {"yield_to_decisions", o.session_yield}, {"start_to_ready_ms", ready_ms}, {"start_to_first_decision_ms", first_ms},
          {"decisions", n}, {"updates", updates}, {"first_decision_latency_ms", first_latency},
          {"decision_latency_ms", summary(decision_ms)}, {"decision_round_trip_ms", summary(round_trip_ms)},
          {"update_ms", summary(update_ms)}, {"update_turns", summary(update_turns)},
          {"update_ms_per_turn", applied > 0 ? update_total / applied : 0.0},
          {"vmhwm_mb", mem.count("VmHWM") ? mem.at("VmHWM") / 1024.0 : 0.0},
          {"vmrss_mb", mem.count("VmRSS") ? mem.at("VmRSS") / 1024.0 : 0.0}};
}

// ---------------------------------------------------------------------------------------------
// The machine

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

std::string blas_in_use() {
  std::ifstream in("/proc/self/maps");
  std::string found;
  for (std::string line; std::getline(in, line);) {
    const auto slash = line.find('/');
    if (slash == std::string::npos) continue;
    const auto path = line.substr(slash);
    if (path.find("blas") != std::string::npos && found.find(path) == std::string::npos)
      found += (found.empty() ? "" : ", ") + path;
  }
  std::error_code ec;
  const auto alt = fs::canonical("/usr/lib/x86_64-linux-gnu/libblas.so.3", ec);
  if (!ec) found += (found.empty() ? "" : "; ") + std::string("libblas.so.3 -> ") + alt.string();
  return found.empty() ? "unknown" : found;
}

json machine() {
  const char* coretype = std::getenv("OPENBLAS_CORETYPE");
  return {{"cpu", cpu_model()}, {"cores", std::thread::hardware_concurrency()}, {"threads", num_threads()},
          {"kernels", matmul_kernels_name(matmul_kernels())}, {"blas", blas_in_use()},
          {"OPENBLAS_CORETYPE", coretype ? json(coretype) : json(nullptr)}};
}

}  // namespace

json run_benchmark(const BenchOptions& o) {
  std::signal(SIGPIPE, SIG_IGN);  // a session child that died is reported by the failed write
  set_num_threads(o.threads);
  set_matmul_kernels(o.kernels);
  if (o.runs < 1 || o.warmup < 0) throw std::invalid_argument("--runs must be >= 1 and --warmup >= 0");
  json result = {{"machine", machine()}, {"shapes", json::array()}};
  auto gen = at::make_generator<at::CPUGeneratorImpl>(o.seed);
  if (o.spm_model.empty() || o.work_dir.empty())
    throw std::invalid_argument("the loop's update and the sessions need a tokenizer (--spm) and a work directory");
  const auto tokenizer_vocab = text::DebertaTokenizer::load(o.spm_model).vocab_size();
  for (const auto& shape : o.shapes) {
    const auto c = shape_config(shape, tokenizer_vocab);
    std::cerr << "grpo bench: " << shape << " shape (" << c.num_hidden_layers << " layers, hidden " << c.hidden_size
              << ", vocabulary " << c.vocab_size << "), " << num_threads() << " thread(s), "
              << matmul_kernels_name(matmul_kernels()) << " kernels\n";
    json s = {{"shape", shape},
              {"config", {{"layers", c.num_hidden_layers}, {"hidden", c.hidden_size}, {"heads", c.num_attention_heads},
                          {"intermediate", c.intermediate_size}, {"vocabulary", c.vocab_size},
                          {"position_buckets", c.position_buckets}}}};
    {
      policy::AdapterOptions adapters;
      auto p = make_policy(c, o.seed, &adapters);
      std::int64_t n = 0;
      for (const auto& t : p->parameters()) n += t.numel();
      s["parameters"] = n;
      policy::EmotionPolicy reduced{nullptr};
      if (o.bfloat16 && matmul_kernels() == MatmulKernels::kOneDnn)  // the same weights (same seed), bfloat16 packs
        reduced = make_policy(c, o.seed, nullptr, Precision::kBFloat16);
      s["decision"] = bench_decisions(*p, reduced ? reduced.get() : nullptr, c, o, gen);
      reduced = policy::EmotionPolicy(nullptr);
      s["embeddings16_max_prob_diff"] = embeddings16_effect(*p, c, gen);
      s["update"] = bench_update(*p, c, o, gen);
      // The loop's own update and the sessions run on this policy saved as a directory.
      const auto dir = (fs::path(o.work_dir) / (shape + "-policy")).string();
      fs::remove_all(dir);
      policy::remove_adapters(*p);
      policy::save_policy(*p, o.spm_model, data::LabelSet::paper_default(), 128, dir);
      p = policy::EmotionPolicy(nullptr);  // measured alone: the loop's manager, then a session's process
      s["update_loop"] = bench_loop_update(dir, o, shape, online::OnlineOptions().replay_turns, Precision::kFloat32);
      s["update_loop_no_replay"] = bench_loop_update(dir, o, shape, 0, Precision::kFloat32);
      if (o.bfloat16 && matmul_kernels() == MatmulKernels::kOneDnn)
        s["update_loop_no_replay_bfloat16"] = bench_loop_update(dir, o, shape, 0, Precision::kBFloat16);
      s["answer_ack"] = bench_answer_ack(dir, o, shape);
      if (o.session) {
        if (o.grpo_binary.empty()) throw std::invalid_argument("a session needs the grpo binary");
        std::cerr << "  session: " << o.session_decisions << " decisions through grpo online\n";
        s["session"] = run_session(shape, dir, o, Precision::kFloat32);
        std::cerr << "  session: first decision after " << s["session"]["start_to_first_decision_ms"].get<double>()
                  << " ms, VmHWM " << s["session"]["vmhwm_mb"].get<double>() << " MB\n";
        if (o.bfloat16 && matmul_kernels() == MatmulKernels::kOneDnn) {
          s["session_bfloat16"] = run_session(shape, dir, o, Precision::kBFloat16);
          std::cerr << "  session, bfloat16: first decision after "
                    << s["session_bfloat16"]["start_to_first_decision_ms"].get<double>() << " ms, VmHWM "
                    << s["session_bfloat16"]["vmhwm_mb"].get<double>() << " MB\n";
        }
      }
      fs::remove_all(dir);
    }
    result["shapes"].push_back(s);
  }
  return result;
}

std::string format_tables(const json& r) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(1);
  const auto& m = r.at("machine");
  out << "Machine: " << m.at("cpu").get<std::string>() << ", " << m.at("cores").get<unsigned>() << " cores, "
      << m.at("threads").get<int>() << " thread(s), " << m.at("kernels").get<std::string>() << " kernels, BLAS "
      << m.at("blas").get<std::string>() << ", OPENBLAS_CORETYPE "
      << (m.at("OPENBLAS_CORETYPE").is_null() ? std::string("unset") : m.at("OPENBLAS_CORETYPE").get<std::string>())
      << "\n\n";
  const auto ms = [](const json& s) { return s.is_null() ? 0.0 : s.at("median").get<double>(); };
  const auto p95 = [](const json& s) { return s.is_null() ? 0.0 : s.at("p95").get<double>(); };
  out << "| shape | figure | grpo (median / p95 ms) | naive (median / p95 ms) | naive / grpo | GEMM floor (ms) | grpo / floor |\n"
      << "|---|---|---|---|---|---|---|\n";
  for (const auto& s : r.at("shapes")) {
    const auto shape = s.at("shape").get<std::string>();
    for (const auto& d : s.at("decision")) {
      out << "| " << shape << " | decision, L = " << d.at("length").get<std::int64_t>() << " | " << ms(d.at("cached")) << " / "
          << p95(d.at("cached")) << " | " << ms(d.at("naive")) << " / " << p95(d.at("naive")) << " | "
          << d.at("naive_over_cached").get<double>() << "x | " << ms(d.at("floor")) << " | "
          << d.at("cached_over_floor").get<double>() << "x |\n";
    }
    const auto& u = s.at("update");
    out << "| " << shape << " | one optimizer pass, " << u.at("batch").get<std::int64_t>() << " turns x "
        << u.at("length").get<std::int64_t>() << " tokens, G = " << u.at("group").get<std::int64_t>()
        << " (grpo: adapted layers from the kept frozen outputs; naive: forward with gradients, reference forward, step) | "
        << ms(u.at("one_pass")) << " / " << p95(u.at("one_pass")) << " | " << ms(u.at("naive")) << " / " << p95(u.at("naive"))
        << " | " << u.at("naive_over_one_pass").get<double>() << "x | | |\n";
  }
  out << "\nThe loop's update (EmotionManager's own, each part timed by it; median ms):\n\n"
      << "| shape | learner | precision | turns x tokens | total / p95 | without checkpoint | prepare | reference pass | optimizer passes | publish | checkpoint | fsync of 4 KB alone |\n"
      << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& s : r.at("shapes"))
    for (const char* key : {"update_loop", "update_loop_no_replay", "update_loop_no_replay_bfloat16"}) {
      if (!s.contains(key)) continue;
      const auto& u = s.at(key);
      out << "| " << s.at("shape").get<std::string>() << " | " << (std::string(key) == "update_loop" ? "default" : "no replay")
          << " | " << u.at("precision").get<std::string>() << " | " << u.at("new_turns").get<std::int64_t>() << " new + " << ms(u.at("replayed_turns")) << " replayed x "
          << ms(u.at("tokens_per_turn")) << " | " << ms(u.at("total")) << " / " << p95(u.at("total")) << " | "
          << ms(u.at("without_checkpoint")) << " | " << ms(u.at("prepare")) << " | " << ms(u.at("reference")) << " | ";
      bool first = true;
      for (const auto& pass : u.at("pass")) {
        out << (first ? "" : " + ") << ms(pass);
        first = false;
      }
      out << " | " << ms(u.at("publish")) << " | " << ms(u.at("checkpoint")) << " | " << ms(u.at("fsync_4kb")) << " |\n";
    }
  out << "\nAn answer acknowledged (feedback() until it returns, per answer, median / p95 ms; no update running):\n\n"
      << "| shape | disk (record synced, the default) | os (handed to the kernel) | disk, 8 answers together |\n|---|---|---|---|\n";
  for (const auto& s : r.at("shapes")) {
    if (!s.contains("answer_ack")) continue;
    const auto& a = s.at("answer_ack");
    out << "| " << s.at("shape").get<std::string>();
    for (const char* key : {"disk", "os", "disk_batch_of_8"}) out << " | " << ms(a.at(key)) << " / " << p95(a.at(key));
    out << " |\n";
  }
  bool opt_in = false;
  for (const auto& s : r.at("shapes"))
    for (const auto& d : s.at("decision")) opt_in = opt_in || d.contains("bfloat16") || d.contains("batched");
  if (opt_in) {
    out << "\n| shape | decision | float32 (median ms) | bfloat16 (median / p95 ms) | float32 / bfloat16 | bfloat16 floor (ms) | "
           "bfloat16 / floor | max abs p diff | argmax agrees | batched, per decision (median ms) | single / batched |\n"
        << "|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& s : r.at("shapes"))
      for (const auto& d : s.at("decision")) {
        out << "| " << s.at("shape").get<std::string>() << " | L = " << d.at("length").get<std::int64_t>() << " | "
            << ms(d.at("cached")) << " | ";
        if (d.contains("bfloat16")) {
          out << ms(d.at("bfloat16")) << " / " << p95(d.at("bfloat16")) << " | " << d.at("float32_over_bfloat16").get<double>()
              << "x | " << ms(d.at("bfloat16_floor")) << " | " << d.at("bfloat16_over_floor").get<double>() << "x | "
              << std::scientific << d.at("bfloat16_max_prob_diff").get<double>() << std::fixed << " | "
              << 100.0 * d.at("bfloat16_argmax_agreement").get<double>() << "% | ";
        } else {
          out << "| | | | | | ";
        }
        if (d.contains("batched"))
          out << ms(d.at("batched")) << " (B = " << d.at("batch").get<std::int64_t>() << ") | "
              << d.at("single_over_batched").get<double>() << "x |\n";
        else
          out << " | |\n";
      }
  }
  out << "\n| shape | precision | updates pause for decisions | start to first decision (ms) | VmHWM (MB) | decision in session (median / p99 ms) | update in session (median ms) | turns per update (median) | update ms per applied turn | updates |\n"
      << "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& s : r.at("shapes"))
    for (const char* key : {"session", "session_bfloat16"}) {
      if (!s.contains(key)) continue;
      const auto& x = s.at(key);
      out << "| " << s.at("shape").get<std::string>() << " | " << x.value("precision", "float32") << " | "
          << (x.value("yield_to_decisions", true) ? "yes" : "no (--no-yield)") << " | " << x.at("start_to_first_decision_ms").get<double>() << " | " << x.at("vmhwm_mb").get<double>() << " | "
          << ms(x.at("decision_latency_ms")) << " / " << x.at("decision_latency_ms").at("p99").get<double>() << " | "
          << ms(x.at("update_ms")) << " | " << ms(x.at("update_turns")) << " | " << x.at("update_ms_per_turn").get<double>()
          << " | " << x.at("updates").get<int>() << " |\n";
    }
  out << "\nReference log-probabilities of a buffered turn (computed off the decision's path), median ms:";
  for (const auto& s : r.at("shapes"))
    for (const auto& d : s.at("decision"))
      out << " " << s.at("shape").get<std::string>() << " L=" << d.at("length").get<std::int64_t>() << " "
          << ms(d.at("reference")) << ";";
  out << "\nMax |p_float16 embeddings - p_float32| over 32 turns:";
  for (const auto& s : r.at("shapes"))
    out << " " << s.at("shape").get<std::string>() << " " << std::scientific << s.at("embeddings16_max_prob_diff").get<double>()
        << std::fixed << ";";
  out << "\nMax |p_grpo - p_naive| over the decision inputs:";
  for (const auto& s : r.at("shapes"))
    for (const auto& d : s.at("decision")) out << " " << std::scientific << d.at("max_prob_diff").get<double>();
  out << std::fixed << "\n";
  return out.str();
}

}  // namespace grpo::bench
