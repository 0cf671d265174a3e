// Benchmark of online adaptation: every simulated tutor of datasets/tutors against a model, with
// the paper's sampled-group update, with the all-classes update, and without adaptation, over the
// same seeded dialogue. One table: approval in the first 50 and the last 100 interactions, the
// interaction from which the rolling-30 approval stays at or above 90%, first and last session
// approval, and the largest KL to the reference. Compare with the paper's Experiment 2: session
// approval 66.7% -> 94.9%, about 150 interactions before the rolling rate stays above 90%, max KL 0.923.
//
//     cmake -S . -B build -DGRPO_BUILD_BENCHMARKS=ON && cmake --build build --target grpo_bench_adaptation
//     build/benchmarks/grpo_bench_adaptation [--model models/default] [--tutors datasets/tutors]
//         [--turns 150] [--sessions 3] [--seed 1] [--out out/adaptation]
//
// Writes OUT/<tutor>-<mode>/ (state and log.jsonl), OUT/<tutor>-<mode>.html (grpo report) and
// OUT/adaptation.md (the table, also printed).

#include <grpo/online/report.hpp>
#include <grpo/online/simulation.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

std::string pct(const std::optional<double>& v) {
  if (!v) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f%%", 100 * *v);
  return buf;
}

std::string num(const std::optional<std::size_t>& v) { return v ? std::to_string(*v) : "never"; }

// Approval over the last n interactions from the report's bins (bins are consecutive).
std::optional<double> last_approval(const grpo::online::Report& r, std::size_t n) {
  std::size_t answered = 0, approved = 0, covered = 0;
  for (auto it = r.bins.rbegin(); it != r.bins.rend() && covered < n; ++it) {
    answered += it->answered;
    approved += it->approved;
    covered += it->turns();
  }
  if (answered == 0) return std::nullopt;
  return static_cast<double>(approved) / static_cast<double>(answered);
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> args = {{"--model", "models/default"}, {"--tutors", "datasets/tutors"},
                                             {"--turns", "150"},            {"--sessions", "3"},
                                             {"--seed", "1"},               {"--out", "out/adaptation"}};
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!args.count(argv[i])) {
      std::cerr << "grpo_bench_adaptation: unknown option " << argv[i] << "\n";
      return 2;
    }
    args[argv[i]] = argv[i + 1];
  }
  try {
    const fs::path model = args["--model"], out = args["--out"];
    fs::create_directories(out);
    std::vector<fs::path> tutors;
    for (const auto& e : fs::directory_iterator(args["--tutors"]))
      if (e.path().extension() == ".json") tutors.push_back(e.path());
    std::sort(tutors.begin(), tutors.end());
    if (tutors.empty()) throw std::runtime_error("no tutor files in " + args["--tutors"]);

    std::ostringstream table;
    table << "| tutor | mode | approval first 50 | approval last 100 | rolling-30 reaches 90% at | stays >= 90% from | "
             "first session | last session | updates | max KL | seconds |\n"
          << "|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& tutor : tutors) {
      for (const std::string mode : {"sampled", "all-classes", "no-update"}) {
        const auto name = tutor.stem().string() + "-" + mode;
        grpo::online::SimulationOptions sim;
        sim.online.policy_dir = (model / "policy").string();
        sim.online.init_adapters = (model / "grpo").string();
        sim.online.sync_updates = true;
        sim.online.objective = mode == "all-classes" ? "all-classes" : "sampled";
        sim.online.no_update = mode == "no-update";
        fs::remove_all(out / name);
        if (sim.online.no_update) {
          fs::create_directories(out / name);
          sim.online.log_path = (out / name / "log.jsonl").string();
        } else {
          sim.online.state_dir = (out / name).string();
        }
        sim.tutor_path = tutor.string();
        sim.data_path = (model / "data" / "grpo.jsonl").string();
        sim.turns = std::stoi(args["--turns"]);
        sim.sessions = std::stoi(args["--sessions"]);
        sim.seed = std::stoull(args["--seed"]);
        const auto start = std::chrono::steady_clock::now();
        grpo::online::simulate(sim);
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const auto report = grpo::online::load_report((out / name / "log.jsonl").string());
        std::ofstream((out / (name + ".html")).string()) << grpo::online::to_html(report);
        char kl[32] = "-";
        if (report.updates.max_kl) std::snprintf(kl, sizeof kl, "%.3f", *report.updates.max_kl);
        table << "| " << tutor.stem().string() << " | " << mode << " | " << pct(report.bins.empty() ? std::nullopt : report.bins.front().approval)
              << " | " << pct(last_approval(report, 100)) << " | " << num(report.target.reached_at) << " | "
              << num(report.target.stays_above_from) << " | " << pct(report.first_session ? report.first_session->approval : std::nullopt)
              << " | " << pct(report.last_session ? report.last_session->approval : std::nullopt) << " | "
              << report.updates.count << " | " << kl << " | " << static_cast<int>(seconds + 0.5) << " |\n";
        std::cerr << "done: " << name << " (" << static_cast<int>(seconds + 0.5) << " s)\n";
      }
    }
    std::ofstream((out / "adaptation.md").string()) << table.str();
    std::cout << table.str();
  } catch (const std::exception& e) {
    std::cerr << "grpo_bench_adaptation: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
