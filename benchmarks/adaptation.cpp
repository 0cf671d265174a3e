// Benchmark of online adaptation to a person the model was never trained for: every tutor of a
// directory (default: the natural tutors, datasets/natural/tutors) over a data file (default: the
// natural test split) for several seeds, each run by
//
//   learner       the online loop with the library's default settings (plus any --set), --sync-updates
//   learner-async the same with updates in the background, one turn every 1/--pace seconds
//                 (a person's pace; only with --pace > 0)
//   paper         the paper's Experiment 2 learner (grpo::online::use_paper_learner: G = 4 sampled
//                 candidates, one shown uniformly, the sampled objective, group scaling, no replay)
//   no-update     the starting policy, never updated (the same turns and answers)
//   linucb        LinUCB on the starting policy's frozen mean-pooled features, its probabilities as
//                 offsets (grpo/online/bandits.hpp)
//   logistic-ts   logistic regression with Thompson sampling on the same features, its
//                 log-probabilities as offsets
//
// over the same turns with the same noise (dialogue_order, tutor_noise_state): every mode sees the
// same records in the same order, and the tutor's silence, wrong answers and lateness fall on the
// same turns. The figures are of the tutor's truth (is the shown emotion one the tutor accepts),
// not of its noisy answers: true approval in the first 50 and the last 100 turns, the turn at which
// the rolling-30 true approval first reaches 90% and the turn from which it stays there, the
// largest mean KL of an update to the reference, and the adapted policy's accuracy on the model's
// synthetic test split (forgetting; "start" is the starting policy's).
//
//     cmake -S . -B build -DGRPO_BUILD_BENCHMARKS=ON && cmake --build build --target grpo_bench_adaptation
//     build/benchmarks/grpo_bench_adaptation [--model models/default] [--data datasets/natural/test.jsonl]
//         [--tutors datasets/natural/tutors] [--seeds 1,2,3] [--turns 300] [--pace 0]
//         [--modes learner,paper,no-update,linucb,logistic-ts] [--set lr=2e-3 --set replay=32 ...]
//         [--ucb-alpha 0.03] [--ucb-ridge 0.3] [--ts-prior 10] [--ts-scale 1] [--out out/adaptation]
//
// Writes OUT/<tutor>-<mode>-s<seed>/ (state and log.jsonl of the online modes), OUT/adaptation.md
// (the table, also printed) and OUT/adaptation.json (every run's figures).

#include <grpo/data/dialogue.hpp>
#include <grpo/online/bandits.hpp>
#include <grpo/online/report.hpp>
#include <grpo/online/simulation.hpp>
#include <grpo/online/tutor.hpp>
#include <grpo/policy/adapters.hpp>
#include <grpo/policy/policy_io.hpp>
#include <grpo/runtime.hpp>

#include <ATen/ATen.h>
#include <nlohmann/json.hpp>
#include <torch/csrc/autograd/grad_mode.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Args {
  fs::path model = "models/default", data = "datasets/natural/test.jsonl", tutors = "datasets/natural/tutors";
  fs::path out = "out/adaptation";
  std::vector<std::uint64_t> seeds = {1, 2, 3};
  int turns = 300;
  double pace = 0;
  std::vector<std::string> modes = {"learner", "paper", "no-update", "linucb", "logistic-ts"};
  std::vector<std::pair<std::string, std::string>> set;  // learner settings
  grpo::online::LinUcbOptions ucb{0.03, 0.3};             // chosen on the natural dev split
  grpo::online::LogisticThompsonOptions ts{10.0, 1.0, 5};  // chosen on the natural dev split
};

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

Args parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; i += 2) {
    const std::string key = argv[i];
    if (i + 1 >= argc) throw std::invalid_argument(key + " needs a value");
    const std::string v = argv[i + 1];
    if (key == "--model") a.model = v;
    else if (key == "--data") a.data = v;
    else if (key == "--tutors") a.tutors = v;
    else if (key == "--out") a.out = v;
    else if (key == "--turns") a.turns = std::stoi(v);
    else if (key == "--pace") a.pace = std::stod(v);
    else if (key == "--modes") a.modes = split_list(v);
    else if (key == "--ucb-alpha") a.ucb.alpha = std::stod(v);
    else if (key == "--ucb-ridge") a.ucb.ridge = std::stod(v);
    else if (key == "--ts-prior") a.ts.prior_precision = std::stod(v);
    else if (key == "--ts-scale") a.ts.scale = std::stod(v);
    else if (key == "--seeds") {
      a.seeds.clear();
      for (const auto& s : split_list(v)) a.seeds.push_back(std::stoull(s));
    } else if (key == "--set") {
      const auto eq = v.find('=');
      if (eq == std::string::npos) throw std::invalid_argument("--set wants KEY=VALUE, got '" + v + "'");
      a.set.emplace_back(v.substr(0, eq), v.substr(eq + 1));
    } else {
      throw std::invalid_argument("unknown option " + key);
    }
  }
  return a;
}

