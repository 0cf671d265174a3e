// Data-parallel training on c10d/Gloo over loopback: the group's collectives, its errors (a rank
// that leaves, one that stops answering, ranks that disagree), and 2 ranks against 1 process for
// SFT and offline GRPO. Each rank is a thread with a ProcessGroup of its own, as a process would be.

#include "torch_test_util.hpp"

#include <grpo/data/synth.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/emotion_policy.hpp>
#include <grpo/train/distributed.hpp>
#include <grpo/train/grpo_offline.hpp>
#include <grpo/train/sft.hpp>

#include <nlohmann/json.hpp>

#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <thread>

using namespace grpo;
using grpo::test::max_abs_diff;
using grpo::test::TempDir;

namespace {

int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof(a);
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0);
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0);
  ::close(fd);
  return ntohs(a.sin_port);
}

train::ProcessGroupOptions rank_options(int rank, int world, int port, double timeout = 30) {
  train::ProcessGroupOptions o;
  o.world_size = world;
  o.rank = rank;
  o.master_port = port;
  o.timeout_seconds = timeout;
  return o;
}

// Runs body(rank) on `world` threads, each with its own joined group; returns each rank's error
// message ("" when it returned normally).
// How gradients are summed: after the backward pass in one bucket, or during it in small buckets.
struct Summing {
  bool overlap = false;
  std::int64_t bucket_bytes = 25 << 20;
};

std::vector<std::string> on_ranks(int world, const std::function<void(train::ProcessGroup&)>& body, double timeout = 30,
                                  Summing summing = {}) {
  const int port = free_port();
  std::vector<std::string> errors(static_cast<std::size_t>(world));
  std::vector<std::thread> threads;
  for (int r = 0; r < world; ++r)
    threads.emplace_back([&, r] {
      try {
        auto o = rank_options(r, world, port, timeout);
        o.overlap_backward = summing.overlap;
        o.bucket_bytes = summing.bucket_bytes;
        train::ProcessGroup group(o);
        body(group);
      } catch (const std::exception& e) {
        errors[static_cast<std::size_t>(r)] = e.what();
        if (errors[static_cast<std::size_t>(r)].empty()) errors[static_cast<std::size_t>(r)] = "(empty error)";
      }
    });
  for (auto& t : threads) t.join();
  return errors;
}

model::DebertaConfig no_dropout_config(std::int64_t layers) {
  auto c = model::load_deberta_config(grpo::test::deberta_fixture("config.json"));
  c.num_hidden_layers = layers;
  c.hidden_dropout_prob = 0;  // a rank draws its own dropout masks: only without dropout can the
  c.attention_probs_dropout_prob = 0;  // weights of 2 ranks and 1 process be compared value by value
  return c;
}

policy::EmotionPolicy fresh_policy(std::int64_t layers, std::uint64_t seed) {
  policy::EmotionPolicy p(no_dropout_config(layers), 6, 0.0);
  policy::init_weights(*p, seed);
  return p;
}

double max_weight_diff(policy::EmotionPolicyImpl& a, policy::EmotionPolicyImpl& b) {
  const auto pa = a.named_parameters(), pb = b.named_parameters();
  REQUIRE(pa.size() == pb.size());
  double worst = 0;
  for (const auto& item : pa) worst = std::max(worst, max_abs_diff(item.value(), pb[item.key()]));
  return worst;
}

struct SmallSet {
  TempDir dir;
  std::vector<data::DialogueRecord> train, test;
  text::DebertaTokenizer tokenizer;
  explicit SmallSet(std::uint64_t seed)
      : tokenizer([&] {
          auto set = data::generate_synthetic({300, seed}).records;
          train.assign(set.begin(), set.begin() + 200);
          test.assign(set.begin() + 200, set.end());
          const auto corpus = (dir / "corpus.txt").string();
          std::ofstream f(corpus);
          for (const auto& r : set) f << data::format_text(r) << "\n";
          f.close();
          return text::DebertaTokenizer::load(grpo::test::train_test_tokenizer(corpus, (dir / "spm").string(), 280));
        }()) {}
};

