#include "grpo/online/simulation.hpp"

#include "grpo/data/dialogue.hpp"
#include "grpo/data/labels.hpp"
#include "grpo/online/tutor.hpp"
#include "data/random.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <deque>
#include <filesystem>
#include <numeric>
#include <thread>

namespace grpo::online {

double SimulationResult::approval(std::size_t first, std::size_t last) const {
  int answered = 0, approved = 0;
  for (std::size_t i = first; i < std::min(last, outcomes.size()); ++i) {
    if (outcomes[i].silent || outcomes[i].expired) continue;
    ++answered;
    approved += outcomes[i].approved;
  }
  return answered > 0 ? static_cast<double>(approved) / answered : 0.0;
}

std::vector<std::size_t> dialogue_order(std::size_t records, std::uint64_t seed) {
  std::vector<std::size_t> order(records);
  std::iota(order.begin(), order.end(), 0);
  std::uint64_t rng = seed;
  for (std::size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[data::detail::splitmix64(rng) % i]);
  return order;
}

std::uint64_t tutor_noise_state(std::uint64_t seed) { return seed ^ 0x5bd1e995u; }

SimulationResult simulate(const SimulationOptions& o, const std::function<void(const SimulatedSession&)>& on_session) {
  if (o.turns < 1 || o.sessions < 1) throw std::invalid_argument("simulate: turns and sessions must be at least 1");
  const auto labels = data::LabelSet::load((std::filesystem::path(o.online.policy_dir) / "labels.json").string());
  const auto tutor = TutorModel::load(o.tutor_path, labels);
  const auto records = data::read_dialogues(o.data_path, labels);
  if (records.empty()) throw std::runtime_error(o.data_path + ": no dialogue records");

  if (o.turns_per_second < 0) throw std::invalid_argument("simulate: turns per second must be >= 0");
  const auto order = dialogue_order(records.size(), o.seed);  // continued across sessions
  std::uint64_t noise_rng = tutor_noise_state(o.seed);
  const auto pace = o.turns_per_second > 0 ? std::chrono::duration<double>(1.0 / o.turns_per_second)
                                           : std::chrono::duration<double>(0);
  auto next_turn_at = std::chrono::steady_clock::now();

  SimulationResult result;
  result.tutor_name = tutor.name();
  std::size_t next_record = 0;
  for (int s = 0; s < o.sessions; ++s) {
    EmotionManager manager(o.online);
    SimulatedSession summary;
    summary.session = manager.open_report().session;
    struct Late {
      int due;
      std::string id;
      bool approved;
      std::size_t outcome;
    };
    std::deque<Late> late;
    auto deliver = [&](const Late& l) {
      try {
        manager.feedback(l.id, l.approved);
      } catch (const OnlineError& e) {
        if (e.code() != "expired") throw;
        result.outcomes[l.outcome].expired = true;
        ++summary.expired;
        --summary.answered;
        if (l.approved) --summary.approved;
      }
    };
    for (int t = 0; t < o.turns; ++t) {
      if (pace.count() > 0) {
        std::this_thread::sleep_until(next_turn_at);
        next_turn_at += std::chrono::duration_cast<std::chrono::steady_clock::duration>(pace);
      }
      const auto record_index = order[next_record++ % order.size()];
      const auto& r = records[record_index];
      const auto d = manager.decide(r.human, r.robot.empty() ? std::nullopt : std::optional<std::string>(r.robot));
      const auto answer = tutor.react(r, d.emotion_index, noise_rng);
      nlohmann::json accepted = nlohmann::json::array();
      for (int k : tutor.accepted(r)) accepted.push_back(labels.display(static_cast<std::size_t>(k)));
      manager.log_extra({{"type", "tutor"}, {"id", d.id}, {"accepted", accepted}, {"truth", answer.truth},
                         {"answer", answer.silent ? "silent" : answer.approved ? "yes" : "no"},
                         {"flipped", answer.flipped}, {"late_by", answer.late_by}, {"record", r.id}});
      TurnOutcome out{summary.session, d.id, d.emotion_index, answer.truth, answer.silent, answer.approved,
                      answer.late_by, false, record_index, d.policy_step};
      result.outcomes.push_back(out);
      ++summary.turns;
      summary.truth += answer.truth;
      if (answer.silent) {
        ++summary.silent;
      } else {
        ++summary.answered;
        summary.approved += answer.approved;
        if (answer.late_by > 0) {
          ++summary.late;
          late.push_back({t + answer.late_by, d.id, answer.approved, result.outcomes.size() - 1});
        } else {
          manager.feedback(d.id, answer.approved);
        }
      }
      // Late answers due after this turn.
      for (auto it = late.begin(); it != late.end();) {
        if (it->due <= t) {
          deliver(*it);
          it = late.erase(it);
        } else {
          ++it;
        }
      }
    }
    for (const auto& l : late) deliver(l);  // the person answers before leaving
    const auto stats = manager.finish();
    summary.updates = stats.updates;
    result.sessions.push_back(summary);
    if (result.log_path.empty())
      result.log_path = o.online.log_path.empty() && !o.online.state_dir.empty()
                            ? (std::filesystem::path(o.online.state_dir) / "log.jsonl").string()
                            : o.online.log_path;
    if (on_session) on_session(summary);
  }
  return result;
}

}  // namespace grpo::online