// The learner's settings from --set (the names of grpo online's flags).
void apply_settings(grpo::online::OnlineOptions& o, const std::vector<std::pair<std::string, std::string>>& set) {
  for (const auto& [k, v] : set) {
    if (k == "lr") o.learning_rate = std::stod(v);
    else if (k == "kl-coef") o.kl_coef = std::stod(v);
    else if (k == "scale-rewards") o.scale_rewards = grpo::rl::parse_advantage_scaling(v);
    else if (k == "batch") o.batch_turns = std::stoi(v);
    else if (k == "update-epochs") o.update_epochs = std::stoi(v);
    else if (k == "objective") o.objective = grpo::rl::parse_objective(v);
    else if (k == "candidates") o.candidates = grpo::rl::parse_candidate_draw(v);
    else if (k == "display") o.display = grpo::rl::parse_display_rule(v);
    else if (k == "replay") o.replay_turns = std::stoi(v);
    else if (k == "replay-memory") o.replay_memory = std::stoi(v);
    else if (k == "temperature") o.temperature = std::stod(v);
    else if (k == "group-size") o.group_size = std::stoll(v);
    else if (k == "clip-eps") o.clip_epsilon = std::stod(v);
    else if (k == "max-grad-norm") o.max_grad_norm = std::stod(v);
    else throw std::invalid_argument("--set: unknown learner setting '" + k + "'");
  }
}

// What one run measured.
struct Run {
  std::string tutor, mode;
  std::uint64_t seed = 0;
  std::vector<int> truth;  // per turn: the shown emotion is one the tutor accepts
  std::optional<double> max_kl, max_turn_kl, synthetic_accuracy;
  double seconds = 0;
};

double share(const std::vector<int>& v, std::size_t first, std::size_t last) {
  last = std::min(last, v.size());
  if (first >= last) return 0;
  int s = 0;
  for (std::size_t i = first; i < last; ++i) s += v[i];
  return static_cast<double>(s) / static_cast<double>(last - first);
}

// 1-based turn at which the rolling-30 true approval first reaches 90%, and the turn from which
// it stays at or above 90% to the end (nullopt: never).
std::pair<std::optional<std::size_t>, std::optional<std::size_t>> crossing(const std::vector<int>& v) {
  const std::size_t w = 30;
  std::optional<std::size_t> reached, stays;
  if (v.size() < w) return {reached, stays};
  std::vector<double> roll;
  for (std::size_t end = w; end <= v.size(); ++end) roll.push_back(share(v, end - w, end));
  for (std::size_t i = 0; i < roll.size(); ++i)
    if (roll[i] >= 0.9 - 1e-12) {
      reached = i + w;
      break;
    }
  for (std::size_t i = roll.size(); i-- > 0;) {
    if (roll[i] < 0.9 - 1e-12) break;
    stays = i + w;
  }
  return {reached, stays};
}

// Accuracy of an online state's current policy (or the starting policy) on labelled records.
double accuracy(const grpo::online::OnlineOptions& base, const std::string& state_dir,
                const std::vector<grpo::data::DialogueRecord>& records) {
  auto o = base;
  o.no_update = true;
  o.state_dir = state_dir;
  o.log_path.clear();
  grpo::online::EmotionManager m(o);
  int hits = 0;
  for (const auto& r : records) {
    const auto p = m.probabilities(r.human, r.robot.empty() ? std::nullopt : std::optional<std::string>(r.robot));
    hits += static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin()) == r.emotion;
  }
  return static_cast<double>(hits) / static_cast<double>(records.size());
}

// The starting policy's frozen view of each record: standardised mean-pooled features with a
// constant 1 appended, and its log-probabilities.
struct Features {
  std::vector<std::vector<double>> x;
  std::vector<std::vector<double>> logp;
};