// Each test that calls it runs twice: summing after the pass, and during it in 16 KB buckets.
#define GENERATE_SUMMING()                                        \
  [] {                                                            \
    Summing chosen;                                               \
    SUBCASE("gradients summed after the backward pass") {}        \
    SUBCASE("gradients summed during the backward pass") {        \
      chosen.overlap = true;                                      \
      chosen.bucket_bytes = 16 << 10;                             \
    }                                                             \
    return chosen;                                                \
  }()

}  // namespace

TEST_CASE("shards: contiguous, in rank order, sizes within one, every row once") {
  for (std::size_t n : {0u, 1u, 5u, 16u, 17u}) {
    for (int world : {1, 2, 3, 7}) {
      std::size_t next = 0, smallest = n, largest = 0;
      for (int r = 0; r < world; ++r) {
        const auto s = train::shard_of(n, r, world);
        CHECK(s.begin == next);
        next = s.end;
        smallest = std::min(smallest, s.size());
        largest = std::max(largest, s.size());
      }
      CHECK(next == n);
      CHECK(largest - std::min(smallest, largest) <= 1);
    }
  }
  CHECK(train::shard_of(17, 0, 2).size() == 9);
  CHECK(train::shard_of(17, 1, 2).begin == 9);
}

TEST_CASE("process group options: torchrun's environment, and bad values named") {
  ::unsetenv("WORLD_SIZE");
  CHECK_FALSE(train::process_group_from_environment().has_value());
  ::setenv("WORLD_SIZE", "4", 1);
  ::setenv("RANK", "3", 1);
  ::setenv("MASTER_ADDR", "10.1.2.3", 1);
  ::setenv("MASTER_PORT", "29999", 1);
  const auto o = train::process_group_from_environment();
  REQUIRE(o.has_value());
  CHECK(o->world_size == 4);
  CHECK(o->rank == 3);
  CHECK(o->master_addr == "10.1.2.3");
  CHECK(o->master_port == 29999);
  ::setenv("RANK", "4", 1);
  CHECK_THROWS_WITH_AS(train::process_group_from_environment(), doctest::Contains("RANK='4'"), std::invalid_argument);
  ::setenv("RANK", "0", 1);
  ::setenv("MASTER_PORT", "http", 1);
  CHECK_THROWS_WITH_AS(train::process_group_from_environment(), doctest::Contains("MASTER_PORT='http'"), std::invalid_argument);
  for (const char* v : {"WORLD_SIZE", "RANK", "MASTER_ADDR", "MASTER_PORT"}) ::unsetenv(v);

  auto bad = rank_options(2, 2, 29500);
  CHECK_THROWS_WITH_AS(train::validate(bad), doctest::Contains("rank 2 is outside a world of 2"), std::invalid_argument);
  bad = rank_options(0, 2, 70000);
  CHECK_THROWS_WITH_AS(train::validate(bad), doctest::Contains("master port 70000"), std::invalid_argument);
}

TEST_CASE("collectives over loopback: sums in buckets, max, broadcast, rows of unequal counts, bytes") {
  const auto errors = on_ranks(3, [](train::ProcessGroup& g) {
    const auto r = static_cast<double>(g.rank());
    // Tensors of several shapes and two dtypes, buckets smaller than one tensor: all still summed.
    std::vector<at::Tensor> ts{at::full({3, 5}, r + 1), at::full({7}, 10 * (r + 1)), at::full({2}, r, at::kDouble)};
    auto o = g.options();
    CHECK(o.bucket_bytes > 0);
    g.allreduce_sum(ts);
    CHECK(at::allclose(ts[0], at::full({3, 5}, 6.0)));  // 1 + 2 + 3
    CHECK(at::allclose(ts[1], at::full({7}, 60.0)));
    CHECK(at::allclose(ts[2], at::full({2}, 3.0, at::kDouble)));
    CHECK(g.allreduce_max(r * 2 - 1) == 3.0);
    auto b = at::full({4}, r);
    g.broadcast({b}, 1);
    CHECK(at::allclose(b, at::full({4}, 1.0)));
    // Rank r contributes r rows (rank 0 none): 0 + 1 + 2 rows, in rank order.
    auto rows = at::full({g.rank(), 2}, r);
    const auto all = g.all_gather_rows(rows);
    REQUIRE(all.size(0) == 3);
    CHECK(all[0][0].item<double>() == 1.0);
    CHECK(all[2][1].item<double>() == 2.0);
    CHECK(g.broadcast_bytes(g.is_main() ? std::string("spm\0bytes", 9) : "ignored") == std::string("spm\0bytes", 9));
    g.barrier();
    const auto c = g.communication();
    CHECK(c.collectives == 6);
    CHECK(c.seconds >= 0);
  });
  for (const auto& e : errors) CHECK(e == "");
}

