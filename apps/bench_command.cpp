// grpo bench: how fast a decision and an update are, against the straightforward way and against
// the hardware's floor, at the DeBERTa-v3-base shape and the tiny default shape (benchmarks/).

#include "choice_option.hpp"
#include "commands.hpp"
#include "performance.hpp"

#include <grpo/io/child_process.hpp>
#include <grpo/online/protocol_child.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace grpo::apps {
namespace {

namespace fs = std::filesystem;

struct BenchArgs {
  bench::BenchOptions o;
  std::string json_path, work_dir;
  bool no_session = false;
};

void run_bench(BenchArgs& a) {
  auto& o = a.o;
  o.session = !a.no_session;
  o.grpo_binary = io::current_executable_path();
  if (o.spm_model.empty()) {  // the loop's update and the sessions tokenize text
    if (!fs::exists("models/default/policy/spm.model"))
      throw std::invalid_argument("grpo bench needs a tokenizer: give --spm or run `grpo default-model` first");
    o.spm_model = "models/default/policy/spm.model";
  }
  std::string made;
  if (a.work_dir.empty()) {
    std::string tmpl = (fs::temp_directory_path() / "grpo-bench-XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("cannot create a directory under " + fs::temp_directory_path().string());
    made = o.work_dir = tmpl;
  } else {
    fs::create_directories(a.work_dir);
    o.work_dir = a.work_dir;
  }
  nlohmann::json result;
  try {
    result = bench::run_benchmark(o);
  } catch (...) {
    if (!made.empty()) fs::remove_all(made);
    throw;
  }
  if (!made.empty()) fs::remove_all(made);
  std::cout << bench::format_tables(result);
  if (!a.json_path.empty()) {
    std::ofstream out(a.json_path);
    out << result.dump(2) << "\n";
    if (!out) throw std::runtime_error("cannot write " + a.json_path);
    std::cerr << "grpo bench: wrote " << a.json_path << "\n";
  }
}

}  // namespace

void add_bench_command(CLI::App& app) {
  auto a = std::make_shared<BenchArgs>();
  auto* cmd = app.add_subcommand("bench", "Decision and update latency, GEMM floor, start-up and memory (base and tiny shapes)");
  cmd->add_option("--shape", a->o.shapes, "Shapes to measure: tiny, base (repeatable)")
      ->check(CLI::IsMember({"tiny", "base"}))->capture_default_str();
  cmd->add_option("--lengths", a->o.lengths, "Decision lengths in tokens")->delimiter(',')->capture_default_str();
  cmd->add_option("--runs", a->o.runs, "Timed runs per decision figure (updates: a third)")->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--warmup", a->o.warmup, "Untimed runs first")->check(CLI::Range(0, 1000))->capture_default_str();
  cmd->add_option("--threads", a->o.threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(CLI::NonNegativeNumber);
  add_choice_option(cmd, "--kernels", a->o.kernels, matmul_kernels_names(), parse_matmul_kernels, matmul_kernels_name,
                    "matmul kernels: auto, onednn or blas");
  cmd->add_option("--decisions", a->o.session_decisions, "Answered decisions per grpo online session")
      ->check(CLI::Range(8, 1000000))->capture_default_str();
  cmd->add_flag("!--no-yield", a->o.session_yield,
                "Sessions with grpo online --no-yield: updates share the cores with decisions instead of pausing for them");
  cmd->add_flag("--no-session", a->no_session, "Skip the grpo online sessions (start-up time, memory)");
  cmd->add_flag("!--no-bfloat16", a->o.bfloat16, "Skip the opt-in bfloat16 frozen weights (decisions and a session)");
  cmd->add_option("--batch", a->o.decision_batch, "Pending turns decided in one pass (decide_batch); 0 or 1 = not measured")
      ->check(CLI::Range(0, 256))->capture_default_str();
  cmd->add_option("--spm", a->o.spm_model, "Tokenizer of the policies the loop's update and the sessions run (default models/default/policy/spm.model)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--work-dir", a->work_dir, "Where session policies are written (default: a temporary directory)");
  cmd->add_option("--json", a->json_path, "Also write every figure as JSON here");
  cmd->callback([a] { run_bench(*a); });
}

}  // namespace grpo::apps