class FeatureExtractor {
 public:
  explicit FeatureExtractor(const fs::path& model) : loaded_(grpo::policy::load_policy((model / "policy").string())) {
    grpo::policy::load_adapters(*loaded_.policy, (model / "grpo").string(), loaded_.fingerprint);
    loaded_.policy->eval();
    loaded_.policy->set_adapters_enabled(true);
  }
  const grpo::data::LabelSet& labels() const { return loaded_.labels; }

  // Standardisation from the model's own training turns (never from the evaluation data).
  void fit_standardisation(const std::vector<grpo::data::DialogueRecord>& records) {
    const auto raw = pooled(records);
    const auto n = raw.size(), d = raw.front().size();
    mean_.assign(d, 0.0);
    std_.assign(d, 0.0);
    for (const auto& r : raw)
      for (std::size_t i = 0; i < d; ++i) mean_[i] += r[i] / static_cast<double>(n);
    for (const auto& r : raw)
      for (std::size_t i = 0; i < d; ++i) std_[i] += (r[i] - mean_[i]) * (r[i] - mean_[i]) / static_cast<double>(n);
    for (auto& s : std_) s = std::sqrt(s) + 1e-6;
  }

  Features features(const std::vector<grpo::data::DialogueRecord>& records) {
    Features f;
    const auto raw = pooled(records, &f.logp);
    for (const auto& r : raw) {
      std::vector<double> x;
      for (std::size_t i = 0; i < r.size(); ++i) x.push_back((r[i] - mean_[i]) / std_[i]);
      x.push_back(1.0);
      f.x.push_back(std::move(x));
    }
    return f;
  }

 private:
  std::vector<std::vector<double>> pooled(const std::vector<grpo::data::DialogueRecord>& records,
                                          std::vector<std::vector<double>>* logp = nullptr) {
    at::NoGradGuard no_grad;
    std::vector<std::vector<double>> out;
    for (const auto& r : records) {
      const auto text = "HUMAN: " + r.human + " ROBOT:" + (r.robot.empty() ? "" : " " + r.robot);
      const auto ids = loaded_.tokenizer.encode(text);
      const auto n = static_cast<std::int64_t>(ids.size());
      auto input = at::tensor(ids, at::kLong).view({1, n});
      auto mask = at::ones({1, n}, at::kLong);
      const auto pooled = loaded_.policy->pooled(input, mask);
      const auto p = pooled.to(at::kDouble).contiguous();
      out.emplace_back(p.data_ptr<double>(), p.data_ptr<double>() + p.numel());
      if (logp) {
        const auto lp = at::log_softmax(loaded_.policy->head(pooled), -1).to(at::kDouble).contiguous();
        logp->emplace_back(lp.data_ptr<double>(), lp.data_ptr<double>() + lp.numel());
      }
    }
    return out;
  }

  grpo::policy::LoadedPolicy loaded_;
  std::vector<double> mean_, std_;
};

// A bandit over the same turns with the same noise as simulate(): late answers arrive when due,
// silent turns teach nothing.
template <typename Choose, typename Learn>
std::vector<int> run_bandit(const std::vector<grpo::data::DialogueRecord>& records, const grpo::online::TutorModel& tutor, std::uint64_t seed, int turns, Choose choose,
                            Learn learn) {
  const auto order = grpo::online::dialogue_order(records.size(), seed);
  std::uint64_t noise = grpo::online::tutor_noise_state(seed);
  struct Late {
    int due;
    std::size_t record;
    int arm;
    bool approved;
  };
  std::deque<Late> late;
  std::vector<int> truth;
  for (int t = 0; t < turns; ++t) {
    const auto i = order[static_cast<std::size_t>(t) % order.size()];
    const int arm = choose(i);
    const auto a = tutor.react(records[i], arm, noise);
    truth.push_back(a.truth ? 1 : 0);
    if (!a.silent) {
      if (a.late_by > 0)
        late.push_back({t + a.late_by, i, arm, a.approved});
      else
        learn(i, arm, a.approved);
    }
    for (auto it = late.begin(); it != late.end();) {
      if (it->due <= t) {
        learn(it->record, it->arm, it->approved);
        it = late.erase(it);
      } else {
        ++it;
      }
    }
  }
  return truth;
}