TEST_CASE("ranks that disagree are told so on every rank, naming what differs") {
  const auto errors = on_ranks(2, [](train::ProcessGroup& g) {
    g.require_same("the training records", g.rank() == 0 ? "100 records, abc" : "99 records, def");
  });
  for (const auto& e : errors) {
    CHECK(e.find("the ranks do not agree on the training records") != std::string::npos);
    CHECK(e.find("rank 0 has 100 records, abc, rank 1 (99 records, def)") != std::string::npos);
  }
}

TEST_CASE("ranks with other options are refused on every rank; a second process with one rank is told at once") {
  SmallSet set(13);
  auto p0 = fresh_policy(2, 5), p1 = fresh_policy(2, 5);
  const auto errors = on_ranks(2, [&](train::ProcessGroup& g) {
    train::SftOptions o;
    o.epochs = 1;
    o.batch_size = g.rank() == 0 ? 16 : 32;
    o.process_group = &g;
    train::train_sft(g.rank() == 0 ? *p0 : *p1, set.tokenizer, set.train, nullptr, data::LabelSet::paper_default(), o);
  });
  for (const auto& e : errors) {
    INFO(e);
    CHECK(e.find("the ranks do not agree on the SFT options: rank 0 has lr ") != std::string::npos);
    CHECK(e.find("batch 16") != std::string::npos);
    CHECK(e.find("rank 1 (lr") != std::string::npos);
  }

  // Ranks 0 and 1, and a second process that also says rank 1: whichever of the two comes second is
  // refused at once; the other two meet.
  const int port = free_port();
  std::vector<std::string> outcome(3);
  std::atomic<int> refusals{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < 3; ++k)
    threads.emplace_back([&, k] {
      try {
        train::ProcessGroup g(rank_options(k == 0 ? 0 : 1, 2, port, 20));
        g.barrier();
        outcome[static_cast<std::size_t>(k)] = "met";
        // Rank 0 serves the store: it stays until the duplicate has been told.
        const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
        while (refusals == 0 && std::chrono::steady_clock::now() < until)
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
      } catch (const std::exception& e) {
        outcome[static_cast<std::size_t>(k)] = e.what();
        ++refusals;
      }
    });
  for (auto& t : threads) t.join();
  CHECK(outcome[0] == "met");
  INFO(outcome[1] << " | " << outcome[2]);
  CHECK(((outcome[1] == "met") != (outcome[2] == "met")));
  const auto& refused = outcome[1] == "met" ? outcome[2] : outcome[1];
  CHECK(refused.find("another process has already joined as rank 1 (every process needs its own --rank)") != std::string::npos);
}

