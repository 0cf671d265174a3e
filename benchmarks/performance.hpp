#pragma once
// `grpo bench`: decision and update latency, the GEMM floor, start-up time and peak memory of the
// online loop, at the DeBERTa-v3-base shape (random weights, nothing downloaded) and the tiny
// default shape. A decision and one optimizer pass are measured twice in the same run, the way grpo
// does it and the straightforward way ("naive"), with the same threads and kernels; the loop's
// update is EmotionManager's own, in parts; sessions run `grpo online`. See docs/performance.md.

#include <nlohmann/json.hpp>

#include <grpo/runtime.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace grpo::bench {

struct BenchOptions {
  std::vector<std::string> shapes = {"tiny", "base"};  ///< "tiny" (the default model's shape), "base"
  std::vector<std::int64_t> lengths = {16, 32, 64};     ///< decision lengths (tokens)
  std::int64_t update_length = 32;                      ///< tokens per buffered turn in the update
  std::int64_t update_batch = 8;                        ///< buffered turns per update
  std::int64_t group_size = 4;                          ///< G
  int runs = 30;                                        ///< timed runs per figure (after warm-up)
  int warmup = 3;
  int threads = 0;                                      ///< 0 = one per core
  MatmulKernels kernels = MatmulKernels::kAuto;
  bool bfloat16 = true;                                 ///< also measure the opt-in bfloat16 frozen weights
  std::int64_t decision_batch = 4;                      ///< pending turns decided in one pass (0 = not measured)
  bool session = true;                                  ///< also run `grpo online` sessions (start-up, memory)
  int session_decisions = 100;                          ///< answered decisions per session
  bool session_yield = true;                            ///< false: the sessions run `grpo online --no-yield`
  std::string grpo_binary;                              ///< the grpo executable (for sessions)
  std::string spm_model;                                ///< tokenizer for the session policies
  std::string work_dir;                                 ///< where session policies and states go (removed after)
  std::uint64_t seed = 1;
};

/// Runs everything `options` asks for and returns one JSON document (machine, threads, kernels,
/// BLAS, every figure). Progress goes to stderr.
nlohmann::json run_benchmark(const BenchOptions& options);

/// The document as a readable Markdown table (the one docs/performance.md shows).
std::string format_tables(const nlohmann::json& result);

}  // namespace grpo::bench