std::string pct(double v) {
  char b[16];
  std::snprintf(b, sizeof b, "%.0f", 100 * v);
  return b;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " / ") + x;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const auto a = parse_args(argc, argv);
    fs::create_directories(a.out);
    std::vector<fs::path> tutors;
    for (const auto& e : fs::directory_iterator(a.tutors))
      if (e.path().extension() == ".json") tutors.push_back(e.path());
    std::sort(tutors.begin(), tutors.end());
    if (tutors.empty()) throw std::runtime_error("no tutor files in " + a.tutors.string());

    grpo::online::OnlineOptions base;
    base.policy_dir = (a.model / "policy").string();
    base.init_adapters = (a.model / "grpo").string();
    const auto labels = grpo::data::LabelSet::load((a.model / "policy" / "labels.json").string());
    const auto records = grpo::data::read_dialogues(a.data.string(), labels);
    const auto synthetic_test = grpo::data::read_dialogues((a.model / "data" / "test.jsonl").string(), labels);
    const double start_accuracy = accuracy(base, "", synthetic_test);

    const bool bandits = std::find_if(a.modes.begin(), a.modes.end(), [](const std::string& m) {
                           return m == "linucb" || m == "logistic-ts";
                         }) != a.modes.end();
    Features features;
    if (bandits) {
      FeatureExtractor fx(a.model);
      auto train = grpo::data::read_dialogues((a.model / "data" / "grpo.jsonl").string(), labels);
      train.resize(std::min<std::size_t>(train.size(), 2000));
      fx.fit_standardisation(train);
      features = fx.features(records);
    }

    std::vector<Run> runs;
    for (const auto& tutor_path : tutors) {
      const auto tutor = grpo::online::TutorModel::load(tutor_path.string(), labels);
      for (const auto& mode : a.modes) {
        if (mode == "learner-async" && a.pace <= 0) continue;
        for (const auto seed : a.seeds) {
          Run run;
          run.tutor = tutor_path.stem().string();
          run.mode = mode;
          run.seed = seed;
          const auto start = std::chrono::steady_clock::now();
          if (mode == "linucb" || mode == "logistic-ts") {
            const auto arms = labels.size(), dim = features.x.front().size();
            if (mode == "linucb") {
              grpo::online::LinUcb ucb(arms, dim, a.ucb);
              auto probs = [&](std::size_t i) {
                std::vector<double> p;
                for (double l : features.logp[i]) p.push_back(std::exp(l));
                return p;
              };
              run.truth = run_bandit(
                  records, tutor, seed, a.turns, [&](std::size_t i) { return ucb.choose(features.x[i], probs(i)); },
                  [&](std::size_t i, int arm, bool yes) {
                    ucb.update(features.x[i], arm, yes ? 1.0 : 0.0, probs(i)[static_cast<std::size_t>(arm)]);
                  });
            } else {
              grpo::online::LogisticThompson ts(arms, dim, a.ts);
              std::uint64_t rng = seed * 0x9e3779b97f4a7c15ULL + 17;
              run.truth = run_bandit(
                  records, tutor, seed, a.turns,
                  [&](std::size_t i) { return ts.choose(features.x[i], features.logp[i], rng); },
                  [&](std::size_t i, int arm, bool yes) {
                    ts.update(features.x[i], arm, yes, features.logp[i][static_cast<std::size_t>(arm)]);
                  });
            }
          } else {
            const auto dir = a.out / (run.tutor + "-" + mode + "-s" + std::to_string(seed));
            fs::remove_all(dir);
            grpo::online::SimulationOptions sim;
            sim.online = base;
            sim.online.seed = seed;
            sim.online.sync_updates = mode != "learner-async";
            if (mode == "learner" || mode == "learner-async") apply_settings(sim.online, a.set);
            if (mode == "paper") grpo::online::use_paper_learner(sim.online);  // Experiment 2
            sim.online.no_update = mode == "no-update";
            if (sim.online.no_update) {
              fs::create_directories(dir);
              sim.online.log_path = (dir / "log.jsonl").string();
            } else {
              sim.online.state_dir = dir.string();
            }
            if (mode == "learner-async") sim.turns_per_second = a.pace;
            sim.tutor_path = tutor_path.string();
            sim.data_path = a.data.string();
            sim.turns = a.turns;
            sim.seed = seed;
            const auto result = grpo::online::simulate(sim);
            for (const auto& t : result.outcomes) run.truth.push_back(t.truth ? 1 : 0);
            if (!sim.online.no_update) {
              const auto report = grpo::online::load_report((dir / "log.jsonl").string());
              run.max_kl = report.updates.max_kl;
              run.max_turn_kl = report.updates.max_kl_max;
              run.synthetic_accuracy = accuracy(base, dir.string(), synthetic_test);
            } else {
              run.max_kl = 0.0;
              run.synthetic_accuracy = start_accuracy;
            }
          }
          run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          std::cerr << "done: " << run.tutor << " " << mode << " seed " << seed << " (" << static_cast<int>(run.seconds + 0.5)
                    << " s): last 100 " << pct(share(run.truth, run.truth.size() - std::min<std::size_t>(100, run.truth.size()), run.truth.size()))
                    << "%\n";
          runs.push_back(std::move(run));
        }
      }
    }

    // One row per tutor and mode; each cell lists the seeds' values in --seeds order.
    std::ostringstream table;
    table << "Seeds " << [&] {
      std::string s;
      for (auto v : a.seeds) s += (s.empty() ? "" : ", ") + std::to_string(v);
      return s;
    }() << "; " << a.turns << " turns of " << a.data.string() << "; true approval in %; synthetic test accuracy of the starting policy "
          << pct(start_accuracy) << "%.\n\n"
          << "| tutor | mode | first 50 | last 100 | rolling-30 >= 90% at | stays >= 90% from | max KL | synthetic test |\n"
          << "|---|---|---|---|---|---|---|---|\n";
    json all = json::array();
    std::map<std::pair<std::string, std::string>, std::vector<const Run*>> rows;
    std::vector<std::pair<std::string, std::string>> row_order;
    for (const auto& r : runs) {
      const auto key = std::make_pair(r.tutor, r.mode);
      if (!rows.count(key)) row_order.push_back(key);
      rows[key].push_back(&r);
    }
    for (const auto& key : row_order) {
      std::vector<std::string> first, last, reach, stay, kl, syn;
      for (const auto* r : rows[key]) {
        const auto n = r->truth.size();
        first.push_back(pct(share(r->truth, 0, 50)));
        last.push_back(pct(share(r->truth, n - std::min<std::size_t>(100, n), n)));
        const auto [reached, stays] = crossing(r->truth);
        reach.push_back(reached ? std::to_string(*reached) : "never");
        stay.push_back(stays ? std::to_string(*stays) : "never");
        char b[16] = "-";
        if (r->max_kl) std::snprintf(b, sizeof b, "%.2f", *r->max_kl);
        kl.push_back(b);
        syn.push_back(r->synthetic_accuracy ? pct(*r->synthetic_accuracy) : "-");
        all.push_back({{"tutor", r->tutor}, {"mode", r->mode}, {"seed", r->seed}, {"truth", r->truth},
                       {"first_50", share(r->truth, 0, 50)}, {"last_100", share(r->truth, n - std::min<std::size_t>(100, n), n)},
                       {"reaches_90_at", reached ? json(*reached) : json(nullptr)},
                       {"stays_90_from", stays ? json(*stays) : json(nullptr)},
                       {"max_kl", r->max_kl ? json(*r->max_kl) : json(nullptr)},
                       {"max_turn_kl", r->max_turn_kl ? json(*r->max_turn_kl) : json(nullptr)},
                       {"synthetic_accuracy", r->synthetic_accuracy ? json(*r->synthetic_accuracy) : json(nullptr)},
                       {"seconds", r->seconds}});
      }
      table << "| " << key.first << " | " << key.second << " | " << join(first) << " | " << join(last) << " | "
            << join(reach) << " | " << join(stay) << " | " << join(kl) << " | " << join(syn) << " |\n";
    }
    std::ofstream((a.out / "adaptation.md").string()) << table.str();
    std::ofstream((a.out / "adaptation.json").string())
        << json{{"settings", [&] {
                   json s = json::object();
                   for (const auto& [k, v] : a.set) s[k] = v;
                   return s;
                 }()},
                {"start_synthetic_accuracy", start_accuracy}, {"runs", all}}
               .dump(1)
        << "\n";
    std::cout << table.str();
  } catch (const std::exception& e) {
    std::cerr << "grpo_bench_adaptation: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