TEST_CASE("a rank that leaves ends the other's collective at once; one that stops answering, after the timeout") {
  SUBCASE("leaves") {
    const auto start = std::chrono::steady_clock::now();
    const auto errors = on_ranks(2, [](train::ProcessGroup& g) {
      g.barrier();
      if (g.rank() == 1) return;  // its group closes: what a killed process does to its sockets
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      auto t = at::ones({8});
      g.allreduce_sum({t});
    });
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    CHECK(errors[1] == "");
    INFO(errors[0]);
    CHECK(errors[0].find("rank 0 of 2 (master 127.0.0.1:") != std::string::npos);
    CHECK(errors[0].find("allreduce failed") != std::string::npos);
    CHECK(seconds < 20);  // far below the 30 s timeout: no waiting for it
  }
  SUBCASE("stops answering") {
    std::atomic<bool> done{false};
    const auto start = std::chrono::steady_clock::now();
    double waited = 0;
    const auto errors = on_ranks(2, [&](train::ProcessGroup& g) {
      g.barrier();
      if (g.rank() == 1) {  // alive, connected, silent until rank 0 has given up
        while (!done) std::this_thread::sleep_for(std::chrono::milliseconds(20));
        return;
      }
      const auto t0 = std::chrono::steady_clock::now();
      try {
        auto t = at::ones({8});
        g.allreduce_sum({t});
      } catch (...) {
        waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        done = true;
        throw;
      }
      done = true;
    }, 2.0);
    INFO(errors[0]);
    CHECK(errors[0].find("allreduce failed") != std::string::npos);
    CHECK(errors[0].find("was silent for 2 s") != std::string::npos);
    CHECK(waited >= 1.5);
    CHECK(waited < 15);
    CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < 30);
  }
}

TEST_CASE("SFT on 2 ranks gives the weights of 1 process with the same global batch (float32 reduction tolerance)") {
  SmallSet set(11);
  const auto labels = data::LabelSet::paper_default();
  train::SftOptions o;
  o.learning_rate = 1e-3;
  o.epochs = 1;
  o.batch_size = 32;  // 200 records: 7 steps, the last a global batch of 8 (4 rows a rank)
  o.max_grad_norm = 1.0;
  auto alone = fresh_policy(2, 5);
  const auto single = train::train_sft(*alone, set.tokenizer, set.train, &set.test, labels, o);

  // After the backward pass in one bucket, and during it in buckets of 16 KB (the tiny model's
  // gradients are about 1 MB: dozens of buckets, started in the same order on both ranks).
  const auto summing = GENERATE_SUMMING();
  CAPTURE(summing.overlap);
  // Rank 1 starts from other weights: rank 0's must reach it before the first step.
  std::vector<policy::EmotionPolicy> ranked{fresh_policy(2, 5), fresh_policy(2, 99)};
  std::vector<std::vector<train::EpochStats>> histories(2);
  const auto errors = on_ranks(2, [&](train::ProcessGroup& g) {
    auto ro = o;
    ro.process_group = &g;
    histories[static_cast<std::size_t>(g.rank())] =
        train::train_sft(*ranked[static_cast<std::size_t>(g.rank())], set.tokenizer, set.train, &set.test, labels, ro);
    // With overlap, buckets started while the pass ran (7 steps, dozens of buckets each).
    if (summing.overlap)
      CHECK(g.communication().overlapped_buckets > 7);
    else
      CHECK(g.communication().overlapped_buckets == 0);
  }, 30, summing);
  for (const auto& e : errors) REQUIRE(e == "");
  const double between_ranks = max_weight_diff(*ranked[0], *ranked[1]);
  const double to_single = max_weight_diff(*ranked[0], *alone);
  const double moved = max_weight_diff(*alone, *fresh_policy(2, 5));
  MESSAGE("SFT, 7 steps: max |w_rank0 - w_rank1| = " << between_ranks << ", max |w_2ranks - w_1process| = " << to_single
                                                     << " (the weights moved up to " << moved << ")");
  CHECK(between_ranks == 0.0);  // the same summed gradients, the same steps
  // float32 sums in another order through 7 AdamW steps of lr 1e-3 (measured 1.4e-7; an AdamW step
  // moves a weight by about lr at most, so this is 1% of one step)
  CHECK(to_single < 1e-5);
  CHECK(moved > 1e-3);
  CHECK(histories[0].back().train_loss == doctest::Approx(single.back().train_loss).epsilon(1e-5));
  // The evaluation is split over the ranks; both get the report of the whole test set.
  REQUIRE(histories[0].back().eval.has_value());
  REQUIRE(histories[1].back().eval.has_value());
  CHECK(histories[1].back().eval->accuracy == histories[0].back().eval->accuracy);
  CHECK(histories[0].back().eval->accuracy == doctest::Approx(single.back().eval->accuracy));
}

TEST_CASE("offline GRPO on 2 ranks: the samples, rewards and weights of 1 process with the same global batch") {
  SmallSet set(12);
  const auto labels = data::LabelSet::paper_default();
  auto trained = fresh_policy(3, 8);
  {
    train::SftOptions sft;
    sft.learning_rate = 3e-3;
    sft.epochs = 2;
    train::train_sft(*trained, set.tokenizer, set.train, nullptr, labels, sft);
  }
  const auto copy_of_trained = [&] {
    auto p = fresh_policy(3, 1);
    at::NoGradGuard no_grad;
    auto to = p->named_parameters();
    for (const auto& item : trained->named_parameters()) to[item.key()].copy_(item.value());
    return p;
  };
  const auto summing = GENERATE_SUMMING();
  CAPTURE(summing.overlap);
  for (const auto objective : {rl::GrpoObjective::kSampledGroups, rl::GrpoObjective::kAllClasses}) {
    CAPTURE(static_cast<int>(objective));
    train::GrpoOfflineOptions o;
    o.steps = 6;
    o.batch_size = 15;  // 8 + 7 rows
    o.learning_rate = 2e-3;
    o.update_epochs = 2;
    o.eval_every = 0;
    o.objective = objective;
    // Sampled: advantages that need the whole global batch. All classes: batch scaling would pool
    // inside each rank's loss and is refused across ranks (below); unscaled advantages here.
    o.scaling = objective == rl::GrpoObjective::kSampledGroups ? rl::AdvantageScaling::kBatch : rl::AdvantageScaling::kNone;
    auto alone = copy_of_trained();
    const auto single = train::train_grpo_offline(*alone, set.tokenizer, set.train, set.test, labels, o);

    std::vector<policy::EmotionPolicy> ranked{copy_of_trained(), copy_of_trained()};
    std::vector<train::GrpoOfflineResult> results(2);
    const auto errors = on_ranks(2, [&](train::ProcessGroup& g) {
      auto ro = o;
      ro.process_group = &g;
      results[static_cast<std::size_t>(g.rank())] = train::train_grpo_offline(
          *ranked[static_cast<std::size_t>(g.rank())], set.tokenizer, set.train, set.test, labels, ro);
    }, 30, summing);
    for (const auto& e : errors) REQUIRE(e == "");
    if (objective == rl::GrpoObjective::kAllClasses) {
      std::vector<policy::EmotionPolicy> refused{copy_of_trained(), copy_of_trained()};
      const auto batch_errors = on_ranks(2, [&](train::ProcessGroup& g) {
        auto ro = o;
        ro.scaling = rl::AdvantageScaling::kBatch;
        ro.process_group = &g;
        // Both ranks past the group's handshake first: a rank that refuses at once must not close
        // its connection while the other is still joining (that rank would report the closed
        // connection instead of the refusal).
        g.allreduce_max(0.0);
        train::train_grpo_offline(*refused[static_cast<std::size_t>(g.rank())], set.tokenizer, set.train, set.test, labels, ro);
      }, 30, summing);
      for (const auto& e : batch_errors)
        CHECK_MESSAGE(e.find("batch scaling pools the batch inside each rank's loss") != std::string::npos, e);
    }
    const auto adapters = [](policy::EmotionPolicyImpl& p) {
      std::vector<at::Tensor> out;
      for (const auto& t : policy::adapter_parameters(p)) out.push_back(t.detach().clone());
      return out;
    };
    const auto a0 = adapters(*ranked[0]), a1 = adapters(*ranked[1]), a = adapters(*alone);
    double between_ranks = 0, to_single = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      between_ranks = std::max(between_ranks, max_abs_diff(a0[i], a1[i]));
      to_single = std::max(to_single, max_abs_diff(a0[i], a[i]));
    }
    MESSAGE("GRPO, 6 steps x 2 passes: max |a_rank0 - a_rank1| = " << between_ranks
                                                                   << ", max |a_2ranks - a_1process| = " << to_single);
    CHECK(between_ranks == 0.0);
    CHECK(to_single < 1e-5);  // measured 4.5e-8 (sampled) and 1.6e-7 (all classes)
    REQUIRE(results[0].history.size() == single.history.size());
    for (std::size_t s = 0; s < single.history.size(); ++s) {
      // The same draws (gathered logits, one generator): the same rewards, exactly where they do
      // not depend on float sums, and the reported figures within float tolerance.
      CHECK(results[0].history[s].reward_mean == doctest::Approx(single.history[s].reward_mean).epsilon(1e-5));
      CHECK(results[0].history[s].zero_std_fraction == single.history[s].zero_std_fraction);
      CHECK(results[0].history[s].loss == doctest::Approx(single.history[s].loss).epsilon(1e-4).scale(1e-4));
      CHECK(results[0].history[s].kl_max == doctest::Approx(single.history[s].kl_max).epsilon(1e-3).scale(1e-6));
      CHECK(results[1].history[s].loss == results[0].history[s].loss);
    }
    // The evaluations are split over the ranks; both get the whole test set's figures.
    REQUIRE(results[0].evals.size() == 2);
    REQUIRE(results[1].evals.size() == 2);
    for (std::size_t e = 0; e < 2; ++e) {
      CHECK(results[0].evals[e].accuracy == doctest::Approx(single.evals[e].accuracy));
      CHECK(results[0].evals[e].kl_mean == doctest::Approx(single.evals[e].kl_mean).epsilon(1e-4).scale(1e-9));
      CHECK(results[1].evals[e].accuracy == results[0].evals[e].accuracy);
    }
    CHECK(results[0].final_report.accuracy == doctest::Approx(single.final_report.accuracy));
  }
}

namespace {

std::string grpo_cli() {
  const char* path = std::getenv("GRPO_CLI");
  REQUIRE_MESSAGE(path != nullptr, "GRPO_CLI is not set (ctest sets it to the built grpo binary)");
  return path;
}

// Runs a shell command with stdout and stderr into `log`; its exit status.
int shell(const std::string& command, const std::filesystem::path& log) {
  const int rc = std::system(("(" + command + ") > '" + log.string() + "' 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

}  // namespace

TEST_CASE("grpo launch: 2 local ranks train the policy and adapters rank 0 writes; failing and disagreeing ranks end the run") {
  TempDir dir;
  const auto g = grpo_cli();
  const auto data = (dir / "data").string(), other = (dir / "other").string();
  REQUIRE(shell(g + " synth --count 400 --out " + data + " && " + g + " synth --count 400 --seed 2 --out " + other,
                dir / "synth.log") == 0);
  // From scratch, rank 0 trains the tokenizer and broadcasts it; under a sanitizer no tokenizer can
  // be trained in process (grpo_spm needs RTLD_DEEPBIND): there the committed pretrained encoder.
  const std::string encoder =
      grpo::test::sanitizer_build()
          ? " --base-model " + (grpo::test::source_dir() / "datasets" / "pretrained" / "tiny-wordnet").string()
          : " --preset tiny";
  const auto policy = (dir / "policy").string(), adapters = (dir / "adapters").string();
  const int sft = shell(g + " launch -n 2 -- grpo sft --data " + data + " --out " + policy + encoder + " --epochs 1",
                        dir / "sft.log");
  INFO(grpo::test::read_file(dir / "sft.log"));
  REQUIRE(sft == 0);
  const auto sft_metrics = nlohmann::json::parse(grpo::test::read_file(dir / "policy" / "metrics.json"));
  CHECK(sft_metrics["ranks"] == 2);
  CHECK(sft_metrics["communication"]["collectives"].get<int>() > 0);
  CHECK(std::filesystem::is_regular_file(dir / "policy" / "model.safetensors"));
  CHECK(grpo::test::read_file(dir / "sft.log").find("rank 1 of 2: 1 epochs in") != std::string::npos);

  const int grpo = shell(g + " launch -n 2 -- grpo train --policy " + policy + " --data " + data + " --out " + adapters +
                             " --steps 4 --batch-size 16 --group-size 4",
                         dir / "train.log");
  INFO(grpo::test::read_file(dir / "train.log"));
  REQUIRE(grpo == 0);
  CHECK(nlohmann::json::parse(grpo::test::read_file(dir / "adapters" / "metrics.json"))["ranks"] == 2);
  CHECK(std::filesystem::is_regular_file(dir / "adapters" / "adapter_model.safetensors"));

  // Ranks started by hand with --rank, one reading other data: both refuse, naming it.
  const auto master = " --world-size 2 --master 127.0.0.1:" + std::to_string(free_port()) + " --dist-timeout 60";
  const auto train_on = [&](const std::string& d, int rank) {
    return g + " train --policy " + policy + " --data " + d + " --out " + (dir / ("a" + std::to_string(rank))).string() +
           " --steps 2" + master + " --rank " + std::to_string(rank);
  };
  shell("(" + train_on(data, 0) + " 2> " + (dir / "r0.err").string() + "; echo $? > " + (dir / "r0.rc").string() +
            ") & " + train_on(other, 1) + " 2> " + (dir / "r1.err").string() + "; echo $? > " +
            (dir / "r1.rc").string() + "; wait",
        dir / "disagree.log");
  for (const char* r : {"r0", "r1"}) {
    const auto err = grpo::test::read_file(dir / (std::string(r) + ".err"));
    INFO(err);
    CHECK(grpo::test::read_file(dir / (std::string(r) + ".rc")) == "1\n");
    CHECK(err.find("the ranks do not agree on the training records") != std::string::npos);
    CHECK(err.find("adapters") == std::string::npos);
  }
  CHECK_FALSE(std::filesystem::exists(dir / "a0"));

  // A rank that fails: grpo launch stops the others and exits with its status.
  const auto failing = shell(g + " launch -n 2 -- sh -c 'if [ \"$RANK\" = 1 ]; then exit 3; fi; exec " + g + " sft --data " +
                                 data + " --out " + (dir / "never").string() + encoder + " --epochs 50'",
                             dir / "failing.log");
  const auto failing_log = grpo::test::read_file(dir / "failing.log");
  INFO(failing_log);
  CHECK(failing == 3);
  CHECK(failing_log.find("grpo launch: rank 1 exited with status 3; stopping the other 1 rank") != std::string::npos);
  CHECK_FALSE(std::filesystem::exists(dir / "never" / "model.safetensors"));

  // A rank killed while training: rank 0 ends at its next collective with an error naming itself.
  // Rank 1 is killed only once rank 0 (which speaks for the run) has printed a training step, so
  // after the rendezvous however slow the machine; the time counted is from the kill to rank 0's exit.
  const auto sft_rank = [&](int rank) {
    return g + " sft --data " + data + " --out " + (dir / ("k" + std::to_string(rank))).string() + encoder +
           " --epochs 500 --threads 1" + master + " --rank " + std::to_string(rank);
  };
  const auto at = [&](const char* name) { return "'" + (dir / name).string() + "'"; };
  shell("(" + sft_rank(0) + " 2> " + at("k0.err") + "; echo $? > " + at("k0.rc") + ") & " + sft_rank(1) + " 2> " +
            at("k1.err") + " & p=$!; i=0; until grep -q 'epoch 1/500' " + at("k0.err") +
            " || [ $i -ge 1500 ]; do sleep 0.2; i=$((i+1)); done; date +%s.%N > " + at("killed_at") +
            "; kill -9 $p; wait; date +%s.%N > " + at("ended_at"),
        dir / "killed.log");
  const auto k0 = grpo::test::read_file(dir / "k0.err");
  INFO(k0);
  REQUIRE(k0.find("epoch 1/500") != std::string::npos);
  const double seconds = std::stod(grpo::test::read_file(dir / "ended_at")) -
                         std::stod(grpo::test::read_file(dir / "killed_at"));
  CHECK(grpo::test::read_file(dir / "k0.rc") == "1\n");
  CHECK(k0.find("grpo: error: rank 0 of 2 (master 127.0.0.1:") != std::string::npos);
  CHECK(k0.find(" failed: ") != std::string::npos);
  // At once on a closed connection (well under a second here), not at the 60 s timeout.
  MESSAGE("rank 0 ended " << seconds << " s after rank 1 was killed");
  CHECK(seconds < 30);
}
